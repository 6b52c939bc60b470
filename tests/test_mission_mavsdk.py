"""MAVSDK's QGroundControl-plan import (mavsdk 4.x MissionRaw) reads every .plan we write.

MAVSDK needs a connected system to import: for PX4 plans a MAVSDK autopilot-side instance
(a generic autopilot: no home inserted, as for PX4), for ArduPilot plans a pymavlink
heartbeat that says ArduPilot (MAVSDK then puts plannedHomePosition back at seq 0, as it
does for a real ArduPilot). All on 127.0.0.1, bounded by timeouts.
"""

from __future__ import annotations

import dataclasses
import math
import socket
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
from conftest import make_choreography, make_show
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.mission_raw.mission_raw import MissionRaw
from pymavlink.dialects.v20 import common as mav2

from showgen.files import read_manifest, write_mission_set
from showgen.mission import build_missions

MAV_FRAME_GLOBAL_INT = 5


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _ArduPilotHeartbeat:
    """Sends ArduPilot heartbeats to a port until stopped (at most 30 s)."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        link = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            end = time.monotonic() + 30.0
            while not self.stop.is_set() and time.monotonic() < end:
                msg = link.heartbeat_encode(
                    mav2.MAV_TYPE_QUADROTOR,
                    mav2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                    0,
                    0,
                    mav2.MAV_STATE_STANDBY,
                )
                sock.sendto(msg.pack(link), ("127.0.0.1", self.port))
                self.stop.wait(0.1)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5.0)


@pytest.fixture
def ground() -> Iterator[tuple[Mavsdk, int]]:
    port = _free_port()
    g = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    assert int(g.add_any_connection(f"udpin://127.0.0.1:{port}")) == 0
    yield g, port
    g.destroy()


def _same(ours, theirs, *, home: bool) -> None:
    for f in ("seq", "command", "autocontinue", "x", "y", "mission_type"):
        assert getattr(ours, f) == getattr(theirs, f), (f, ours, theirs)
    # MAVSDK writes ArduPilot's home as MAV_FRAME_GLOBAL_INT (same meaning: AMSL) and marks
    # the first item after it current; field values are otherwise ours, float32 for float32
    assert theirs.frame == (MAV_FRAME_GLOBAL_INT if home else ours.frame)
    for f in ("param1", "param2", "param3", "param4", "z"):
        a, b = np.float32(getattr(ours, f)), np.float32(getattr(theirs, f))
        assert (math.isnan(a) and math.isnan(b)) or a == b, (f, ours, theirs)


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_mavsdk_imports_every_plan(ground, tmp_path, dialect):
    g, port = ground
    show = make_show(dialect, lights=dataclasses.replace(make_show().mission.lights, mode="servo"))
    missions = build_missions(show, make_choreography(show))
    write_mission_set(tmp_path, show, missions)
    beat = vehicle = None
    if dialect == "ardupilot":
        beat = _ArduPilotHeartbeat(port)
    else:
        cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        cfg.system_id = 1
        vehicle = Mavsdk(cfg)
        assert int(vehicle.add_any_connection(f"udpout://127.0.0.1:{port}")) == 0
    try:
        system = g.first_autopilot(10.0)
        assert system is not None, "no autopilot heartbeat within 10 s"
        raw = MissionRaw(system)
        man = read_manifest(tmp_path)
        for m, e in zip(missions, man.drones, strict=True):
            data = raw.import_qgroundcontrol_mission(str(tmp_path / e.files["plan"]))
            got = list(data.mission_items)
            assert len(got) == len(m.items)
            for ours, theirs in zip(m.items, got, strict=True):
                _same(ours, theirs, home=dialect == "ardupilot" and ours.seq == 0)
            fence = list(data.geofence_items)
            assert len(fence) == 4 and all(f.command == 5001 for f in fence)
    finally:
        if beat is not None:
            beat.close()
        if vehicle is not None:
            vehicle.destroy()
