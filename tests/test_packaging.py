import subprocess
import sys

import gymnasium

import sb3_slamirl


def test_one_import_namespace(tmp_path):
    """envs/ and policies/ install inside sb3_slamirl; nothing named envs or policies is importable."""
    code = (
        "import importlib.util as u, sb3_slamirl.envs, sb3_slamirl.policies, sb3_slamirl.slam;"
        "assert u.find_spec('envs') is None and u.find_spec('policies') is None"
    )
    subprocess.run([sys.executable, "-c", code], cwd=tmp_path, check=True)


def test_env_is_registered_on_import():
    assert sb3_slamirl.ENV_ID in gymnasium.registry


def test_cli_lists_every_command():
    out = subprocess.run(
        [sys.executable, "-m", "sb3_slamirl.commands", "--help"], capture_output=True, text=True, check=False
    ).stdout
    for name in ("collect", "expert", "irl", "evaluate", "navigate", "reproduce"):
        assert name in out
