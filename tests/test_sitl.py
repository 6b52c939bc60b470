"""sitl against clients nobody on this project wrote: MAVSDK 4.x native, and pymavlink.

All sockets on 127.0.0.1, every wait bounded.
"""

from __future__ import annotations

import math
import struct

import pytest
import yaml
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw, MissionRawError
from sitl_support import Ground, free_udp_port, mavlink

from sitl import FENCE, MISSION, RALLY, Fleet, Item, VehicleSpec, grid_specs
from sitl.mission_server import stored_form

HOME = (30.7503, 103.9306, 500.0)


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def mavsdk_items(n: int, mission_type: int = MISSION) -> list[MissionItem]:
    """A mission of n items with awkward values: NaN, negative zero, float32 edges."""
    items = []
    for i in range(n):
        if mission_type == MISSION:
            cmd = 16 if i else 16
            frame = 0 if i == 0 else 6
        elif mission_type == FENCE:
            cmd, frame = 5003, 5
        else:
            cmd, frame = 5100, 6
        items.append(
            MissionItem(
                seq=i,
                frame=frame,
                command=cmd,
                current=1 if i == 0 else 0,
                autocontinue=1,
                param1=float(n) if mission_type == FENCE else float(i % 7),
                param2=f32(0.1 * i),
                param3=0.0 if mission_type == MISSION else float("nan"),
                param4=float("nan") if i % 2 else -0.0,
                x=307503000 + 37 * i,
                y=1039306000 - 41 * i,
                z=f32(10.0 + 0.37 * i) if i else 500.0,
                mission_type=mission_type,
            )
        )
    return items


def as_stored(a: MissionItem) -> MissionItem:
    """``a`` as the fake ArduCopter keeps it (sitl's canonical form; seq 0 is its home)."""
    it = Item(**{k: getattr(a, k) for k in Item.__dataclass_fields__})
    if it.mission_type == MISSION and it.seq == 0:
        lat, lon, alt = HOME
        out = Item(0, 0, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), alt)
    else:
        out = stored_form(it)
        assert not isinstance(out, int), out
    return MissionItem(**{k: getattr(out, k) for k in Item.__dataclass_fields__})


def same(a: MissionItem, b: MissionItem) -> bool:
    """``b`` (read back) holds ``a`` as ArduPilot stores it; ``current`` is vehicle state."""
    a = as_stored(a)
    for name in (
        "seq", "frame", "command", "autocontinue", "param1", "param2", "param3",
        "param4", "x", "y", "z", "mission_type",
    ):  # fmt: skip
        va, vb = getattr(a, name), getattr(b, name)
        if isinstance(va, float) or isinstance(vb, float):
            if not (f32(va) == f32(vb) or (math.isnan(va) and math.isnan(vb))):
                return False
        elif va != vb:
            return False
    return True


@pytest.fixture(scope="module")
def mavsdk_fleet():
    port = free_udp_port()
    fleet = Fleet([VehicleSpec(sysid=1, home=HOME)], base_port=port, telemetry_hz=2.0)
    fleet.start()
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = mavsdk.first_autopilot(5.0)
    assert system is not None, "MAVSDK saw no autopilot heartbeat from the fake vehicle"
    yield fleet, MissionRaw(system)
    mavsdk.destroy()
    fleet.stop()


def test_mavsdk_mission_round_trip_field_for_field(mavsdk_fleet):
    fleet, mission_raw = mavsdk_fleet
    items = mavsdk_items(40)
    mission_raw.upload_mission(items)
    stored = fleet.vehicle(1).mission(MISSION)
    assert len(stored) == 40
    assert stored[1].param3 == 0.0 and stored[1].x == items[1].x  # ArduPilot drops it
    back = mission_raw.download_mission()
    assert len(back) == len(items)
    assert all(same(a, b) for a, b in zip(items, back, strict=True))


@pytest.mark.parametrize("mission_type", [FENCE, RALLY])
def test_mavsdk_fence_and_rally_round_trip(mavsdk_fleet, mission_type):
    fleet, mission_raw = mavsdk_fleet
    items = mavsdk_items(6, mission_type)
    if mission_type == FENCE:
        mission_raw.upload_geofence(items)
        back = mission_raw.download_geofence()
    else:
        mission_raw.upload_rally_points(items)
        back = mission_raw.download_rallypoints()
    assert len(fleet.vehicle(1).mission(mission_type)) == 6
    assert all(same(a, b) for a, b in zip(items, back, strict=True))


def test_mavsdk_upload_over_capacity_is_refused(mavsdk_fleet):
    fleet, mission_raw = mavsdk_fleet
    before = fleet.vehicle(1).mission(MISSION)
    with pytest.raises(MissionRawError) as err:
        mission_raw.upload_mission(mavsdk_items(701))
    assert err.value.result.name in ("TOO_MANY_MISSION_ITEMS", "ERROR")
    assert fleet.vehicle(1).mission(MISSION) == before  # the old mission is untouched


def test_mavsdk_clear_mission(mavsdk_fleet):
    """MAVSDK knows it talks to ArduPilot (from the heartbeat), where seq 0 is home and
    stays: its clear uploads a lone placeholder item instead of MISSION_CLEAR_ALL."""
    fleet, mission_raw = mavsdk_fleet
    mission_raw.upload_mission(mavsdk_items(3))
    mission_raw.clear_mission()
    stored = fleet.vehicle(1).mission(MISSION)
    assert len(stored) == 1 and stored[0].seq == 0
    assert len(mission_raw.download_mission()) == 1


def test_heartbeat_is_an_arducopter_at_one_hz():
    port = free_udp_port()
    with Ground(port) as ground, Fleet(grid_specs(3), base_port=port) as fleet:
        msgs = [m for m in ground.collect(3.2) if m.get_type() == "HEARTBEAT"]
        by_sys: dict[int, list] = {}
        for m in msgs:
            by_sys.setdefault(m.get_srcSystem(), []).append(m)
        assert sorted(by_sys) == [1, 2, 3]
        for hbs in by_sys.values():
            assert 3 <= len(hbs) <= 4  # 1 Hz over 3.2 s
            hb = hbs[-1]
            assert hb.get_srcComponent() == 1
            assert hb.type == mavlink.MAV_TYPE_QUADROTOR
            assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
            assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            assert hb.custom_mode == mavlink.COPTER_MODE_STABILIZE
            assert hb.system_status == mavlink.MAV_STATE_STANDBY
        # armed and in GUIDED shows in the next heartbeat
        v = fleet.vehicle(2)
        assert v.set_mode("GUIDED") is None
        assert v.arm() is None
        hb = ground.wait("HEARTBEAT", 2.5, lambda m: m.get_srcSystem() == 2)
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.custom_mode == mavlink.COPTER_MODE_GUIDED
        assert hb.system_status == mavlink.MAV_STATE_ACTIVE


def test_autopilot_version_capabilities():
    port = free_udp_port()
    with Ground(port) as ground, Fleet([VehicleSpec(7, HOME)], base_port=port):
        assert ground.wait("HEARTBEAT", 3.0) is not None
        ack = ground.command(
            mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, sysid=7
        )
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        av = ground.wait("AUTOPILOT_VERSION", 2.0)
        assert av is not None
        for cap in (
            mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
            mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
            mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
            mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY,
        ):
            assert av.capabilities & cap
        ack = ground.command(mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1, sysid=7)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        assert ground.wait("AUTOPILOT_VERSION", 2.0) is not None
        ack = ground.command(31337, sysid=7)  # no such command
        assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED


def test_fleet_addressing_and_fleet_yaml(tmp_path):
    specs = grid_specs(5, drones_per_network=2)
    assert [(s.network, s.sysid) for s in specs] == [(0, 1), (0, 2), (1, 1), (1, 2), (2, 1)]
    port = free_udp_port()
    with Fleet(specs, base_port=port) as fleet:
        assert len({v.port for v in fleet.vehicles}) == 5
        assert all(v.address[0] == "127.0.0.1" and v.port > 0 for v in fleet.vehicles)
        out = fleet.write_fleet_yaml(tmp_path / "fleet.yaml")
        data = yaml.safe_load(out.read_text())
        assert data == {
            "version": 1,
            "networks": [
                {"network": 0, "connection": f"udpin:127.0.0.1:{port}", "sysids": [1, 2]},
                {"network": 1, "connection": f"udpin:127.0.0.1:{port + 1}", "sysids": [1, 2]},
                {"network": 2, "connection": f"udpin:127.0.0.1:{port + 2}", "sysids": [1]},
            ],
        }
        # a vehicle of network 1 sends to base_port + 1
        with Ground(port + 1) as g1:
            hb = g1.wait("HEARTBEAT", 3.0)
            assert hb is not None and hb.get_srcSystem() in (1, 2)
            assert g1.peers[0][1] in {fleet.vehicle(1, 1).port, fleet.vehicle(2, 1).port}
    assert not list(tmp_path.glob(".fleet.yaml.*"))  # no temporary left behind


def test_fleet_refuses_non_loopback_and_duplicates():
    with pytest.raises(ValueError, match="loopback"):
        Fleet([VehicleSpec(1, HOME)], host="0.0.0.0")
    with pytest.raises(Exception, match="share"):
        Fleet([VehicleSpec(1, HOME), VehicleSpec(1, HOME)])


def test_item_same_fields_nan_and_float32():
    a = Item(0, 0, 16, 0, 1, float("nan"), 0.1, 0.0, 0.0, 1, 2, 3.0)
    b = Item(0, 0, 16, 0, 1, float("nan"), f32(0.1), 0.0, 0.0, 1, 2, 3.0)
    assert a.same_fields(b)
    assert not a.same_fields(Item(0, 0, 16, 0, 1, 1.0, 0.1, 0.0, 0.0, 1, 2, 3.0))
