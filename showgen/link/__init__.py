"""showgen upload: the ground side of the MAVLink mission protocol (upload, read-back, signing).

Never imports sitl: the two sides of the protocol are written apart.
"""

from __future__ import annotations

from .fleet_file import Connection, FleetFile, FleetNetwork, parse_connection, read_fleet_file
from .prepare import prepare_upload
from .transfer import RetryPolicy, TransferFailed
from .upload import (
    DroneJob,
    DroneResult,
    UploadTimings,
    compare_items,
    upload_jobs,
    upload_jobs_async,
)
from .wire import read_signing_key

__all__ = [
    "Connection",
    "DroneJob",
    "DroneResult",
    "FleetFile",
    "FleetNetwork",
    "RetryPolicy",
    "TransferFailed",
    "UploadTimings",
    "compare_items",
    "parse_connection",
    "read_fleet_file",
    "read_signing_key",
    "upload_jobs",
    "prepare_upload",
    "upload_jobs_async",
]
