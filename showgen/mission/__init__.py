"""Trajectories -> one timed MAVLink mission per drone, and the mission-set file formats.

Readers (for the uploader and tests): ``read_manifest``, ``verify_files``,
``read_waypoints``, ``read_plan``.
"""

from __future__ import annotations

from .export import read_fence, write_mission_set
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
    "FenceCircle",
    "FenceEntry",
    "FencePolygon",
    "GeoPoint",
    "Manifest",
    "NetworkEntry",
    "QgcPlan",
    "fence_items",
    "format_waypoints",
    "network_of",
    "networks_of",
    "parse_waypoints",
    "read_fence",
    "read_manifest",
    "read_plan",
    "read_waypoints",
    "verify_files",
    "write_mission_set",
]
