"""Trajectories -> one timed MAVLink mission per drone, and the mission-set file formats.

Builder: ``build_missions(show, choreo)``; what flies (the ArduCopter model of
``showgen.autopilot``): ``reconstruct_trajectories``, ``spread_check``, ``fly_items``;
exporter: ``write_mission_set``; report figures: ``mission_stats``.
Readers (for the uploader and tests): ``read_manifest``, ``verify_files``,
``read_waypoints``, ``read_plan``.
"""

from __future__ import annotations

from .builder import build_missions, mission_stats
from .export import read_fence, write_mission_set
from .flown import CornerResult, fly_items, fly_nominal, reconstruct_trajectories, spread_check
from .manifest import (
    MANIFEST_VERSION,
    DroneEntry,
    FenceEntry,
    GeoPoint,
    Manifest,
    NetworkEntry,
    network_of,
    networks_of,
    read_manifest,
    verify_files,
)
from .qgcplan import FenceCircle, FencePolygon, QgcPlan, fence_items, read_plan
from .wpl import format_waypoints, parse_waypoints, read_waypoints

__all__ = [
    "MANIFEST_VERSION",
    "DroneEntry",
    "CornerResult",
    "FenceCircle",
    "FenceEntry",
    "FencePolygon",
    "GeoPoint",
    "Manifest",
    "NetworkEntry",
    "QgcPlan",
    "build_missions",
    "fence_items",
    "fly_items",
    "fly_nominal",
    "mission_stats",
    "format_waypoints",
    "network_of",
    "networks_of",
    "parse_waypoints",
    "read_fence",
    "read_manifest",
    "read_plan",
    "read_waypoints",
    "reconstruct_trajectories",
    "spread_check",
    "verify_files",
    "write_mission_set",
]
