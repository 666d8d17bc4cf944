import os

# Recordings fail on deprecated rerun calls and send no analytics, whoever runs the suite.
os.environ.setdefault("RERUN_STRICT", "1")
os.environ.setdefault("RERUN_TELEMETRY_ENABLED", "false")

import pytest
import torch

# Tiny networks run several times faster on one thread than on torch's default pool on 2 cores.
torch.set_num_threads(1)


@pytest.fixture(autouse=True, scope="session")
def _sb3_logs_in_pytests_tmp(tmp_path_factory):
    # An SB3 algorithm's learn() without a logger of its own makes a folder in the system's temp dir each time.
    os.environ["SB3_LOGDIR"] = str(tmp_path_factory.mktemp("sb3_logs"))


# The longest files first (by pytest --durations on 2 idle cores), in the Makefile's order (--no-loadscope-reorder):
# each of the 2 workers takes the next whole file when it is free, so a long file started last would run alone on
# one core at the end.
LONGEST_FILES = ("test_ray.py", "test_env.py", "test_failures.py", "test_reproduce.py", "test_navigation.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(LONGEST_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: a file's tests keep their order
