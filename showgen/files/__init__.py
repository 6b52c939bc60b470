"""The mission set's file formats: QGC WPL 110 (``wpl``), the QGC ``.plan`` (``qgcplan``),
``manifest.json`` (``manifest``), the parameter sheet ``params.parm`` (``paramsheet``); the
show folder's writer (``export``), the MAVLink numbers (``mavcmd``), the wire's quantisation
(``geodesy``) and an item as the autopilot stores it (``canonical``).

Imports nothing of ``showgen.mission``: the link and the rehearsal read mission sets
through this package without the builder.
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
from .paramsheet import format_param_sheet, read_param_sheet
from .qgcplan import FenceCircle, FencePolygon, QgcPlan, fence_items, read_plan
from .wpl import format_waypoints, parse_waypoints, read_mission_file, read_waypoints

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
    "format_param_sheet",
    "format_waypoints",
    "network_of",
    "networks_of",
    "parse_waypoints",
    "read_fence",
    "read_manifest",
    "read_mission_file",
    "read_param_sheet",
    "read_plan",
    "read_waypoints",
    "verify_files",
    "write_mission_set",
]
