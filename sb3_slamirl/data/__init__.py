"""Logged transitions: the Minari dataset of ``slamirl collect`` and its flat-array view."""

from sb3_slamirl.data.dataset import (
    INFO_FIELDS,
    SCHEMA_VERSION,
    EpisodeRecord,
    TransitionDataset,
    load_episodes,
    load_transitions,
    read_metadata,
    write_minari,
)

__all__ = [
    "INFO_FIELDS",
    "SCHEMA_VERSION",
    "EpisodeRecord",
    "TransitionDataset",
    "load_episodes",
    "load_transitions",
    "read_metadata",
    "write_minari",
]
