"""The fake fleet held against ground software that neither sitl nor showgen wrote:
MAVSDK's telemetry (health, GPS fix) and pymavlink's parameter download as MAVProxy does
it. (DroneKit, which needs Python 3.9, is checked by hand: see the notes of issue 14.)"""

from __future__ import annotations

import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.telemetry.telemetry import FixType, Telemetry
from sitl_support import free_udp_port

from sitl import Fleet
from sitl.fleet import grid_specs
from sitl.params import DEFAULTS


def test_mavsdk_sees_an_armable_vehicle_with_a_3d_fix() -> None:
    port = free_udp_port()
    with Fleet(grid_specs(1), base_port=port):
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        sdk = Mavsdk(cfg)
        try:
            sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = sdk.first_autopilot(10.0)
            assert system is not None, "MAVSDK found no autopilot"
            telemetry = Telemetry(system)
            deadline = time.monotonic() + 15
            health = telemetry.health()
            gps = telemetry.gps_info()
            while time.monotonic() < deadline and not (
                health.is_armable and gps.fix_type == FixType.FIX_3D
            ):
                time.sleep(0.2)
                health, gps = telemetry.health(), telemetry.gps_info()
            assert health.is_armable, health
            assert health.is_global_position_ok and health.is_home_position_ok, health
            assert gps.fix_type == FixType.FIX_3D and gps.num_satellites >= 6, gps
            telemetry.destroy()
        finally:
            sdk.destroy()


def test_pymavlink_param_fetch_lists_every_parameter_once() -> None:
    """MAVProxy's ``param fetch``: PARAM_REQUEST_LIST, then PARAM_VALUE for every index
    0..count-1 with one count (GCS_Param.cpp's queued stream), names unique."""
    from pymavlink import mavutil

    port = free_udp_port()
    with Fleet(grid_specs(1), base_port=port, streams="heartbeat"):
        conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=255, dialect="ardupilotmega"
        )
        try:
            assert conn.wait_heartbeat(timeout=10) is not None
            conn.mav.param_request_list_send(conn.target_system, conn.target_component)
            seen: dict[int, str] = {}
            counts: set[int] = set()
            types: dict[str, int] = {}
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
                if msg is None:
                    if counts and len(seen) == max(counts):
                        break
                    continue
                counts.add(msg.param_count)
                name = msg.param_id
                assert msg.param_index not in seen or seen[msg.param_index] == name
                seen[msg.param_index] = name
                types[name] = msg.param_type
                if len(seen) == msg.param_count:
                    break
            assert len(counts) == 1, counts
            (count,) = counts
            assert count == len(DEFAULTS)
            assert sorted(seen) == list(range(count))
            assert len(set(seen.values())) == count
            assert {n: t for n, (_v, t) in DEFAULTS.items()} == types
            # and one by name, as MAVProxy's ``param show`` re-reads it
            conn.mav.param_request_read_send(
                conn.target_system, conn.target_component, b"WPNAV_SPEED", -1
            )
            msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=3.0)
            assert msg is not None and msg.param_id == "WPNAV_SPEED"
            assert msg.param_count == count and seen[msg.param_index] == "WPNAV_SPEED"
        finally:
            conn.close()
