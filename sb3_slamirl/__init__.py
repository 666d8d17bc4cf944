"""sb3-slamirl: learning SLAM-safe motion for a monocular robot with inverse reinforcement learning.

Importing the package registers ``sb3_slamirl/ActiveSlam-v0`` with gymnasium. Heavy names
(``TabularQ``) load on first use, so ``import sb3_slamirl`` stays cheap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium

from sb3_slamirl.features import FEATURE_NAMES, expert_reward, step_features

if TYPE_CHECKING:
    from sb3_slamirl.policies import TabularQ

__version__ = "0.1.0"
__all__ = ["FEATURE_NAMES", "TabularQ", "__version__", "expert_reward", "step_features"]

ENV_ID = "sb3_slamirl/ActiveSlam-v0"  # sb3_slamirl.envs.active_slam.ENV_ID; a literal keeps this import cheap
if ENV_ID not in gymnasium.registry:
    # The env truncates at its own ``max_steps`` (200 by default); the spec says so too, for wrappers and Minari.
    gymnasium.register(ENV_ID, entry_point="sb3_slamirl.envs.active_slam:ActiveSlamEnv", max_episode_steps=200)


def __getattr__(name: str) -> Any:
    if name == "TabularQ":
        from sb3_slamirl.policies import TabularQ

        return TabularQ
    raise AttributeError(f"module 'sb3_slamirl' has no attribute {name!r}")
