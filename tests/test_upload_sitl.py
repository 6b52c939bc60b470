"""showgen upload against the sitl fake fleet on 127.0.0.1: verified uploads, loss, dead,
rebooting and armed vehicles, signing, and every scripted protocol fault of the fake vehicle.

The sitl side and the link side were written apart; these tests hold one against the other.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from upload_kit import ITEM_FIELDS, by_id, run, sitl_show

from showgen.cli import main
from showgen.link import RetryPolicy, prepare_upload
from showgen.model import MissionItem
from sitl import FaultKind


def holds(vehicle: Any, items: tuple[MissionItem, ...], mission_type: int = 0) -> bool:
    """Whether the fake vehicle stores ``items`` as ArduPilot would (its own record, not our
    read-back): sitl's storage held against showgen's canonical rules, two implementations
    written apart. Seq 0 (home) is the vehicle's own and not compared."""
    from dataclasses import replace

    from showgen.files.canonical import canonical_item

    stored = vehicle.mission(mission_type)
    if len(stored) != len(items):
        return False
    for sent, got in zip(items, stored, strict=True):
        if mission_type == 0 and sent.seq == 0:
            continue
        want = canonical_item(replace(sent, mission_type=mission_type), "ardupilot").item
        for name in ITEM_FIELDS:
            a, b = getattr(want, name), getattr(got, name)
            if isinstance(a, float):
                fa, fb = np.float32(a), np.float32(b)
                if not ((math.isnan(fa) and math.isnan(fb)) or fa == fb):
                    return False
            elif a != b:
                return False
    return True


@pytest.mark.slow
def test_every_drone_verified_with_fence_on_two_networks(tmp_path: Path) -> None:
    with sitl_show(tmp_path, drones=12, per_network=8) as (folder, fleet_yaml, fleet):
        results = run(folder, fleet_yaml, fence=True, concurrency=4)
        assert all(r.verified for r in results), [r.reason for r in results if not r.verified]
        assert {r.network for r in results} == {0, 1}
        prepared = prepare_upload(folder, fleet_yaml, fence=True)
        for job in prepared.jobs:
            v = fleet.vehicle(job.sysid, job.network)
            assert holds(v, job.items) and holds(v, job.fence, 1)
        assert all(r.retries == 0 for r in results)  # a clean link needs no retry


@pytest.mark.slow
def test_thirty_percent_loss_every_drone_verified(tmp_path: Path) -> None:
    with sitl_show(tmp_path, drones=5, items=8, loss=0.3, seed=11) as (folder, fleet_yaml, fleet):
        results = run(folder, fleet_yaml, heartbeat_timeout_s=10.0)
        assert all(r.verified for r in results), [r.reason for r in results if not r.verified]
        assert sum(r.retries for r in results) > 0  # the loss was real and was retried through
        for r in results:
            assert holds(
                fleet.vehicle(r.sysid),
                prepare_upload(folder, fleet_yaml, str(r.drone_id)).jobs[0].items,
            )


def test_dead_vehicle_reported_rest_verified(tmp_path: Path) -> None:
    with sitl_show(tmp_path, drones=5) as (folder, fleet_yaml, fleet):
        fleet.vehicle(3).set_dead(True)
        results = by_id(run(folder, fleet_yaml, heartbeat_timeout_s=3.0))
        assert results[3].failure == "no_heartbeat" and "no HEARTBEAT" in results[3].reason
        assert all(results[d].verified for d in (1, 2, 4, 5))


def test_reboot_after_upload_is_caught_by_the_read_back(tmp_path: Path) -> None:
    with sitl_show(tmp_path, drones=3) as (folder, fleet_yaml, fleet):
        v = fleet.vehicle(2)
        original = v.mission_changed

        def reboot_once_stored(mission_type: int) -> None:
            original(mission_type)
            if mission_type == 0 and v.reboots == 0:
                # after the final ACK has left: the vehicle reboots and forgets the mission
                v.loop.call_soon(v.reboot, 0.5, False)

        v.mission_changed = reboot_once_stored  # type: ignore[method-assign]
        results = by_id(run(folder, fleet_yaml))
        assert v.reboots == 1
        assert results[2].failure == "readback_differs"
        assert "read-back holds 0 items, the file 12" in results[2].reason
        assert results[1].verified and results[3].verified


@pytest.mark.slow
def test_reboot_mid_upload_is_recovered_and_verified(tmp_path: Path) -> None:
    with sitl_show(tmp_path, drones=2, items=30) as (folder, fleet_yaml, fleet):
        v = fleet.vehicle(1)
        original = v.missions._on_item

        def reboot_at_item_10(msg: Any, addr: Any) -> None:
            if msg.seq == 10 and v.reboots == 0:
                v.reboot(0.5, False)  # the item is lost with the vehicle's upload state
                return
            original(msg, addr)

        v.missions.handlers["MISSION_ITEM_INT"] = reboot_at_item_10
        results = by_id(run(folder, fleet_yaml))
        assert v.reboots == 1
        r = results[1]
        assert r.verified, r.reason
        assert r.restarts >= 1  # the upload started again from MISSION_COUNT
        assert holds(v, prepare_upload(folder, fleet_yaml, "1").jobs[0].items)


@pytest.mark.slow
def test_armed_vehicle_left_alone(tmp_path: Path) -> None:
    with sitl_show(tmp_path, drones=3) as (folder, fleet_yaml, fleet):
        v = fleet.vehicle(2)
        assert v.arm() is None
        results = by_id(run(folder, fleet_yaml))
        assert results[2].failure == "armed" and "--force-armed" in results[2].reason
        assert v.mission() == ()  # nothing was sent to it
        assert results[1].verified and results[3].verified
        forced = by_id(run(folder, fleet_yaml, only="2", force_armed=True))
        assert forced[2].verified
        assert holds(v, prepare_upload(folder, fleet_yaml, "2").jobs[0].items)


@pytest.mark.slow
def test_signing_vehicle_rejects_unsigned_accepts_signed(tmp_path: Path) -> None:
    key = bytes(range(100, 132))
    quick = RetryPolicy(timeout_s=0.3, retries=2)  # a refusal needs no spec-length wait
    with sitl_show(tmp_path, drones=2, signing_key=key) as (folder, fleet_yaml, fleet):
        unsigned = by_id(run(folder, fleet_yaml, policy=quick))
        for d in (1, 2):
            assert unsigned[d].failure == "timeout"
            assert "no answer to MISSION_COUNT" in unsigned[d].reason
            assert fleet.vehicle(d).mission() == ()
        assert fleet.vehicle(1).rejected_unsigned > 0
        wrong = by_id(
            run(
                folder,
                fleet_yaml,
                "1",
                signing_key=bytes(32),
                policy=quick,
                heartbeat_timeout_s=2.0,
            )
        )
        # its signed heartbeats do not verify with our key: we do not trust it as that vehicle
        assert wrong[1].failure == "no_heartbeat" and "another key" in wrong[1].reason
        assert fleet.vehicle(1).mission() == ()
        signed = by_id(run(folder, fleet_yaml, signing_key=key))
        assert signed[1].verified and signed[2].verified
        assert holds(fleet.vehicle(2), prepare_upload(folder, fleet_yaml, "2").jobs[0].items)


# Every scripted protocol fault of the fake vehicle, one vehicle each, all in one run.
# (kind, seq, times, result) -> expected outcome: "verified" or (failure, words in the reason)
FAULTS: list[tuple[FaultKind, int, int | None, int, object]] = [
    (FaultKind.COUNT_NO_RESPONSE, 0, 1, 1, "verified"),
    (FaultKind.REQUEST_NO_RESPONSE, 4, 1, 1, "verified"),
    (FaultKind.REQUEST_WRONG_SEQ, 4, 1, 1, "verified"),
    (FaultKind.FINAL_ACK_NO_RESPONSE, 0, None, 1, "verified"),
    (FaultKind.LIST_NO_RESPONSE, 0, 1, 1, "verified"),
    (FaultKind.ITEM_NO_RESPONSE, 5, 1, 1, "verified"),
    (FaultKind.ITEM_WRONG_SEQ, 5, 1, 1, "verified"),
    (FaultKind.COUNT_NO_RESPONSE, 0, None, 1, ("timeout", "no answer to MISSION_COUNT")),
    # the vehicle gives up waiting on its own and cancels; our restart meets the same fault
    (
        FaultKind.REQUEST_NO_RESPONSE,
        4,
        None,
        1,
        ("rejected", "MAV_MISSION_OPERATION_CANCELLED after item 3"),
    ),
    (
        FaultKind.REQUEST_ERROR_ACK,
        0,
        None,
        4,
        ("rejected", "MAV_MISSION_NO_SPACE in answer to MISSION_COUNT"),
    ),
    (FaultKind.REQUEST_ERROR_ACK, 6, None, 1, ("rejected", "MAV_MISSION_ERROR after item 5 of 12")),
    (FaultKind.FINAL_ACK_ERROR, 0, None, 1, ("rejected", "MAV_MISSION_ERROR after item 11 of 12")),
    (FaultKind.FINAL_ACK_EARLY, 6, None, 1, ("protocol", "ACCEPTED after item 5 of 12")),
    (
        FaultKind.LIST_NO_RESPONSE,
        0,
        None,
        1,
        ("timeout", "no MISSION_COUNT in answer to MISSION_REQUEST_LIST"),
    ),
    (FaultKind.ITEM_NO_RESPONSE, 5, None, 1, ("timeout", "read-back: no item 5 of 12")),
    (FaultKind.ITEM_WRONG_SEQ, 5, None, 1, ("timeout", "read-back: no item 5 of 12")),
    (
        FaultKind.ITEM_ERROR_ACK,
        5,
        None,
        3,
        ("rejected", "refused at item 5 of 12 with MAV_MISSION_UNSUPPORTED"),
    ),
]


@pytest.mark.slow
def test_every_scripted_protocol_fault(tmp_path: Path) -> None:
    with sitl_show(tmp_path, drones=len(FAULTS)) as (folder, fleet_yaml, fleet):
        for i, (kind, seq, times, result, _) in enumerate(FAULTS):
            fleet.vehicle(i + 1).faults.add(kind, seq=seq, times=times, result=result)
        results = by_id(run(folder, fleet_yaml, concurrency=len(FAULTS)))
    problems = []
    for i, (kind, seq, times, _result, want) in enumerate(FAULTS):
        r = results[i + 1]
        label = f"{kind.value} seq {seq} times {times}"
        if want == "verified":
            if not r.verified:
                problems.append(f"{label}: expected recovery, got {r.reason}")
        else:
            failure, words = want  # type: ignore[misc]
            if r.verified or r.failure != failure or words not in r.reason:
                problems.append(
                    f"{label}: expected {failure} with {words!r}, got {r.failure}: {r.reason}"
                )
        if not r.verified:
            assert r.time_s < 60.0  # bounded: the retries run out, nothing hangs
    assert not problems, "\n".join(problems)
    final_ack = results[4]
    assert any("MISSION_ACK" in n for n in final_ack.notes)  # verified by the read-back alone


@pytest.mark.slow
def test_cli_upload_against_sitl(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    key_file = tmp_path / "key"
    key = bytes(range(7, 39))
    key_file.write_text(key.hex())
    with sitl_show(tmp_path, drones=6, signing_key=key) as (folder, fleet_yaml, fleet):
        report = tmp_path / "upload.json"
        code = main(
            ["upload", str(folder), "--fleet", str(fleet_yaml), "--fence", "--signing-key", str(key_file),
             "--json", str(report), "--concurrency", "3", "--params", "skip"]
        )  # fmt: skip
        out = capsys.readouterr().out
        assert code == 0, out
        assert "6 of 6 drones verified" in out
        doc = json.loads(report.read_text())
        assert doc["version"] == 1 and doc["ok"] and doc["signed"] and doc["fence"]
        assert [d["result"] for d in doc["drones"]] == ["verified"] * 6
        assert all(d["fence_items"] == 4 for d in doc["drones"])
        # interrupted and run again: the same upload again is safe and verifies again
        fleet.vehicle(4).set_dead(True)
        code = main(
            ["upload", str(folder), "--fleet", str(fleet_yaml), "--signing-key", str(key_file),
             "--only", "3,4", "--heartbeat-timeout", "2", "--params", "skip"]
        )  # fmt: skip
        captured = capsys.readouterr()
        assert code == 1
        assert "drone 4 (network 0, sysid 4) not verified: no HEARTBEAT" in captured.err
        assert "--only 4" in captured.err
        assert "1 of 2 drones verified" in captured.out
