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
