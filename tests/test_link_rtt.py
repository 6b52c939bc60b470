"""Waits that adapt to each vehicle's round trip (RFC 6298): the estimator's arithmetic,
Karn's rule in every step that samples, the bounds of every wait (never longer than the
devguide's, never under the floor), a step that never gives up sooner for waiting less, and
real uploads on loopback (a clean link ends near the floor; a slow one is waited for)."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path
from typing import Any

import pytest
from upload_kit import by_id, run, sitl_show

from showgen.link.fleet_file import Connection
from showgen.link.mission_transfer import _item_steps, _upload_steps
from showgen.link.param_transfer import param_steps
from showgen.link.protocol import NetworkLink, Vehicle
from showgen.link.transfer import Inbox, RetryPolicy, RttEstimator, TransferFailed
from showgen.link.wire import Codec, item_to_message, mavlink
from showgen.model import MissionItem

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
POLICY = RetryPolicy()


# ---- the estimator -------------------------------------------------------------------------


def test_estimator_gives_rfc_6298_values() -> None:
    est = RttEstimator()
    assert est.rto() is None and est.samples == 0
    # worked by hand from RFC 6298 section 2 (alpha 1/8, beta 1/4, K 4, G 1 ms)
    expected = [  # sample -> (SRTT, RTTVAR, RTO)
        (0.100, (0.100, 0.050, 0.300)),
        (0.200, (0.1125, 0.0625, 0.3625)),
        (0.050, (0.1046875, 0.0625, 0.3546875)),
        (0.050, (0.0978515625, 0.060546875, 0.3400390625)),
    ]
    for sample, (srtt, rttvar, rto) in expected:
        est.sample(sample)
        assert est.srtt == pytest.approx(srtt, abs=1e-12)
        assert est.rttvar == pytest.approx(rttvar, abs=1e-12)
        assert est.rto() == pytest.approx(rto, abs=1e-12)
    assert est.samples == 4


def test_estimator_granularity_and_ceiling() -> None:
    steady = RttEstimator()
    for _ in range(200):
        steady.sample(0.120)  # a radio's fixed latency: RTTVAR decays towards 0
    assert steady.rttvar < 1e-6
    assert steady.rto() == pytest.approx(0.121, abs=1e-5)  # SRTT + G (1 ms)
    assert steady.rto(0.04) == pytest.approx(0.160, abs=1e-5)  # the waits' G: the floor
    slow = RttEstimator()
    slow.sample(30.0)
    assert slow.rto() == RttEstimator.RTO_MAX_S


# ---- the waits -------------------------------------------------------------------------------

RTOS = [None, 0.0, 1e-4, 0.005, 0.039, 0.04, 0.041, 0.1, 0.249, 0.25, 0.3, 1.0, 1.6, 10.0]
LOSSES = [0.0, 0.05, 0.2, 0.3, 0.6]


def test_every_wait_is_at_most_the_devguides_and_at_least_the_floor() -> None:
    for loss in LOSSES:
        for tries in range(POLICY.max_retries + 3):
            today_item = POLICY.item_wait_s(tries, loss)
            for rto in RTOS:
                item = POLICY.item_wait_s(tries, loss, rto)
                step = POLICY.step_wait_s(tries, loss, rto)
                assert POLICY.floor_s <= item <= today_item, (loss, tries, rto)
                assert POLICY.floor_s <= step <= POLICY.timeout_s, (loss, tries, rto)
                if rto is None or rto >= POLICY.item_timeout_s:
                    assert item == today_item  # not proven faster: the devguide's
                if rto is None or rto >= POLICY.timeout_s:
                    assert step == POLICY.timeout_s
    # before any sample, today's values
    assert POLICY.item_wait_s(0) == 0.25 and POLICY.step_wait_s(0) == 1.5
    # a fast vehicle: the floor, doubling past half the retries (5 // 2 on a clean link)
    waits = [POLICY.item_wait_s(t, 0.0, 0.002) for t in range(7)]
    assert waits == pytest.approx([0.04, 0.04, 0.04, 0.08, 0.16, 0.32, 0.64])
    assert POLICY.step_wait_s(20, 0.0, 0.002) == 1.5  # the doubling stops at the devguide's


def _vehicle() -> Vehicle:
    link = NetworkLink(0, Connection("udpout", "127.0.0.1", 9), Codec(), (1,))
    return Vehicle(link, 1)


def test_a_vehicles_wait_is_never_longer_than_todays() -> None:
    async def main() -> None:
        for samples in ([], [0.0005] * 20, [0.03] * 20, [0.2] * 20, [2.0] * 20, [0.001, 0.3] * 10):
            v = _vehicle()
            for s in samples:
                v.rtt_sample(s)
            for spurious in (None, 0.03, 0.4):
                if spurious is not None:
                    v.spurious_resend(spurious)
                for tries in range(12):
                    for item in (True, False):
                        today = v.link.timeout(
                            POLICY.item_wait_s(tries) if item else POLICY.timeout_s
                        )
                        wait = v.wait_s(POLICY, tries, item)
                        assert POLICY.floor_s <= wait <= today, (samples, tries, item)
                        if not samples:
                            assert wait == today

    asyncio.run(main())


# ---- Karn's rule: no sample from an exchange sent more than once -------------------------------


def _items(n: int) -> tuple[MissionItem, ...]:
    return tuple(
        MissionItem(k, 3, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, 307503000 + k, 1039306000, 10.0)
        for k in range(n)
    )


def _request(seq: int) -> Any:
    return mavlink.MAVLink_mission_request_int_message(255, 190, seq, MISSION)


def _ack(result: int) -> Any:
    return mavlink.MAVLink_mission_ack_message(255, 190, result, MISSION)


def test_karn_in_the_upload() -> None:
    async def main() -> None:
        v = _vehicle()
        steps = _upload_steps(v, _items(4), MISSION, POLICY, -1)
        steps.send(None)  # MISSION_COUNT out
        steps.send(_request(0))  # its first answer: MISSION_COUNT -> request 0
        assert v.rtt.samples == 1
        steps.send(None)  # item 0 timed out: re-sent
        steps.send(_request(1))  # the answer to item 0 sent twice: no sample
        assert v.rtt.samples == 1
        steps.send(_request(1))  # the vehicle asks again (it missed item 1): sent twice
        steps.send(_request(2))
        assert v.rtt.samples == 1
        steps.send(_request(3))  # item 2 went out once: item 2 -> request 3
        assert v.rtt.samples == 2
        with pytest.raises(StopIteration):
            steps.send(_ack(mavlink.MAV_MISSION_ACCEPTED))  # item 3 -> the final ACK
        assert v.rtt.samples == 3
        # a restart's MISSION_COUNT gives none: the last attempt's requests may be late
        again = _upload_steps(v, _items(4), MISSION, POLICY, 1)
        again.send(None)
        again.send(_request(0))
        assert v.rtt.samples == 3

    asyncio.run(main())


def test_karn_in_the_read_back_and_a_late_duplicate_is_dropped() -> None:
    async def main() -> None:
        v = _vehicle()
        items = _items(3)
        received: dict[int, MissionItem] = {}
        steps = _item_steps(v, 3, received, MISSION, POLICY)
        answer = [item_to_message(it, 255, 190) for it in items]
        steps.send(None)  # request 0 out
        steps.send(None)  # timed out: re-sent
        steps.send(answer[0])  # may answer either request: no sample
        assert v.rtt.samples == 0 and 0 in received
        steps.send(answer[0])  # the other request's late answer: dropped, the wait noted
        assert v.link.spurious == 1 and v.link.resend_floor_s > 0
        steps.send(answer[1])  # request 1 went out once
        assert v.rtt.samples == 1
        with pytest.raises(StopIteration):
            steps.send(answer[2])
        assert v.rtt.samples == 2
        assert [received[k] for k in range(3)] == list(items)

    asyncio.run(main())


def test_karn_in_the_parameter_step() -> None:
    async def main() -> None:
        v = _vehicle()
        value = mavlink.MAVLink_param_value_message(b"WPNAV_SPEED", 500.0, 9, 900, 1)
        other = mavlink.MAVLink_param_value_message(b"WPNAV_ACCEL", 250.0, 9, 900, 2)
        steps = param_steps(v, "WPNAV_SPEED", 500.0, POLICY)
        steps.send(None)
        steps.send(None)  # timed out: PARAM_SET again
        steps.send(other)  # a late answer to another step: passed over
        with pytest.raises(StopIteration) as done:
            steps.send(value)
        assert done.value.value == 500.0 and v.rtt.samples == 0
        steps = param_steps(v, "WPNAV_SPEED", 500.0, POLICY)
        steps.send(None)
        with pytest.raises(StopIteration):
            steps.send(value)
        assert v.rtt.samples == 1

    asyncio.run(main())


# ---- shorter waits, same patience ------------------------------------------------------------


def test_a_fast_vehicle_that_goes_silent_is_given_the_devguides_time() -> None:
    policy = RetryPolicy(timeout_s=0.3, retries=2, floor_s=0.01)  # devguide-like, scaled down

    async def main() -> tuple[float, int]:
        v = _vehicle()
        for _ in range(10):
            v.rtt_sample(0.0005)  # it answered in half a millisecond
        assert v.wait_s(policy, 0, False) == pytest.approx(0.0105, abs=1e-3)
        v.inbox = Inbox(asyncio.get_running_loop())
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        with pytest.raises(TransferFailed, match="no PARAM_VALUE"):
            await v.inbox.run(param_steps(v, "WPNAV_SPEED", 500.0, policy))
        return loop.time() - t0, v.stats.sent

    elapsed, sent = asyncio.run(main())
    # today: 3 sends 0.3 s apart, given up after 0.9 s; now sent more often, given up no sooner
    assert elapsed >= 0.9 - 0.01
    assert elapsed < 0.9 + 0.3 + 0.1
    assert sent > 3


# ---- real sockets, loopback ------------------------------------------------------------------


def test_a_clean_loopback_upload_ends_with_its_rto_near_the_floor(tmp_path: Path) -> None:
    with sitl_show(tmp_path, drones=2, items=12) as (folder, fleet_yaml, _fleet):
        results = by_id(run(folder, fleet_yaml))
    for r in results.values():
        assert r.verified, r.reason
        # COUNT, 12 items and the ACK, MISSION_REQUEST_LIST and 12 read-back requests
        assert r.rtt_samples >= 20
        assert r.rto_s is not None and r.rto_s <= 2 * POLICY.floor_s, r.rto_s
        # its item wait is the floor's now, not the devguide's 250 ms
        assert POLICY.item_wait_s(0, 0.0, r.rto_s) <= 2 * POLICY.floor_s
        assert r.as_dict()["rto_ms"] == pytest.approx(r.rto_s * 1e3, abs=0.1)


@pytest.mark.slow
def test_a_radio_like_round_trip_is_waited_for(tmp_path: Path) -> None:
    # 60 ms each way (a SiK radio's order): the RTO settles above the 120 ms round trip, so
    # the waits neither drop to the floor nor flood the vehicle with re-sends
    with sitl_show(tmp_path, drones=2, items=12, latency_s=0.06) as (folder, fleet_yaml, _f):
        results = by_id(run(folder, fleet_yaml))
    for r in results.values():
        assert r.verified, r.reason
        assert r.rto_s is not None and 0.12 < r.rto_s < 0.6, r.rto_s
        assert r.retries <= 3, r.retries_by_step
        assert not math.isnan(r.time_s)


def test_a_late_nack_of_an_earlier_resend_does_not_slow_the_next_item() -> None:
    async def main() -> None:
        v = _vehicle()
        for _ in range(10):
            v.rtt_sample(0.0005)
        steps = _upload_steps(v, _items(4), MISSION, POLICY, -1)
        steps.send(None)
        steps.send(_request(0))
        steps.send(None)  # item 0 re-sent too soon: the vehicle had it
        fast = steps.send(_request(1))  # its request crossed our re-send; item 1 out once
        assert fast == pytest.approx(POLICY.floor_s, abs=0.005)
        # the vehicle's NACK of our needless copy of item 0 arrives now: item 1 still waits
        # the fast item wait, not the default one meant for an item the vehicle holds
        after = steps.send(_ack(mavlink.MAV_MISSION_INVALID_SEQUENCE))
        assert after == pytest.approx(fast, abs=0.005)
        assert v.stats.invalid_sequence == 1
        steps.send(None)  # item 1 re-sent; a NACK now says the vehicle holds it
        held = steps.send(_ack(mavlink.MAV_MISSION_INVALID_SEQUENCE))
        assert held >= POLICY.timeout_s - 0.01

    asyncio.run(main())


def test_a_needless_resend_on_a_clean_link_teaches_the_rto_its_round_trip() -> None:
    # RFC 4015's response to a spurious retransmission: on a link that loses nothing, the
    # NACK of our copy proves the first send arrived, so the late answer is its round trip
    async def main() -> None:
        v = _vehicle()
        v.rx_packets = 60  # 60 packets heard, none missing: a clean link
        for _ in range(10):
            v.rtt_sample(0.0005)
        steps = _upload_steps(v, _items(4), MISSION, POLICY, -1)
        steps.send(None)
        steps.send(_request(0))
        before = v.rtt.samples
        steps.send(None)  # item 0 re-sent after the floor
        await asyncio.sleep(0.06)  # its answer comes 60 ms after the first send
        steps.send(_request(1))  # answered: a re-sent exchange, no sample yet (Karn)
        assert v.rtt.samples == before
        steps.send(_ack(mavlink.MAV_MISSION_INVALID_SEQUENCE))  # the NACK of our copy
        assert v.rtt.samples == before + 1
        assert v.rtt.srtt is not None and v.rtt.srtt > 0.005  # 1/8 of the 60 ms sample
        assert v.link.spurious == 1
        assert v.link.resend_floor_s == pytest.approx(2 * POLICY.floor_s, abs=0.01)

    asyncio.run(main())
