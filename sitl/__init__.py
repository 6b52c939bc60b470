"""Fake MAVLink vehicles on loopback that ground software talks to as to ArduCopter.

The independent other side of showgen's link: it never imports showgen.link; it flies
showgen's one model of ArduCopter (``showgen.autopilot``, the only part of showgen it uses).

    from sitl import Fleet, VehicleSpec
    with Fleet([VehicleSpec(sysid=1, home=(30.75, 103.93, 500.0))]) as fleet:
        v = fleet.vehicle(1)          # v.port, v.mission(), v.state(), v.faults
"""

from .autopilot import MODE, Snapshot, VehicleParams
from .clock import SimClock, parse_utc
from .endpoint import check_loopback, signing_key_from_hex
from .faults import FaultKind, Faults, ProtocolFault
from .fleet import (
    Fleet,
    SitlError,
    VehicleSpec,
    grid_specs,
    manifest_specs,
    read_manifest,
)
from .mission_server import FENCE, MISSION, RALLY, Item, MissionSettings
from .vehicle import Vehicle

__all__ = [
    "FENCE",
    "MISSION",
    "MODE",
    "RALLY",
    "FaultKind",
    "Faults",
    "Fleet",
    "Item",
    "MissionSettings",
    "ProtocolFault",
    "SimClock",
    "SitlError",
    "Snapshot",
    "Vehicle",
    "VehicleParams",
    "VehicleSpec",
    "check_loopback",
    "grid_specs",
    "manifest_specs",
    "parse_utc",
    "read_manifest",
    "signing_key_from_hex",
]
