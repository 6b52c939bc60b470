"""Mission-protocol edge cases of the fake vehicle, driven by a small pymavlink ground station.

The vehicles here re-request after 0.3 s (ArduPilot: 1 s) so the bounded waits stay short;
every count asserted (re-requests, retries) is the behaviour, never a duration.
"""

from __future__ import annotations

import struct
import time
from dataclasses import replace

import pytest
from sitl_support import Ground, free_udp_port, mavlink

from sitl import (
    FENCE,
    MISSION,
    RALLY,
    FaultKind,
    Faults,
    Fleet,
    Item,
    MissionSettings,
    VehicleSpec,
)
from sitl.mission_server import stored_form

HOME = (30.7503, 103.9306, 500.0)
FAST = MissionSettings(request_resend_s=0.3, request_retries=5, upload_timeout_s=3.0)
ACCEPTED = mavlink.MAV_MISSION_ACCEPTED


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def items(n: int, mission_type: int = MISSION) -> list[Item]:
    out = []
    for i in range(n):
        cmd, frame = 16, (0 if i == 0 else 6)
        if mission_type == FENCE:
            cmd, frame = 5003, 5
        elif mission_type == RALLY:
            cmd, frame = 5100, 6
        out.append(
            Item(
                i,
                frame,
                cmd,
                0,
                1,
                float(n if mission_type == FENCE else i),
                0.0,
                0.0,
                float("nan") if mission_type == MISSION else 0.0,
                307503000 + 50 * i,
                1039306000 + 50 * i,
                500.0 if i == 0 else 20.0 + i,
                mission_type,
            )  # fmt: skip
        )
    return out


def stored(it: Item) -> Item:
    """What the vehicle keeps of ``it`` (ArduPilot's canonical form); seq 0 is its home."""
    if it.mission_type == MISSION and it.seq == 0:
        return Item(0, 0, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 307503000, 1039306000, 500.0)
    out = stored_form(it)
    assert not isinstance(out, int), out
    return out


def same(sent: list[Item], got: list) -> bool:
    """The read-back ``got`` holds ``sent`` as the vehicle stores it (``current`` aside)."""
    return len(sent) == len(got) and all(
        replace(stored(a), current=0).same_fields(replace(Item.from_message(b), current=0))
        for a, b in zip(sent, got, strict=True)
    )


@pytest.fixture(scope="module")
def _fleet():
    port = free_udp_port()
    fleet = Fleet(
        [VehicleSpec(1, HOME)],
        base_port=port,
        mission_settings=FAST,
        telemetry_hz=1.0,
        faults_for=lambda spec: Faults(seed=7),
    )
    fleet.start()
    yield fleet, port
    fleet.stop()


@pytest.fixture
def rig(_fleet):
    """One fast-timeout vehicle (sysid 1), rebooted clean, and a ground station bound where
    it sends (the vehicle's address given, so no wait for a heartbeat)."""
    fleet, port = _fleet
    v = fleet.vehicle(1)

    def reset() -> None:
        v.faults.clear_protocol()
        v.faults.loss, v.faults.latency_s, v.faults.dead = 0.0, 0.0, False
        v.reboot(downtime_s=0.0, keep_mission=False)

    v.call(reset)
    ground = Ground(port, peer=v.address, timeout_s=0.5)
    yield fleet, v, ground
    ground.close()


@pytest.mark.slow
def test_upload_download_with_loss_both_ways(rig):
    """20 % of datagrams lost each way: a retrying, verifying client still gets the mission
    in and back out field for field."""
    fleet, v, ground = rig
    v.faults.loss = 0.2
    v.faults.reseed(11)
    sent = items(15)
    outcomes = []
    for _attempt in range(12):
        result, _ = ground.upload(sent, request_wait_s=0.5)
        outcomes.append(result)
        got, _ = ground.download()
        if result == ACCEPTED and got is not None and same(sent, got):
            break
    else:
        pytest.fail(f"no verified upload in 12 attempts: {outcomes}")
    assert len(v.mission()) == 15
    v.faults.loss = 0.0


def test_re_requests_then_cancels_when_the_ground_goes_silent(rig):
    fleet, v, ground = rig
    before = items(2)
    assert ground.upload(before, request_wait_s=0.5)[0] == ACCEPTED
    ground.send(ground.mav.mission_count_encode(1, 1, 4, MISSION))
    msgs = ground.collect(2.4)
    requests = [m for m in msgs if m.get_type() == "MISSION_REQUEST"]
    acks = [m for m in msgs if m.get_type() == "MISSION_ACK"]
    assert [m.seq for m in requests] == [0] * 6  # the request and 5 retries (the spec's)
    assert [a.type for a in acks] == [mavlink.MAV_MISSION_OPERATION_CANCELLED]
    assert same(before, ground.download()[0])  # the stored mission is untouched


def test_unrequested_and_duplicate_items_are_invalid_sequence_and_recoverable(rig):
    fleet, v, ground = rig
    sent = items(3)
    enc = ground.mav.mission_item_int_encode

    def item_msg(i: int):
        it = sent[i]
        return enc(
            1, 1, it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
            it.param2, it.param3, it.param4, it.x, it.y, it.z, MISSION,
        )  # fmt: skip

    ground.send(ground.mav.mission_count_encode(1, 1, 3, MISSION))
    assert ground.wait("MISSION_REQUEST", 1.0).seq == 0
    ground.send(item_msg(2))  # out of order
    ack = ground.wait("MISSION_ACK", 1.0)
    assert ack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    ground.send(item_msg(0))
    assert ground.wait("MISSION_REQUEST", 1.0, lambda m: m.seq == 1) is not None
    ground.send(item_msg(0))  # a duplicate
    ack = ground.wait("MISSION_ACK", 1.0)
    assert ack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    ground.send(item_msg(1))
    assert ground.wait("MISSION_REQUEST", 1.0, lambda m: m.seq == 2) is not None
    ground.send(item_msg(2))
    ack = ground.wait("MISSION_ACK", 1.0)
    assert ack.type == ACCEPTED
    assert [it.seq for it in v.mission()] == [0, 1, 2]
    # an item outside any upload: ArduPilot answers MAV_MISSION_ERROR
    ground.send(item_msg(2))
    assert ground.wait("MISSION_ACK", 1.0).type == mavlink.MAV_MISSION_ERROR


def test_second_uploader_is_denied_and_downloads_wait(rig):
    fleet, v, ground = rig
    with Ground(peer=v.address, sysid=254, compid=191) as other:
        ground.send(ground.mav.mission_count_encode(1, 1, 2, MISSION))
        assert ground.wait("MISSION_REQUEST", 1.0) is not None
        other.send(other.mav.mission_count_encode(1, 1, 5, MISSION))
        ack = other.wait("MISSION_ACK", 1.0)
        assert ack is not None and ack.type == mavlink.MAV_MISSION_DENIED
        assert ack.target_system == 254  # answered to the one who asked
        other.send(other.mav.mission_request_list_encode(1, 1, MISSION))
        assert other.wait("MISSION_ACK", 1.0).type == mavlink.MAV_MISSION_DENIED
        # a fence upload is a separate transfer and goes on meanwhile
        assert other.upload(items(4, FENCE), FENCE, request_wait_s=0.5)[0] == ACCEPTED
    # the first uploader restarts its own upload and completes
    assert ground.upload(items(2), request_wait_s=0.5)[0] == ACCEPTED
    assert len(v.mission(FENCE)) == 4 and len(v.mission()) == 2


def test_no_space_over_capacity():
    port = free_udp_port()
    settings = MissionSettings(capacity={MISSION: 10, FENCE: 3, RALLY: 2})
    with Ground(port) as ground, Fleet([VehicleSpec(1, HOME)], base_port=port,
                                       mission_settings=settings):  # fmt: skip
        assert ground.wait("HEARTBEAT", 3.0) is not None
        assert ground.upload(items(10))[0] == ACCEPTED
        assert ground.upload(items(11))[0] == mavlink.MAV_MISSION_NO_SPACE
        assert ground.upload(items(4, FENCE), FENCE)[0] == mavlink.MAV_MISSION_NO_SPACE
        assert ground.upload(items(3, RALLY), RALLY)[0] == mavlink.MAV_MISSION_NO_SPACE
        assert len(ground.download()[0]) == 10


def test_accepts_an_upload_while_armed_in_auto_and_refuses_clear_all_while_running(rig):
    """ArduPilot's handle_mission_count has no armed check (the ground side must refuse);
    AP_Mission::clear refuses while the mission runs: MAV_MISSION_ERROR."""
    fleet, v, ground = rig
    show = items(4)
    show[1] = Item(1, 3, 22, 0, 1, 0.0, 0.0, 0.0, float("nan"), 0, 0, 20.0)  # NAV_TAKEOFF
    assert ground.upload(show, request_wait_s=0.5)[0] == ACCEPTED
    assert v.set_mode("GUIDED") is None
    assert v.arm() is None
    assert v.mission_start() is None
    assert v.state().mode == "AUTO" and v.state().armed
    ground.send(ground.mav.mission_clear_all_encode(1, 1, MISSION))
    assert ground.wait("MISSION_ACK", 1.0).type == mavlink.MAV_MISSION_ERROR
    assert same(show, ground.download()[0])
    replacement = items(3)
    assert ground.upload(replacement, request_wait_s=0.5)[0] == ACCEPTED
    assert same(replacement, ground.download()[0])
    assert ground.upload(items(3, RALLY), RALLY, request_wait_s=0.5)[0] == ACCEPTED


def test_clear_all_and_set_current(rig):
    fleet, v, ground = rig
    assert ground.upload(items(5), request_wait_s=0.5)[0] == ACCEPTED
    assert ground.upload(items(3, FENCE), FENCE, request_wait_s=0.5)[0] == ACCEPTED
    ground.send(ground.mav.mission_set_current_encode(1, 1, 3))
    cur = ground.wait("MISSION_CURRENT", 2.0, lambda m: m.seq == 3)
    assert cur is not None and cur.total == 4
    ground.send(ground.mav.mission_set_current_encode(1, 1, 9))  # out of range
    text = ground.wait("STATUSTEXT", 2.0)
    assert (
        text is not None
        and b"out of range" in bytes(text.text, "ascii", "ignore")
        or ("out of range" in str(text.text))
    )
    ground.send(ground.mav.mission_clear_all_encode(1, 1, MISSION))
    assert ground.wait("MISSION_ACK", 1.0).type == ACCEPTED
    assert v.mission() == () and len(v.mission(FENCE)) == 3
    ground.send(ground.mav.mission_clear_all_encode(1, 1, mavlink.MAV_MISSION_TYPE_ALL))
    assert ground.wait("MISSION_ACK", 1.0).type == ACCEPTED
    assert v.mission(FENCE) == ()
    got, _ = ground.download()
    assert got == []


def test_legacy_mission_request_gets_mission_item_in_degrees(rig):
    fleet, v, ground = rig
    sent = items(2)
    assert ground.upload(sent, request_wait_s=0.5)[0] == ACCEPTED
    ground.send(ground.mav.mission_request_encode(1, 1, 1, MISSION))
    m = ground.wait("MISSION_ITEM", 1.0)
    assert m is not None and m.seq == 1
    # float32 degrees: the precision MISSION_ITEM has (why it is deprecated)
    assert m.x == f32(sent[1].x * 1e-7) and m.y == f32(sent[1].y * 1e-7)


UPLOAD_FAULTS = [
    # (kind, seq, times, client's result, what the vehicle stores: "new" | "old" | "partial")
    (FaultKind.COUNT_NO_RESPONSE, 0, None, None, "old"),
    (FaultKind.COUNT_NO_RESPONSE, 0, 1, ACCEPTED, "new"),
    (FaultKind.REQUEST_NO_RESPONSE, 1, None, mavlink.MAV_MISSION_OPERATION_CANCELLED, "old"),
    (FaultKind.REQUEST_NO_RESPONSE, 1, 1, ACCEPTED, "new"),
    (FaultKind.REQUEST_WRONG_SEQ, 1, None, "not accepted", "old"),
    (FaultKind.REQUEST_ERROR_ACK, 0, None, mavlink.MAV_MISSION_ERROR, "old"),
    (FaultKind.REQUEST_ERROR_ACK, 1, None, mavlink.MAV_MISSION_ERROR, "old"),
    (FaultKind.FINAL_ACK_NO_RESPONSE, 0, None, mavlink.MAV_MISSION_ERROR, "new"),
    (FaultKind.FINAL_ACK_ERROR, 0, None, mavlink.MAV_MISSION_ERROR, "old"),
    (FaultKind.FINAL_ACK_EARLY, 3, None, ACCEPTED, "partial"),
]


@pytest.mark.parametrize(("kind", "seq", "times", "expect", "stored"), UPLOAD_FAULTS)
def test_scripted_upload_faults(rig, kind, seq, times, expect, stored):
    """QGroundControl's MockLinkMissionItemHandler failure modes, upload side."""
    fleet, v, ground = rig
    old, new = items(2), items(6)
    assert ground.upload(old, request_wait_s=0.5)[0] == ACCEPTED
    v.faults.add(kind, seq=seq, times=times)
    result, events = ground.upload(new, request_wait_s=0.5, retries=3)
    v.faults.clear_protocol()
    if expect == "not accepted":
        assert result != ACCEPTED, events
    else:
        assert result == expect, events
    got, _ = ground.download()
    want = {"old": old, "new": new, "partial": new[:seq]}[stored]
    assert same(want, got), (kind, len(got))


DOWNLOAD_FAULTS = [
    (FaultKind.LIST_NO_RESPONSE, 0, None, False),
    (FaultKind.LIST_NO_RESPONSE, 0, 1, True),
    (FaultKind.ITEM_NO_RESPONSE, 1, None, False),
    (FaultKind.ITEM_NO_RESPONSE, 1, 1, True),
    (FaultKind.ITEM_WRONG_SEQ, 0, None, False),
    (FaultKind.ITEM_WRONG_SEQ, 1, 1, True),
    (FaultKind.ITEM_ERROR_ACK, 1, None, False),
]


@pytest.mark.parametrize(("kind", "seq", "times", "ok"), DOWNLOAD_FAULTS)
def test_scripted_download_faults(rig, kind, seq, times, ok):
    fleet, v, ground = rig
    sent = items(4)
    assert ground.upload(sent, request_wait_s=0.5)[0] == ACCEPTED
    v.faults.add(kind, seq=seq, times=times)
    got, events = ground.download(retries=2)
    v.faults.clear_protocol()
    if ok:
        assert got is not None and same(sent, got), events
    else:
        assert got is None, events


def test_dead_vehicle_is_silent_and_comes_back(rig):
    fleet, v, ground = rig
    v.set_dead(True)
    ground.collect(0.3)  # drain what was in flight
    assert ground.wait("HEARTBEAT", 1.3) is None
    ground.send(ground.mav.mission_request_list_encode(1, 1, MISSION))
    assert ground.wait("MISSION_COUNT", 0.5) is None
    v.set_dead(False)
    assert ground.wait("HEARTBEAT", 2.2) is not None


def test_reboot_loses_the_mission_and_restarts_boot_time(rig):
    fleet, v, ground = rig
    assert ground.upload(items(5), request_wait_s=0.5)[0] == ACCEPTED
    assert ground.upload(items(3, FENCE), FENCE, request_wait_s=0.5)[0] == ACCEPTED
    reboots = v.reboots
    before = ground.wait("GLOBAL_POSITION_INT", 2.0).time_boot_ms
    v.request_reboot(downtime_s=1.5)
    ground.collect(0.2)
    assert ground.wait("HEARTBEAT", 1.0) is None  # down
    pos = ground.wait("GLOBAL_POSITION_INT", 3.0)
    assert pos is not None and pos.time_boot_ms < before + 1000
    assert v.mission() == () and v.mission(FENCE) == ()
    assert ground.download()[0] == []
    # the reboot command does the same (disarmed only), after its COMMAND_ACK
    ack = ground.command(mavlink.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert v.call(lambda: v.reboots) == reboots + 2  # it reboots right after the ACK leaves


def test_latency_delays_every_answer(rig):
    fleet, v, ground = rig
    v.faults.latency_s = 0.15
    ground.collect(0.4)
    t0 = time.monotonic()
    ground.send(ground.mav.mission_request_list_encode(1, 1, MISSION))
    m = ground.wait("MISSION_COUNT", 2.0)
    assert m is not None
    assert time.monotonic() - t0 >= 0.3  # a lower bound: 0.15 s each way
    v.faults.latency_s = 0.0


def test_fast_framing_matches_pymavlink_byte_for_byte():
    # Vehicle.pack frames the mission protocol and the heartbeat itself (unsigned): the same
    # bytes pymavlink's pack gives, NaN, zero tails and large values included
    from sitl.clock import SimClock
    from sitl.endpoint import _FAST_PACK
    from sitl.vehicle import Vehicle

    v = Vehicle(7, (30.75, 103.93, 500.0), SimClock(), streams="heartbeat")
    mav = v.mav
    nan = float("nan")
    msgs = [
        mav.heartbeat_encode(2, 3, 217, 3, 4),
        mav.mission_request_encode(255, 190, 199, 0),
        mav.mission_request_int_encode(255, 190, 0, 1),
        mav.mission_count_encode(255, 190, 200, 0),
        mav.mission_ack_encode(255, 190, 0, 0),
        mav.mission_ack_encode(255, 190, 13, 1),
        mav.mission_item_int_encode(
            255, 190, 5, 3, 16, 0, 1, 0.0, 0.0, 0.0, nan, 307503000, 1039306000, 10.25, 0
        ),
        mav.mission_item_int_encode(255, 190, 0, 0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0, 0),
        mav.mission_item_encode(255, 190, 3, 3, 16, 0, 1, 1.0, 2.0, 3.0, 4.0, 30.7, 103.9, 5.0, 0),
    ]
    assert {type(m).id for m in msgs} == set(_FAST_PACK)
    msgs.append(mav.statustext_encode(4, b"PreArm: x", 7, 0))  # a field named id (pymavlink's)
    for seq, msg in enumerate(msgs):
        mav.seq = (seq * 37) % 256
        assert v.pack(msg) == bytes(msg.pack(mav)), msg.get_type()
