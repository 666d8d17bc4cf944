"""The pybullet camera world: maps, textures, the rendering world and the active-SLAM env."""

from sb3_slamirl.envs.map_spec import FloorPatch, MapSpec, Wall
from sb3_slamirl.envs.maps import MAP_NAMES, make_map
from sb3_slamirl.envs.world import CameraWorld

__all__ = ["MAP_NAMES", "CameraWorld", "FloorPatch", "MapSpec", "Wall", "make_map"]
