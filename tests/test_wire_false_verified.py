"""No false "verified": armed mid-transfer, an unsigned impostor, a sysid from two sources,
a manifest with swapped entries; the parameter sheet set and verified; sitl's storage held
against showgen's canonical rules. All against sitl on 127.0.0.1."""

from __future__ import annotations

import json
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from upload_kit import by_id, make_items, run, sitl_show

from showgen.errors import ShowgenError
from showgen.files import read_manifest
from showgen.files.canonical import canonical_item, dropped_fields
from showgen.files.paramsheet import format_param_sheet, parse_param_sheet, read_param_sheet
from showgen.link import RetryPolicy, prepare_upload, upload_jobs
from showgen.model import MissionItem
from sitl.mavlink import mavlink
from sitl.mission_server import Item, stored_form


def test_param_sheet_round_trip_and_errors(tmp_path: Path) -> None:
    text = format_param_sheet({"WPNAV_SPEED": 1000.0, "ATC_INPUT_TC": 0.15, "LAND_SPEED": 50})
    assert text.splitlines()[0] == "# showgen parameter sheet, version 1"
    assert text.splitlines()[1:] == ["ATC_INPUT_TC 0.15", "LAND_SPEED 50", "WPNAV_SPEED 1000"]
    assert parse_param_sheet(text) == {"ATC_INPUT_TC": 0.15, "LAND_SPEED": 50, "WPNAV_SPEED": 1000}
    for bad, word in (
        ("WPNAV_SPEED 1000\n", "first line"),
        ("# showgen parameter sheet, version 2\n", "version 2"),
        ("# showgen parameter sheet, version 1\nWPNAV_SPEED\n", ":2"),
        ("# showgen parameter sheet, version 1\nWPNAV_SPEED nan\n", "finite"),
        ("# showgen parameter sheet, version 1\nA 1\nA 2\n", "twice"),
    ):
        with pytest.raises(ShowgenError, match=word):
            parse_param_sheet(bad)
    with pytest.raises(ShowgenError, match="no such"):
        read_param_sheet(tmp_path / "absent.parm")


def test_sitl_storage_agrees_with_showgen_canonical_rules() -> None:
    """Two implementations of ArduPilot's storage written apart agree item for item."""
    rng = np.random.default_rng(3)
    cmds = [(16, 6), (22, 3), (21, 6), (20, 2), (93, 2), (178, 2), (183, 2), (217, 2), (16, 0)]
    for k in range(400):
        cmd, frame = cmds[k % len(cmds)]
        p = [float(np.float32(v)) for v in rng.uniform(-3, 300, 4)]
        if cmd in (16, 21, 22):
            p[3] = float("nan") if k % 2 else p[3]
        z = float(np.float32(rng.uniform(-50, 500)))
        it = MissionItem(
            1 + k,
            frame,
            cmd,
            0,
            1,
            *p,
            int(rng.integers(-9e8, 9e8)),
            int(rng.integers(-1.8e9, 1.8e9)),
            z,
        )
        ours = canonical_item(it, "ardupilot").item
        theirs = stored_form(Item(**{f: getattr(it, f) for f in Item.__dataclass_fields__}))
        assert not isinstance(theirs, int), (it, theirs)
        for f in ("frame", "command", "autocontinue", "param1", "param2", "param3", "param4",
                  "x", "y", "z"):  # fmt: skip
            a, b = np.float32(getattr(ours, f)), np.float32(getattr(theirs, f))
            assert a == b or (np.isnan(a) and np.isnan(b)), (f, it, ours, theirs)


def test_payload_place_keeps_its_location_and_engine_control_does_not() -> None:
    """AP_Mission::stored_in_location lists NAV_PAYLOAD_PLACE (94), not DO_ENGINE_CONTROL
    (223). mavlink_int_to_mission_cmd / mission_cmd_to_mavlink_int: payload place keeps
    p1 = param1 * 100 as a uint16 (1.237 m -> 123 cm -> 1.23 m, /100.0f); engine control
    keeps start_control and cold_start as param > 0, height_delay_cm (2.349 -> 234 cm ->
    2.34 m, *0.01f) and param4's ALLOW_START_WHILE_DISARMED bit (3 -> 1), no location."""
    place = MissionItem(4, 3, 94, 0, 1, 1.237, 5.0, 6.0, 7.0, 307503000, 1039306000, 12.5)
    got = canonical_item(place, "ardupilot").item
    assert (got.x, got.y, got.z) == (307503000, 1039306000, pytest.approx(12.5))
    assert got.param1 == float(np.float32(123) / np.float32(100.0))
    assert (got.param2, got.param3, got.param4) == (0.0, 0.0, 0.0)
    engine = MissionItem(5, 2, 223, 0, 1, 0.5, -1.0, 2.349, 3.0, 307503000, 1039306000, 12.5)
    got = canonical_item(engine, "ardupilot").item
    assert (got.x, got.y, got.z) == (0, 0, 0.0)
    assert (got.param1, got.param2, got.param4) == (1.0, 0.0, 1.0)
    assert got.param3 == float(np.float32(234) * np.float32(0.01))


def test_dropped_fields_names_what_ardupilot_drops() -> None:
    wp = MissionItem(3, 6, 16, 0, 1, 2.5, 0.5, 0.0, 0.0, 307503000, 1039306000, 10.369)
    out = dropped_fields([wp], "ardupilot")
    assert any("param1 2.5 is stored as 2.0" in s for s in out)
    assert any("param2 0.5 is dropped" in s for s in out)
    assert any("z " in s for s in out)  # whole centimetres, truncated
    assert dropped_fields([wp], "px4") == []


def test_manifest_with_swapped_entries_is_refused(tmp_path: Path) -> None:
    with sitl_show(tmp_path, drones=2) as (folder, _fleet_yaml, _fleet):
        path = folder / "manifest.json"
        data = json.loads(path.read_text())
        a, b = data["drones"]
        a["files"], b["files"] = b["files"], a["files"]
        a["sha256"], b["sha256"] = b["sha256"], a["sha256"]
        path.write_text(json.dumps(data))
        with pytest.raises(ShowgenError, match="digest does not match") as err:
            read_manifest(folder)
        # the files name their drones: the error says which entries hold whose file
        msg = str(err.value)
        assert "drone 1 (network 0, sysid 1) is given drone_0002.waypoints" in msg, msg
        assert "drone 2 (network 0, sysid 2) is given drone_0001.waypoints" in msg, msg


def test_swapped_entries_with_a_recomputed_digest_are_refused_naming_both(
    tmp_path: Path,
) -> None:
    """A digest is no secret (anyone can recompute it): the identity inside each mission file
    still ties it to its drone, and nothing is sent."""
    from showgen.files.manifest import _parse, manifest_digest

    with sitl_show(tmp_path, drones=3) as (folder, fleet_yaml, fleet):
        path = folder / "manifest.json"
        data = json.loads(path.read_text())
        a, b = data["drones"][0], data["drones"][2]
        a["files"], b["files"] = b["files"], a["files"]
        a["sha256"], b["sha256"] = b["sha256"], a["sha256"]
        data["digest"] = "0" * 64
        try:
            _parse(data)
        except Exception as exc:  # the digest mismatch, carrying the parsed manifest
            data["digest"] = manifest_digest(exc.manifest)  # type: ignore[attr-defined]
        path.write_text(json.dumps(data))
        read_manifest(folder)  # the digest itself now agrees
        with pytest.raises(ShowgenError) as err:
            prepare_upload(folder, fleet_yaml)
        msg = str(err.value)
        assert "drone 1 (network 0, sysid 1) is given drone_0003.waypoints" in msg, msg
        assert "drone 3 (network 0, sysid 3) is given drone_0001.waypoints" in msg, msg
        assert "drone 2" not in msg.replace("drone_0002", ""), msg
        assert "Nothing was sent" in msg
        for d in (1, 2, 3):
            assert fleet.vehicle(d).mission() == ()


def test_armed_before_mission_count_is_never_written(tmp_path: Path) -> None:
    with sitl_show(tmp_path, drones=2) as (folder, fleet_yaml, fleet):
        v = fleet.vehicle(2)
        # armed after the first heartbeat the uploader saw: the fresh heartbeat catches it
        prepared = prepare_upload(folder, fleet_yaml)

        def arm_soon() -> None:
            time.sleep(0.05)
            v.set_mode("GUIDED")
            v.arm()

        threading.Thread(target=arm_soon, daemon=True).start()
        results = by_id(upload_jobs(list(prepared.jobs), prepared.fleet, heartbeat_timeout_s=5.0))
        assert results[1].verified
        assert results[2].failure == "armed" and "armed" in results[2].reason
        assert v.mission() == ()


def test_unsigned_impostor_is_never_answered(tmp_path: Path) -> None:
    """With --signing-key, an unsigned fleet with the right sysids is not believed."""
    with sitl_show(tmp_path, drones=2) as (folder, fleet_yaml, fleet):
        results = by_id(
            run(folder, fleet_yaml, signing_key=bytes(range(32)), heartbeat_timeout_s=2.0)
        )
        for r in results.values():
            assert r.failure == "no_heartbeat" and "unsigned" in r.reason, r.reason
        assert fleet.vehicle(1).mission() == ()


def test_sysid_from_two_sources_fails_naming_both(tmp_path: Path) -> None:
    with sitl_show(tmp_path, drones=2) as (folder, fleet_yaml, fleet):
        port = fleet.ground_port(0)
        impostor = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        impostor.bind(("127.0.0.1", 0))
        mav = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
        hb = mav.heartbeat_encode(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3
        )
        stop = threading.Event()

        def beat() -> None:
            while not stop.is_set():
                impostor.sendto(hb.pack(mav), ("127.0.0.1", port))
                stop.wait(0.2)

        t = threading.Thread(target=beat, daemon=True)
        where = f"127.0.0.1:{impostor.getsockname()[1]}"
        t.start()
        try:
            time.sleep(1.2)
            results = by_id(run(folder, fleet_yaml, policy=RetryPolicy()))
        finally:
            stop.set()
            t.join(2)
            impostor.close()
        assert results[1].verified
        r = results[2]
        assert r.failure == "duplicate_sysid", r.reason
        assert "two sources" in r.reason and where in r.reason


def test_parameter_sheet_set_and_verified_then_unknown_name_fails(tmp_path: Path) -> None:
    with sitl_show(tmp_path, drones=2) as (folder, fleet_yaml, fleet):
        prepared = prepare_upload(folder, fleet_yaml)
        values = (("LAND_SPEED", 75.0), ("WPNAV_ACCEL", 300.0), ("WPNAV_SPEED", 800.0))
        jobs = [
            type(j)(**{**j.__dict__, "params": values, "params_mode": "set"}) for j in prepared.jobs
        ]
        results = upload_jobs(jobs, prepared.fleet, heartbeat_timeout_s=5.0)
        assert all(r.verified for r in results), [r.reason for r in results]
        v = fleet.vehicle(1)
        assert v.param_table["WPNAV_SPEED"] == 800.0
        # the flight reads the table: the model's WPNAV_SPEED is what was set
        from sitl.flight import copter_params

        assert copter_params(v.param_table).wpnav_speed_ms == 8.0
        bad = [
            type(j)(**{**j.__dict__, "params": (("NO_SUCH_PARAM", 1.0),), "params_mode": "set"})
            for j in prepared.jobs[:1]
        ]
        quick = RetryPolicy(timeout_s=0.3, retries=1)
        (r,) = upload_jobs(bad, prepared.fleet, heartbeat_timeout_s=5.0, policy=quick)
        assert r.failure == "param" and "NO_SUCH_PARAM" in r.reason


def test_missing_sheet_with_params_set_is_one_clear_error(tmp_path: Path) -> None:
    with sitl_show(tmp_path, drones=1) as (folder, fleet_yaml, _fleet):
        with pytest.raises(ShowgenError, match="no parameter sheet"):
            prepare_upload(folder, fleet_yaml, params_mode="set")


def test_items_used_by_the_kit_are_storable() -> None:
    for it in make_items(4, 12):
        if it.seq:
            canonical_item(it, "ardupilot")
