"""Our uploader against MAVSDK's own vehicle side (mavsdk 4.x MissionRawServer), a mission
protocol implementation nobody here wrote: the mission arrives intact, field for field."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.mission_raw_server.mission_raw_server import MissionRawServer
from upload_kit import ITEM_FIELDS, free_udp_ports, make_items, write_fleet, write_mission_set

from showgen.cli import main
from showgen.link import DroneJob, FleetFile, FleetNetwork, upload_jobs
from showgen.link.fleet_file import Connection
from showgen.model import MissionItem


class MavsdkVehicle:
    """One MAVSDK autopilot (its own sysid) sending to the ground station's port."""

    def __init__(self, sysid: int, port: int) -> None:
        cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        cfg.system_id = sysid
        self.mavsdk = Mavsdk(cfg)
        result = self.mavsdk.add_any_connection(f"udpout://127.0.0.1:{port}")
        assert int(result) == 0, result
        self.server = MissionRawServer(self.mavsdk.server_component())
        self.received: list[list[object]] = []
        self.server.subscribe_incoming_mission(self._incoming)

    def _incoming(self, result: object, plan: object, _ud: object) -> None:
        self.received.append(list(plan.mission_items))  # type: ignore[attr-defined]

    def close(self) -> None:
        self.mavsdk.destroy()


@pytest.fixture
def mavsdk_fleet() -> Iterator[tuple[int, list[MavsdkVehicle]]]:
    (port,) = free_udp_ports(1)
    vehicles = [MavsdkVehicle(s, port) for s in (1, 2, 3)]
    yield port, vehicles
    for v in vehicles:
        v.close()


def _same(want: MissionItem, got: object) -> bool:
    for name in ITEM_FIELDS:
        a, b = getattr(want, name), getattr(got, name)
        if isinstance(a, float):
            fa, fb = np.float32(a), np.float32(b)
            if not ((math.isnan(fa) and math.isnan(fb)) or fa == fb):
                return False
        elif a != b:
            return False
    return True


def test_mission_arrives_intact_at_mavsdk_vehicles(
    mavsdk_fleet: tuple[int, list[MavsdkVehicle]],
) -> None:
    port, vehicles = mavsdk_fleet
    fleet = FleetFile("mem", (FleetNetwork(0, Connection("udpin", "127.0.0.1", port), (1, 2, 3)),))
    missions = {s: make_items(s, 60) for s in (1, 2, 3)}
    jobs = [DroneJob(s, 0, s, missions[s]) for s in (1, 2, 3)]
    results = upload_jobs(jobs, fleet, heartbeat_timeout_s=10.0)
    assert [r.result for r in results] == ["verified"] * 3, [r.reason for r in results]
    for v, s in zip(vehicles, (1, 2, 3), strict=True):
        # MAVSDK's server saw exactly the file's mission (its own copy, not our read-back)
        assert v.received, f"MAVSDK vehicle {s} reported no incoming mission"
        got = v.received[-1]
        assert len(got) == 60
        assert all(_same(w, g) for w, g in zip(missions[s], got, strict=True))
        assert any(math.isnan(g.param4) for g in got)  # NaN survived the trip


def test_cli_upload_to_mavsdk_vehicles_with_one_dead(
    mavsdk_fleet: tuple[int, list[MavsdkVehicle]],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    port, vehicles = mavsdk_fleet
    folder = write_mission_set(tmp_path / "m", {d: make_items(d, 25) for d in (1, 2, 3, 4)})
    fleet = write_fleet(tmp_path / "fleet.yaml", [(0, f"udpin:127.0.0.1:{port}", [1, 2, 3, 4])])
    report = tmp_path / "report.json"
    code = main(
        [
            "upload",
            str(folder),
            "--fleet",
            str(fleet),
            "--json",
            str(report),
            "--heartbeat-timeout",
            "3",
            "--params",
            "skip",  # MAVSDK's MissionRawServer is no parameter server
        ]
    )
    captured = capsys.readouterr()
    assert code == 1  # drone 4 has no vehicle
    assert "3 of 4 drones verified" in captured.out
    lines = [ln.split() for ln in captured.out.splitlines()]
    header = lines[0]
    assert header[:7] == ["drone", "network", "sysid", "items", "result", "time_s", "retries"]
    rows = {row[0]: row for row in lines[1:5]}
    assert rows["1"][4] == rows["2"][4] == rows["3"][4] == "verified"
    assert rows["4"][4] == "FAILED"
    assert "drone 4 (network 0, sysid 4) not verified: no HEARTBEAT" in captured.err
    assert "--only 4" in captured.err
    doc = json.loads(report.read_text())
    assert doc["version"] == 1 and doc["ok"] is False
    assert doc["verified"] == 3 and doc["failed"] == 1
    by_id = {d["drone"]: d for d in doc["drones"]}
    assert by_id[4]["failure"] == "no_heartbeat" and by_id[2]["result"] == "verified"
    assert by_id[2]["items"] == 25
    # re-run just the verified ones: safe, and exit 0
    code = main(
        [
            "upload",
            str(folder),
            "--fleet",
            str(fleet),
            "--only",
            "1-3",
            "--heartbeat-timeout",
            "5",
            "--params",
            "skip",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0 and "3 of 3 drones verified" in out
    assert all(len(v.received) == 2 for v in vehicles)


def test_udpout_to_a_listening_mavsdk_vehicle() -> None:
    """udpout: we send first (our GCS heartbeat tells the vehicle where we are)."""
    (port,) = free_udp_ports(1)
    cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
    vehicle = Mavsdk(cfg)
    try:
        assert int(vehicle.add_any_connection(f"udpin://127.0.0.1:{port}")) == 0
        server = MissionRawServer(vehicle.server_component())
        received: list[object] = []
        server.subscribe_incoming_mission(lambda _r, plan, _ud: received.append(plan))
        fleet = FleetFile("mem", (FleetNetwork(0, Connection("udpout", "127.0.0.1", port), (1,)),))
        items = make_items(1, 30)
        (result,) = upload_jobs([DroneJob(1, 0, 1, items)], fleet, heartbeat_timeout_s=10.0)
        assert result.verified, result.reason
        assert received and all(
            _same(w, g)
            for w, g in zip(items, received[-1].mission_items, strict=True)  # type: ignore[attr-defined]
        )
    finally:
        vehicle.destroy()
