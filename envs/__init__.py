"""The pybullet camera world: maps, textures, the rendering world and the active-SLAM env."""

from sb3_slamirl.envs.actions import N_ACTIONS, TURNS_DEG, decode_action, encode_action
from sb3_slamirl.envs.active_slam import OBSERVATION_NAMES, ActiveSlamEnv
from sb3_slamirl.envs.map_spec import FloorPatch, MapSpec, Wall
from sb3_slamirl.envs.maps import MAP_NAMES, load_map_spec, make_map
from sb3_slamirl.envs.tabular import TableOneDiscretizer, TableOneWrapper
from sb3_slamirl.envs.world import CameraWorld

__all__ = [
    "MAP_NAMES",
    "N_ACTIONS",
    "OBSERVATION_NAMES",
    "TURNS_DEG",
    "ActiveSlamEnv",
    "CameraWorld",
    "FloorPatch",
    "MapSpec",
    "TableOneDiscretizer",
    "TableOneWrapper",
    "Wall",
    "decode_action",
    "encode_action",
    "load_map_spec",
    "make_map",
]
