"""Trajectories -> one timed MAVLink mission per drone, and what the drones fly from them.

Builder: ``build_missions(show, choreo)``; what flies (the ArduCopter model of
``showgen.autopilot``): ``reconstruct_trajectories``, ``fly_nominal``, ``spread_check``;
report figures: ``mission_stats``. The file formats, their readers and the show folder's
writer are ``showgen.files``.
"""

from __future__ import annotations

from .builder import build_missions, mission_stats
from .flown import (
    CornerResult,
    fly_nominal,
    reconstruct_trajectories,
    spread_check,
    spread_job,
)

__all__ = [
    "CornerResult",
    "build_missions",
    "fly_nominal",
    "mission_stats",
    "reconstruct_trajectories",
    "spread_check",
    "spread_job",
]
