"""The training scripts run top to bottom in a tiny setting (in-process, so imports are shared)."""

import json
import runpy
import sys
from pathlib import Path

import pytest
import torch

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"


def run_script(name: str, *argv: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "argv", [name, *argv])
    runpy.run_path(str(SCRIPTS / name), run_name="__main__")


@pytest.mark.parametrize("name", ["train_irl_tabular.py", "train_irl_dqn.py"])
def test_help(name, monkeypatch, capsys):
    with pytest.raises(SystemExit) as exit_info:
        run_script(name, "--help", monkeypatch=monkeypatch)
    assert exit_info.value.code == 0
    assert "--env" in capsys.readouterr().out


def test_train_irl_tabular_smoke(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    args = ["--env", "gridworld", "--out", str(out), "--episodes", "5", "--eval-episodes", "3", "--transitions", "2000"]
    run_script("train_irl_tabular.py", *args, monkeypatch=monkeypatch)
    printed = capsys.readouterr().out
    assert "stopped (" in printed and "best iteration" in printed
    checkpoint = json.loads((out / "checkpoint.json").read_text())
    assert checkpoint["stop"] is not None and len(checkpoint["history"]) >= 2
    # resuming a finished run changes nothing
    run_script("train_irl_tabular.py", *args, "--resume", monkeypatch=monkeypatch)
    assert json.loads((out / "checkpoint.json").read_text())["history"] == checkpoint["history"]


def test_train_irl_dqn_smoke(tmp_path, monkeypatch, capsys):
    threads = torch.get_num_threads()
    try:
        run_script(
            "train_irl_dqn.py",
            *("--env", "gridworld", "--log-dir", str(tmp_path), "--timesteps", "600", "--update-every", "300"),
            *("--episodes", "3", "--learning-starts", "100"),
            monkeypatch=monkeypatch,
        )
    finally:
        torch.set_num_threads(threads)
    assert "weight updates" in capsys.readouterr().out
    assert (tmp_path / "model.zip").is_file()
    assert "irl/margin" in (tmp_path / "progress.csv").read_text().splitlines()[0]
