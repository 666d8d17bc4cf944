import os

# Recordings fail on deprecated rerun calls and send no analytics, whoever runs the suite.
os.environ.setdefault("RERUN_STRICT", "1")
os.environ.setdefault("RERUN_TELEMETRY_ENABLED", "false")

import torch

# Tiny networks run several times faster on one thread than on torch's default pool on 2 cores.
torch.set_num_threads(1)
