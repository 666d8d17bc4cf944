"""Monocular visual tracking (ORB/PTAM-style), independent of any simulator.

Images and a camera matrix go in, a :class:`TrackingResult` comes out.
"""

from sb3_slamirl.slam.tracker import MonocularTracker, TrackerConfig
from sb3_slamirl.slam.types import TrackingResult, TrackingState

__all__ = ["MonocularTracker", "TrackerConfig", "TrackingResult", "TrackingState"]
