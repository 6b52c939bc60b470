"""pymavlink's ArduPilot dialect, MAVLink 2 (the environment variable must precede the import)."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

__all__ = ["mavlink"]
