"""The mission transaction on the ground side: upload (MISSION_COUNT, the items the vehicle
requests, its MISSION_ACK) and download (MISSION_REQUEST_LIST, MISSION_REQUEST_INT per item,
our MISSION_ACK), each a transfer step driven by the vehicle's ``Inbox``, with the
devguide's timeouts and retries as the vehicle's measured round trips adapt them
(``transfer.RetryPolicy``, ``protocol.Vehicle.wait_s``): every exchange sent once gives a
sample (MISSION_COUNT -> the first request, an item -> the next request or the final ACK,
MISSION_REQUEST_LIST -> MISSION_COUNT, a request -> its item).

ArduPilot's ways are expected: MAV_MISSION_INVALID_SEQUENCE for an item it did not request
is recoverable; MAV_MISSION_ERROR for an item outside an upload means the final ACK was
lost (the read-back then decides) or the vehicle forgot the upload (a reboot: start again).
"""

from __future__ import annotations

import asyncio
from collections.abc import Generator
from typing import Any

from ..model import MissionItem
from .transfer import RetryPolicy, TransferFailed, TransferPeer, sends_left
from .wire import MISSION_TYPE_NAMES, mavlink, message_to_item, mission_result_name

# Upload NACKs after which starting again from MISSION_COUNT can succeed (only if the attempt
# got further than the one before): the vehicle cancelled on its own timeout, or forgot the
# upload (a reboot; ArduPilot answers an item outside an upload with MAV_MISSION_ERROR).
_RESTARTABLE_RESULTS = frozenset(
    {mavlink.MAV_MISSION_OPERATION_CANCELLED, mavlink.MAV_MISSION_ERROR}
)
# An upload's item -> next request time is a round trip only if it is shorter than the
# vehicle's own re-request period (ArduPilot: 1 s); longer ones are not sampled.
_UPLOAD_SAMPLE_MAX_S = 0.8
_MSG_ID_REQUEST_INT = mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT
_REQUEST_INT_CRC = mavlink.MAVLink_mission_request_int_message.crc_extra


async def upload(
    peer: TransferPeer, items: tuple[MissionItem, ...], mission_type: int, policy: RetryPolicy
) -> None:
    """Upload ``items`` (as ``mission_type``); returns once the vehicle accepted them, or
    once every item was requested and sent but the final ACK never came (stats.acked
    False: the read-back decides). Raises TransferFailed."""
    best = -1
    restarts = 0
    while True:
        try:
            assert peer.inbox is not None
            await peer.inbox.run(_upload_steps(peer, items, mission_type, policy, best))
            return
        except TransferFailed as exc:
            if exc.progressed and restarts < policy.restarts:
                restarts += 1
                peer.stats.restarts += 1
                best = exc.highest
                continue
            raise


def _upload_steps(
    peer: TransferPeer,
    items: tuple[MissionItem, ...],
    mission_type: int,
    policy: RetryPolicy,
    best: int,
) -> Generator[float, Any, None]:
    """One upload attempt as a transfer step: MISSION_COUNT, then each item the vehicle
    requests, until its MISSION_ACK.

    Re-sends the last message after the item wait (the devguide's 250 ms, shorter once the
    vehicle's round trip is known) while fast re-sends are left, else after the default
    wait (1500 ms, adapted alike; after the vehicle NACKed our copy of the item always the
    devguide's: its own timer asks for the next); gives up on MISSION_COUNT or an item when
    nothing moves for ``peer.stall_s(policy)``. A missing final ACK
    after the last item (or an error NACK to its re-send) ends the attempt with
    ``stats.acked`` False: the read-back decides.

    Parameters
    ----------
    peer : the vehicle.
    items : the items to store, seq 0 first.
    mission_type : MAV_MISSION_TYPE (mission, fence, rally).
    policy : timeouts and retries.
    best : the highest item requested by an earlier attempt (-1: none); an attempt that
        gets no further is not worth restarting.

    Returns
    -------
    None once the vehicle accepted the items (or the final ACK was lost, as above); raises
    TransferFailed, its ``progressed`` and ``highest`` set for ``upload``'s restarts.
    """
    loop = asyncio.get_running_loop()
    count = len(items)
    ts, tc = peer.target()
    kind = MISSION_TYPE_NAMES.get(mission_type, str(mission_type))
    count_msg = mavlink.MAVLink_mission_count_message(ts, tc, count, mission_type)
    peer.send(count_msg)
    highest = -1  # highest seq requested in this attempt
    last_sent: int | None = None
    tries = 0  # re-sends since the last progress
    # when the message now awaiting its answer went out, if only once (Karn): the item
    # awaiting its successor, or MISSION_COUNT (not a restart's: the last attempt's
    # requests may still be on their way)
    sent_at: float | None = loop.time() if best < 0 else None
    first_at: float | None = sent_at  # when that message first went out (re-sends or not)
    resent_after = 0.0  # the wait after which it was last re-sent
    # (round trip from the first send, the wait that was too short) of the exchange before,
    # answered after a re-send: a NACK of the copy on a clean link shows the re-send needless
    late: tuple[float, float] | None = None
    nacked = False  # the vehicle NACKed our re-send: it has the item, wait for its request
    strikes = 0  # MAV_MISSION_ERROR / CANCELLED NACKs since the last request
    first_nack = ""
    stall_at = loop.time() + peer.stall_s(policy)

    def fail(kind_: str, step: str, message: str, result: str | None = None) -> TransferFailed:
        exc = TransferFailed(kind_, step, message, result)
        exc.progressed = highest > best
        exc.highest = max(highest, best)
        return exc

    def resend() -> None:
        nonlocal tries, sent_at
        tries += 1
        sent_at = None  # Karn: no round-trip sample from a re-sent item
        peer.stats.retries += 1
        peer.stats.count_retry("MISSION_COUNT" if last_sent is None else "upload item")
        if last_sent is None:
            peer.send(count_msg)
        else:
            peer.send_item(items, last_sent)

    while True:
        peer.check_live()
        now = loop.time()
        if now >= stall_at:
            if last_sent is None:
                raise fail(
                    "timeout",
                    "MISSION_COUNT",
                    f"{kind} upload: no answer to MISSION_COUNT "
                    f"(sent {tries + 1} times in {peer.stall_s(policy):.1f} s)",
                )
            if highest == count - 1:
                peer.stats.acked = False
                peer.stats.notes.append(f"no MISSION_ACK after the last {kind} item")
                return
            raise fail(
                "timeout",
                f"item {highest + 1}",
                f"{kind} upload: no request for item {highest + 1} of {count} after "
                f"item {last_sent} for {peer.stall_s(policy):.1f} s (re-sent it {tries} times)",
            )
        # After an item, the devguide's item timeout (250 ms): re-sending it soon gets a
        # lost item through without waiting for the vehicle's own re-request (ArduPilot:
        # 1 s). Once the fast re-sends are used up, or the vehicle NACKed one (it has the
        # item and will ask for the next), wait the default timeout between re-sends.
        # Both shorten to the vehicle's round trip once it is known (``peer.wait_s``). After
        # a NACK the vehicle's own re-request moves the upload on (ArduPilot's timer: 1 s),
        # not our re-send, which only draws another NACK: the devguide's wait, unadapted.
        if nacked:
            wait = peer.link.timeout(policy.timeout_s)
        else:
            wait = peer.wait_s(
                policy, tries, last_sent is not None and tries < peer.retries(policy)
            )
        msg = yield min(wait, stall_at - now)
        if msg is None:
            if loop.time() >= stall_at:
                continue  # the stall check above reports it
            # MISSION_COUNT unanswered: re-sent until the stall check above gives up, as long
            # as the devguide's retries would take (a shorter wait sends it more often)
            if highest == count - 1 and tries >= peer.retries(policy):
                peer.stats.acked = False
                peer.stats.notes.append(f"no MISSION_ACK after the last {kind} item")
                return
            resent_after = wait
            resend()
            continue
        mtype = msg.get_type()
        if mtype in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if msg.mission_type != mission_type:
                continue
            seq = msg.seq
            if not 0 <= seq < count:
                continue  # stale, from another transfer; the stall check bounds a loop of them
            nacked = False
            strikes = 0
            new = seq > highest
            if new:
                if sent_at is not None and loop.time() - sent_at < _UPLOAD_SAMPLE_MAX_S:
                    peer.rtt_sample(loop.time() - sent_at)
                late = None
                if tries > 0 and first_at is not None:
                    late = (loop.time() - first_at, resent_after)
                highest = seq
                tries = 0
                stall_at = loop.time() + peer.stall_s(policy)
            elif seq == last_sent:
                peer.stats.rerequests += 1
            if last_sent is None:
                tries = 0
            peer.send_item(items, seq)
            last_sent = seq
            sent_at = loop.time() if new else None  # Karn: an item sent before gives none
            first_at = sent_at
        elif mtype == "MISSION_ACK":
            if msg.mission_type != mission_type:
                continue
            result = msg.type
            if result == mavlink.MAV_MISSION_ACCEPTED:
                if highest == count - 1 or count == 0:
                    if sent_at is not None and loop.time() - sent_at < _UPLOAD_SAMPLE_MAX_S:
                        peer.rtt_sample(loop.time() - sent_at)  # the last item -> this ACK
                    return
                if last_sent is None:
                    continue  # an ACK from an earlier transfer
                raise fail(
                    "protocol",
                    f"item {highest + 1}",
                    f"{kind} upload: the vehicle sent MISSION_ACK ACCEPTED after item "
                    f"{highest} of {count}, without requesting the rest",
                    mission_result_name(result),
                )
            if result == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                # ArduPilot's answer to an item it did not request (our re-send crossed
                # its next request): recoverable, the vehicle requests again.
                peer.stats.invalid_sequence += 1
                if tries > 0:
                    if peer.clean_link():
                        # it had the item and nothing is being lost: we re-sent too soon
                        peer.spurious_resend(wait)
                    nacked = True
                elif late is not None and peer.clean_link():
                    # the item now awaiting its answer went out once, as requested: the NACK
                    # is of our copy of the one before, whose answer crossed it. On a link
                    # that loses nothing the first send got through, so its late answer is
                    # its round trip (RFC 4015's response to a spurious re-send: the RTO
                    # learns it), and the re-send was needless.
                    rtt, too_short = late
                    late = None
                    if rtt < _UPLOAD_SAMPLE_MAX_S:
                        peer.rtt_sample(rtt)
                    peer.spurious_resend(too_short)
                # (else, on a lossy link, a late NACK of an earlier copy, passed over)
                continue
            name = mission_result_name(result)
            if result in _RESTARTABLE_RESULTS:
                if strikes == 0 and highest == count - 1 and tries > 0:
                    # We re-sent the last item because its ACK did not come; a vehicle
                    # that already finished answers an item outside an upload with
                    # MAV_MISSION_ERROR (ArduPilot does). Whether it stored the mission,
                    # the read-back says.
                    peer.stats.acked = False
                    peer.stats.notes.append(
                        f"final {kind} MISSION_ACK lost; the re-sent last item got {name}"
                    )
                    return
                strikes += 1
                if strikes == 1:
                    # Maybe stale (an answer to an earlier duplicate): ask once more. A
                    # vehicle that forgot the upload (cancelled, rebooted) NACKs again.
                    first_nack = name
                    resend()
                    continue
                name = first_nack
            step = "MISSION_COUNT" if last_sent is None else f"item {last_sent}"
            what = (
                "in answer to MISSION_COUNT"
                if last_sent is None
                else f"after item {last_sent} of {count}"
            )
            exc = fail("rejected", step, f"{kind} upload rejected with {name} {what}", name)
            if result not in _RESTARTABLE_RESULTS:
                exc.progressed = False  # a refusal of this mission or of us: do not retry
            raise exc


async def download(
    peer: TransferPeer, mission_type: int, policy: RetryPolicy
) -> tuple[MissionItem, ...]:
    """Read the vehicle's ``mission_type`` items back. Raises TransferFailed."""
    received: dict[int, MissionItem] = {}
    count_before: int | None = None
    restarts = 0
    while True:
        assert peer.inbox is not None
        count = await peer.inbox.run(_count_steps(peer, mission_type, policy))
        if count_before is not None and count != count_before:
            received.clear()  # the vehicle's mission changed under us
        count_before = count
        have = len(received)
        try:
            assert peer.inbox is not None
            await peer.inbox.run(_item_steps(peer, count, received, mission_type, policy))
        except TransferFailed:
            if len(received) > have and restarts < policy.restarts:
                restarts += 1
                peer.stats.restarts += 1
                continue
            raise
        ts, tc = peer.target()
        peer.send(
            mavlink.MAVLink_mission_ack_message(ts, tc, mavlink.MAV_MISSION_ACCEPTED, mission_type)
        )
        return tuple(received[i] for i in range(count))


def _refusal(peer: TransferPeer, msg: Any, strikes: list[int]) -> str | None:
    """A download-side error ACK: its MAV_MISSION_RESULT name if it counts as a refusal.

    Answers to our upload's last re-sent items can still be on their way when the
    download starts (a finished vehicle NACKs them with MAV_MISSION_ERROR); those are
    ignored for a second (or four round trips), and any other error must answer three
    requests of one step before it counts: a stale NACK costs one re-send, not the drone.
    """
    if msg.type in (mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_INVALID_SEQUENCE):
        return None
    loop = asyncio.get_running_loop()
    if loop.time() - peer.last_item_sent_at < max(1.0, 4 * peer.link.rto()):
        note = f"stale {mission_result_name(msg.type)} ignored"
        if note not in peer.stats.notes:
            peer.stats.notes.append(note)
        return None
    strikes[0] += 1
    return mission_result_name(msg.type) if strikes[0] >= 3 else ""


def _count_steps(
    peer: TransferPeer, mission_type: int, policy: RetryPolicy
) -> Generator[float, Any, int]:
    """MISSION_REQUEST_LIST until the vehicle's MISSION_COUNT: the item count it holds (a
    step's wait between sends, ``peer.wait_s``; given up as ``sends_left`` says)."""
    ts, tc = peer.target()
    kind = MISSION_TYPE_NAMES.get(mission_type, str(mission_type))
    request = mavlink.MAVLink_mission_request_list_message(ts, tc, mission_type)
    loop = asyncio.get_running_loop()
    attempt = 0
    strikes = [0]
    first_at = loop.time()
    while sends_left(peer, policy, attempt, first_at, False):
        if attempt:
            peer.stats.retries += 1
            peer.stats.count_retry("MISSION_REQUEST_LIST")
        attempt += 1
        peer.send(request)
        sent_at = loop.time()
        until = sent_at + peer.wait_s(policy, attempt - 1, False)
        while (left := until - loop.time()) > 0:
            msg = yield left
            if msg is None:
                break
            mtype = msg.get_type()
            if getattr(msg, "mission_type", 0) != mission_type:
                continue
            if mtype == "MISSION_COUNT":
                if attempt == 1:
                    peer.rtt_sample(loop.time() - sent_at)
                return int(msg.count)
            if mtype == "MISSION_ACK":
                name = _refusal(peer, msg, strikes)
                if name:
                    raise TransferFailed(
                        "rejected",
                        "read-back MISSION_REQUEST_LIST",
                        f"{kind} read-back refused with {name}",
                        name,
                    )
                if name == "":
                    break  # ask again at once
    raise TransferFailed(
        "timeout",
        "read-back MISSION_REQUEST_LIST",
        f"{kind} read-back: no MISSION_COUNT in answer to MISSION_REQUEST_LIST "
        f"(sent {attempt} times)",
    )


def _item_steps(
    peer: TransferPeer,
    count: int,
    received: dict[int, MissionItem],
    mission_type: int,
    policy: RetryPolicy,
) -> Generator[float, Any, None]:
    """MISSION_REQUEST_INT for every item not yet in ``received`` (seq -> item), in order (the
    item wait between sends, ``peer.wait_s``; given up as ``sends_left`` says)."""
    loop = asyncio.get_running_loop()
    ts, tc = peer.target()
    kind = MISSION_TYPE_NAMES.get(mission_type, str(mission_type))
    timed_out_wait = 0.0  # the wait after which a request was last re-sent
    for seq in range(count):
        if seq in received:
            continue
        # packed once, framed again for each re-send (the fast path; signed: pymavlink)
        request = peer.link.codec.payload(_MSG_ID_REQUEST_INT, (seq, ts, tc, mission_type))
        got = False
        attempt = 0
        strikes = [0]
        first_at = loop.time()
        while not got and sends_left(peer, policy, attempt, first_at, True):
            peer.check_live()
            if attempt:
                peer.stats.retries += 1
                peer.stats.count_retry("read-back item")
            attempt += 1
            peer.send_frame(peer.link.codec.frame(_MSG_ID_REQUEST_INT, _REQUEST_INT_CRC, request))
            sent_at = loop.time()
            wait = peer.wait_s(policy, attempt - 1, True)
            until = sent_at + wait
            while (left := until - loop.time()) > 0:
                msg = yield left
                if msg is None:
                    timed_out_wait = wait
                    break
                mtype = msg.get_type()
                if getattr(msg, "mission_type", 0) != mission_type:
                    continue
                if mtype in ("MISSION_ITEM_INT", "MISSION_ITEM"):
                    if msg.seq == seq:
                        if attempt == 1:
                            peer.rtt_sample(loop.time() - sent_at)
                        received[seq] = message_to_item(msg)
                        got = True
                        break
                    if msg.seq in received and timed_out_wait > 0.0:
                        # a late answer to a request we already re-sent and got: too soon
                        peer.spurious_resend(timed_out_wait)
                    continue  # out of sequence: dropped, as the spec says
                if mtype == "MISSION_ACK":
                    name = _refusal(peer, msg, strikes)
                    if name:
                        raise TransferFailed(
                            "rejected",
                            f"read-back item {seq}",
                            f"{kind} read-back refused at item {seq} of {count} with {name}",
                            name,
                        )
                    if name == "":
                        break  # ask again at once
        if not got:
            raise TransferFailed(
                "timeout",
                f"read-back item {seq}",
                f"{kind} read-back: no item {seq} of {count} (requested {attempt} times)",
            )
