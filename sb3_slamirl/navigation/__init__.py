"""Goal navigation: a global path of 5th-order Bernstein curves, and regular and SLAM-safe planners.

- :func:`plan_path`: A* on the floor plan, smoothed into collision-checked quintic Bézier segments.
- :class:`WaypointFollower`: ranks the env's discrete actions by how well they follow the path.
- :class:`RegularPlanner` / :class:`SlamSafePlanner`: the best action, or the best one whose learned
  Q passes the threshold of :func:`choose_threshold`.
- :func:`navigate`: one refereed run (``slamirl navigate``).

See ``docs/navigation.md``.
"""

from sb3_slamirl.navigation.covisibility import CovisibilityPredictor
from sb3_slamirl.navigation.follower import ActionTable, TrackerPose, WaypointFollower, odometry_pose, predict_poses
from sb3_slamirl.navigation.path import GlobalPath, UnreachableGoalError, plan_path
from sb3_slamirl.navigation.planners import Decision, RegularPlanner, SlamSafePlanner
from sb3_slamirl.navigation.run import NavigationResult, navigate
from sb3_slamirl.threshold import ThresholdChoice, choose_threshold

__all__ = [
    "ActionTable",
    "CovisibilityPredictor",
    "Decision",
    "GlobalPath",
    "NavigationResult",
    "RegularPlanner",
    "SlamSafePlanner",
    "ThresholdChoice",
    "TrackerPose",
    "UnreachableGoalError",
    "WaypointFollower",
    "choose_threshold",
    "navigate",
    "odometry_pose",
    "plan_path",
    "predict_poses",
]
