"""The ground side of the MAVLink mission protocol, for many vehicles on one socket per network.

One ``NetworkLink`` owns a UDP socket (read by the event loop's selector) and a pymavlink
codec; it routes every message to the ``Vehicle`` of its source system id and answers each
vehicle at the address that system id was last heard from. A ``Vehicle`` runs the mission
protocol (upload, download) as a coroutine with the devguide's timeouts and retries,
https://mavlink.io/en/services/mission.html ("Timeouts and Retries": 1500 ms default,
250 ms for mission items, 5 retries), which are the floor; they stretch with the measured
round trip (RFC 6298) and back off on a fleet too slow to answer, and the retries grow with
the loss measured from the vehicle's packet sequence numbers.

ArduPilot's ways are expected: MAV_MISSION_INVALID_SEQUENCE for an item it did not request
is recoverable; MAV_MISSION_ERROR for an item outside an upload means the final ACK was
lost (the read-back then decides) or the vehicle forgot the upload (a reboot: start again).
"""

from __future__ import annotations

import asyncio
import math
import socket
from collections import deque
from collections.abc import Generator
from dataclasses import dataclass, field
from typing import Any, TypeVar

from ..errors import ShowgenError
from ..model import MissionItem
from .fleet import Connection
from .wire import (
    GCS_COMPID,
    GCS_SYSID,
    MISSION_ITEM_INT_CRC_EXTRA,
    MISSION_TYPE_NAMES,
    MSG_ID_MISSION_ITEM_INT,
    Codec,
    item_payload,
    mavlink,
    message_to_item,
    mission_result_name,
)

_MISSION_MESSAGES = frozenset(
    {
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_ACK",
        "MISSION_COUNT",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "PARAM_VALUE",
    }
)
# Upload NACKs after which starting again from MISSION_COUNT can succeed (only if the attempt
# got further than the one before): the vehicle cancelled on its own timeout, or forgot the
# upload (a reboot; ArduPilot answers an item outside an upload with MAV_MISSION_ERROR).
_RESTARTABLE_RESULTS = frozenset(
    {mavlink.MAV_MISSION_OPERATION_CANCELLED, mavlink.MAV_MISSION_ERROR}
)
# Messages worth decoding: the heartbeat (armed, component) and the mission protocol.
_DECODED_IDS = frozenset(
    {
        mavlink.MAVLINK_MSG_ID_HEARTBEAT,
        mavlink.MAVLINK_MSG_ID_MISSION_ITEM,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST,
        mavlink.MAVLINK_MSG_ID_MISSION_COUNT,
        mavlink.MAVLINK_MSG_ID_MISSION_ACK,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT,
        mavlink.MAVLINK_MSG_ID_PARAM_VALUE,
    }
)
# An upload's item -> next request time is a round trip only if it is shorter than the
# vehicle's own re-request period (ArduPilot: 1 s); longer ones are not sampled.
_UPLOAD_SAMPLE_MAX_S = 0.8
_READ_BATCH = 256  # datagrams read per selector wake-up at most (others' turn comes after)
_DATAGRAM_MAX = 2048  # a MAVLink 2 packet is at most 280 bytes; a datagram may hold several
_SOCKET_BUFFER_BYTES = 4 * 1024 * 1024  # bursts from hundreds of vehicles must not overflow
_MSG_ID_REQUEST_INT = mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT
_REQUEST_INT_CRC = mavlink.MAVLink_mission_request_int_message.crc_extra
_TIMER_SLACK_S = 0.001  # a wait's timer may fire this early (the loop's clock resolution)
_T = TypeVar("_T")


@dataclass(frozen=True)
class RetryPolicy:
    """Timeouts and retries of the mission protocol (defaults: the MAVLink devguide's).

    ``retries`` is the devguide's 5 on a clean link. On a lossy one (the loss measured from
    the gaps in the vehicle's MAVLink packet sequence numbers) a step gets as many retries as
    make its failure less likely than ``step_failure`` (at most ``max_retries``): 30 % loss
    each way needs 20, where 5 would fail one step in 57. A vehicle that answers nothing
    on a clean link still fails after 5.
    ``restarts``: after a step used up its retries, the whole transfer starts again (keeping
    what a download already holds) — only if the failed attempt made progress.
    """

    timeout_s: float = 1.5
    item_timeout_s: float = 0.25
    retries: int = 5
    restarts: int = 8
    step_failure: float = 1e-6
    max_retries: int = 30

    def retries_at(self, loss: float) -> int:
        """Retries of one step when a fraction ``loss`` of datagrams is lost each way."""
        loss = min(max(loss, 0.0), 0.95)
        p_try = 1.0 - (1.0 - loss) ** 2  # the request or its answer is lost
        if p_try <= 0.0:
            return self.retries
        tries = math.ceil(math.log(self.step_failure) / math.log(p_try))
        return max(self.retries, min(self.max_retries, tries - 1))

    def item_wait_s(self, tries: int, loss: float = 0.0) -> float:
        """Wait for an answer about one item after ``tries`` re-sends: the devguide's 250 ms;
        past half the retries a lossy link needs, doubled each time (at most 2 s), so a fleet
        that is slow to answer (loaded, a stalled process) is not flooded with duplicates."""
        steady = max(1, self.retries_at(loss) // 2)
        factor = 2 ** max(0, tries - steady)
        return min(self.item_timeout_s * factor, max(2.0, self.item_timeout_s))

    def stall_s(self, loss: float = 0.0) -> float:
        """How long a transfer may go without progress before it is abandoned."""
        return self.timeout_s * (self.retries_at(loss) + 1)


class TransferFailed(Exception):
    """A mission transfer that did not complete: ``kind`` is 'timeout', 'rejected' or
    'protocol'; ``step`` says where; ``result`` is the MAV_MISSION_RESULT name if rejected."""

    def __init__(self, kind: str, step: str, message: str, result: str | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.step = step
        self.result = result
        self.progressed = False  # set by an attempt that got further than the one before
        self.highest = -1  # upload: the highest item the vehicle requested so far


@dataclass
class TransferStats:
    """What one vehicle's transfers cost: retries we made, and the vehicle's recoverable NACKs."""

    retries: int = 0  # messages we re-sent after a timeout
    restarts: int = 0  # transfers started again after a step ran out of retries
    invalid_sequence: int = 0  # ArduPilot's NACK for an unrequested item: recoverable
    rerequests: int = 0  # items the vehicle asked for again (it missed our answer)
    sent: int = 0
    received: int = 0
    acked: bool = True  # False: the final MISSION_ACK never came (the read-back decides)
    notes: list[str] = field(default_factory=list)
    retries_by_step: dict[str, int] = field(default_factory=dict)

    def count_retry(self, step: str) -> None:
        self.retries_by_step[step] = self.retries_by_step.get(step, 0) + 1


class Inbox:
    """A vehicle's mission-protocol messages, handed straight to the transfer in progress.

    A transfer step is a generator that yields how long it waits for the next message and
    is sent that message (None: the wait ran out). The link's ``datagram_received`` drives
    it synchronously: no future, timer, task wake-up or loop turn per message. One timer per
    vehicle, re-armed lazily (a later deadline waits for the one armed to fire), ends waits;
    the awaiting coroutine wakes once per step. Messages that arrive while no step waits are
    queued for the next (as an asyncio queue would hold them)."""

    __slots__ = ("_loop", "_queue", "_gen", "_fut", "_deadline", "_timer", "_timer_at")

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._queue: deque[Any] = deque()
        self._gen: Generator[float, Any, Any] | None = None
        self._fut: asyncio.Future[Any] | None = None
        self._deadline = 0.0
        self._timer: asyncio.TimerHandle | None = None
        self._timer_at = 0.0

    def put(self, msg: Any) -> None:
        if self._gen is not None:
            self._advance(msg)
        else:
            self._queue.append(msg)

    async def run(self, gen: Generator[float, Any, _T]) -> _T:
        """Drive the step ``gen`` to its end; its return value (or exception)."""
        fut: asyncio.Future[_T] = self._loop.create_future()
        self._gen, self._fut = gen, fut
        self._advance(None)  # runs it to its first wait
        try:
            return await fut
        finally:
            if self._gen is gen:  # cancelled while waiting
                self._gen = self._fut = None
                gen.close()

    def close(self) -> None:
        """Stop: no step waits any more (the transfer ended), nothing queued is kept."""
        self._queue.clear()
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def _advance(self, msg: Any) -> None:
        gen, fut = self._gen, self._fut
        assert gen is not None and fut is not None
        queue = self._queue
        try:
            wait = gen.send(msg)
            while True:
                if queue:
                    wait = gen.send(queue.popleft())
                elif wait <= 0:
                    wait = gen.send(None)
                else:
                    break
        except StopIteration as stop:
            self._gen = self._fut = None
            if not fut.done():
                fut.set_result(stop.value)
            return
        except Exception as exc:  # noqa: BLE001 (handed to the awaiting coroutine)
            self._gen = self._fut = None
            if not fut.done():
                fut.set_exception(exc)
            return
        deadline = self._loop.time() + wait
        self._deadline = deadline
        timer = self._timer
        if timer is not None:
            if self._timer_at <= deadline:
                return  # fires first; re-armed then for what is left
            timer.cancel()
        self._timer_at = deadline
        self._timer = self._loop.call_at(deadline, self._expire)

    def _expire(self) -> None:
        self._timer = None
        if self._gen is None:
            return
        deadline = self._deadline
        if self._loop.time() + _TIMER_SLACK_S < deadline:
            self._timer_at = deadline
            self._timer = self._loop.call_at(deadline, self._expire)
            return
        self._advance(None)


def _param_id(raw: str | bytes) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


def _addr(a: tuple[Any, ...]) -> str:
    host, port = a[0], a[1]
    return f"[{host}]:{port}" if ":" in str(host) else f"{host}:{port}"


class Vehicle:
    """One (network, sysid): its heartbeat state and the mission-protocol client for it."""

    def __init__(self, link: NetworkLink, sysid: int) -> None:
        self.link = link
        self.sysid = sysid
        self.compid: int | None = None
        self.address: tuple[Any, ...] | None = None
        self.heartbeat: Any | None = None
        self.heard = asyncio.Event()
        self.inbox: Inbox | None = None
        self.stats = TransferStats()
        self.last_item_sent_at = -1e9  # loop time of our last MISSION_ITEM_INT to it
        self._last_seq: dict[int, int] = {}  # per source component
        self.rx_packets = 0
        self.rx_lost = 0  # packets missing from the vehicle's sequence numbers
        self.bad_signatures = 0  # signed packets our key does not verify (or corrupted)
        self.unsigned = 0  # unsigned packets refused (a signing key was given)
        self.unsigned_accepted = 0  # unsigned packets taken (--allow-unsigned)
        self.signed_seen = 0  # packets that carried a signature (a signing fleet)
        self.other_addresses: set[tuple[Any, ...]] = set()  # the same sysid from elsewhere
        self.armed_at: float | None = None  # loop time of the first armed heartbeat seen
        self.heartbeat_at = -1e9  # loop time of the last autopilot heartbeat
        # (items, target, packed MISSION_ITEM_INT payloads) of the upload in progress
        self._payloads: tuple[Any, tuple[int, int], list[bytes | None]] | None = None

    def link_loss(self) -> float:
        """The fraction of this vehicle's packets that did not reach us (0 until we have a
        dozen samples); the link is taken to lose as much the other way."""
        total = self.rx_packets + self.rx_lost
        return self.rx_lost / total if self.rx_packets >= 12 else 0.0

    def retries(self, policy: RetryPolicy) -> int:
        if self.rx_lost == 0:
            return policy.retries  # a clean link: the devguide's count (no log to take)
        return policy.retries_at(self.link_loss())

    def stall_s(self, policy: RetryPolicy) -> float:
        retries = self.retries(policy)
        return max(policy.stall_s(self.link_loss()), (retries + 1) * self.link.rto())

    def count_sequence(self, comp: int, seq: int) -> None:
        """Note one packet of component ``comp`` with sequence number ``seq``."""
        last = self._last_seq.get(comp)
        self._last_seq[comp] = seq
        self.rx_packets += 1
        if last is not None:
            gap = (seq - last - 1) % 256
            if gap < 128:  # a bigger jump is a reboot or a reordering, not loss
                self.rx_lost += gap

    def conflict(self) -> str | None:
        """Why this drone cannot be trusted now: its sysid heard from two addresses."""
        if self.other_addresses and self.address is not None:
            others = ", ".join(sorted(_addr(a) for a in self.other_addresses))
            return (
                f"sysid {self.sysid} is heard from two sources on network {self.link.network}: "
                f"{_addr(self.address)} (first) and {others}; two vehicles share a system id"
            )
        return None

    def check_live(self) -> None:
        """Raise TransferFailed if the vehicle armed or a second source of its sysid
        appeared: nothing more is sent to it."""
        if self.link.refuse_armed and self.armed_at is not None:
            raise TransferFailed(
                "armed", "transfer", "the vehicle armed during the transfer: nothing more sent"
            )
        problem = self.conflict()
        if problem is not None:
            raise TransferFailed("duplicate_sysid", "transfer", problem)

    async def fresh_heartbeat(self, timeout_s: float) -> Any | None:
        """The first autopilot heartbeat that arrives from now on (None after timeout_s)."""
        loop = asyncio.get_running_loop()
        since = loop.time()
        deadline = since + timeout_s
        while loop.time() < deadline:
            if self.heartbeat_at > since:
                return self.heartbeat
            await asyncio.sleep(0.05)
        return None

    @property
    def armed(self) -> bool:
        hb = self.heartbeat
        return bool(hb is not None and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    # ---- routing -------------------------------------------------------------------------

    def on_message(self, msg: Any, mtype: str) -> None:
        self.count_sequence(msg.get_srcComponent(), msg.get_seq())
        if mtype == "HEARTBEAT":
            # The autopilot's heartbeat names the component to talk to; a GCS or a companion
            # computer sharing the system id does not.
            if msg.type == mavlink.MAV_TYPE_GCS or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                return
            if self.compid is None or msg.get_srcComponent() == self.compid:
                self.compid = msg.get_srcComponent()
                self.heartbeat = msg
                self.heartbeat_at = asyncio.get_running_loop().time()
                if self.armed and self.armed_at is None:
                    self.armed_at = self.heartbeat_at
                self.heard.set()
            return
        if mtype not in _MISSION_MESSAGES or self.inbox is None:
            return
        if self.compid is not None and msg.get_srcComponent() != self.compid:
            return
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        if ts not in (0, GCS_SYSID) or tc not in (0, GCS_COMPID):
            return  # another ground station's conversation
        self.stats.received += 1
        self.inbox.put(msg)

    def send(self, msg: Any) -> None:
        self.stats.sent += 1
        if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT:
            self.last_item_sent_at = asyncio.get_running_loop().time()
        self.link.send(self, msg)

    def send_item(self, items: tuple[MissionItem, ...], seq: int) -> None:
        """MISSION_ITEM_INT ``seq`` of ``items``: each item packed once (re-sends, restarts
        and every vehicle's later re-requests frame the same payload again)."""
        target = self._target()
        cache = self._payloads
        if cache is None or cache[0] is not items or cache[1] != target:
            cache = self._payloads = (items, target, [None] * len(items))
        payloads = cache[2]
        p = payloads[seq]
        if p is None:
            p = payloads[seq] = item_payload(self.link.codec, items[seq], *target)
        self.stats.sent += 1
        self.last_item_sent_at = asyncio.get_running_loop().time()
        self.link.send_frame(
            self, self.link.codec.frame(MSG_ID_MISSION_ITEM_INT, MISSION_ITEM_INT_CRC_EXTRA, p)
        )

    def _target(self) -> tuple[int, int]:
        return (
            self.sysid,
            self.compid if self.compid is not None else mavlink.MAV_COMP_ID_AUTOPILOT1,
        )

    def begin(self) -> None:
        """Start listening for mission-protocol messages (drops anything stale)."""
        self.inbox = Inbox(asyncio.get_running_loop())
        self.link.active.add(self)

    def end(self) -> None:
        if self.inbox is not None:
            self.inbox.close()
        self.inbox = None
        self.link.active.discard(self)

    # ---- parameters (GCS_Param.cpp on the vehicle) ----------------------------------------

    async def param(self, name: str, value: float | None, policy: RetryPolicy) -> float:
        """PARAM_SET ``name`` to ``value`` (None: PARAM_REQUEST_READ it) and return the value
        the vehicle reports in PARAM_VALUE. ArduPilot ignores an unknown name (no answer):
        TransferFailed after the retries, naming the parameter."""
        assert self.inbox is not None
        return await self.inbox.run(self._param(name, value, policy))

    def _param(
        self, name: str, value: float | None, policy: RetryPolicy
    ) -> Generator[float, Any, float]:
        loop = asyncio.get_running_loop()
        ts, tc = self._target()
        pid = name.encode("ascii")
        if value is None:
            msg = mavlink.MAVLink_param_request_read_message(ts, tc, pid, -1)
        else:
            msg = mavlink.MAVLink_param_set_message(
                ts, tc, pid, float(value), mavlink.MAV_PARAM_TYPE_REAL32
            )
        step = f"parameter {name}"
        for attempt in range(self.retries(policy) + 1):
            self.check_live()
            if attempt:
                self.stats.retries += 1
                self.stats.count_retry("PARAM_SET" if value is not None else "PARAM_REQUEST_READ")
            self.send(msg)
            until = loop.time() + self.link.timeout(policy.timeout_s)
            while (left := until - loop.time()) > 0:
                got = yield left
                if got is None:
                    break
                if got.get_type() != "PARAM_VALUE":
                    continue
                if _param_id(got.param_id) == name:
                    return float(got.param_value)
        verb = "set" if value is not None else "read"
        raise TransferFailed(
            "param",
            step,
            f"parameter {name}: no PARAM_VALUE after {verb} (sent {attempt + 1} times; "
            "the vehicle may not have this parameter)",
        )

    # ---- upload --------------------------------------------------------------------------

    async def upload(
        self, items: tuple[MissionItem, ...], mission_type: int, policy: RetryPolicy
    ) -> None:
        """Upload ``items`` (as ``mission_type``); returns once the vehicle accepted them, or
        once every item was requested and sent but the final ACK never came (stats.acked
        False: the read-back decides). Raises TransferFailed."""
        best = -1
        restarts = 0
        while True:
            try:
                await self._upload_attempt(items, mission_type, policy, best)
                return
            except TransferFailed as exc:
                if exc.progressed and restarts < policy.restarts:
                    restarts += 1
                    self.stats.restarts += 1
                    best = exc.highest
                    continue
                raise

    async def _upload_attempt(
        self, items: tuple[MissionItem, ...], mission_type: int, policy: RetryPolicy, best: int
    ) -> None:
        assert self.inbox is not None
        await self.inbox.run(self._upload_steps(items, mission_type, policy, best))

    def _upload_steps(
        self, items: tuple[MissionItem, ...], mission_type: int, policy: RetryPolicy, best: int
    ) -> Generator[float, Any, None]:
        loop = asyncio.get_running_loop()
        count = len(items)
        ts, tc = self._target()
        kind = MISSION_TYPE_NAMES.get(mission_type, str(mission_type))
        count_msg = mavlink.MAVLink_mission_count_message(ts, tc, count, mission_type)
        self.send(count_msg)
        highest = -1  # highest seq requested in this attempt
        last_sent: int | None = None
        tries = 0  # re-sends since the last progress
        sent_at: float | None = None  # when the item now awaiting its successor went out once
        nacked = False  # the vehicle NACKed our re-send: it has the item, wait for its request
        strikes = 0  # MAV_MISSION_ERROR / CANCELLED NACKs since the last request
        first_nack = ""
        stall_at = loop.time() + self.stall_s(policy)

        def fail(kind_: str, step: str, message: str, result: str | None = None) -> TransferFailed:
            exc = TransferFailed(kind_, step, message, result)
            exc.progressed = highest > best
            exc.highest = max(highest, best)
            return exc

        def resend() -> None:
            nonlocal tries, sent_at
            tries += 1
            sent_at = None  # Karn: no round-trip sample from a re-sent item
            self.stats.retries += 1
            self.stats.count_retry("MISSION_COUNT" if last_sent is None else "upload item")
            if last_sent is None:
                self.send(count_msg)
            else:
                self.send_item(items, last_sent)

        while True:
            self.check_live()
            now = loop.time()
            if now >= stall_at:
                if last_sent is None:
                    raise fail(
                        "timeout",
                        "MISSION_COUNT",
                        f"{kind} upload: no answer to MISSION_COUNT "
                        f"(sent {tries + 1} times in {self.stall_s(policy):.1f} s)",
                    )
                if highest == count - 1:
                    self.stats.acked = False
                    self.stats.notes.append(f"no MISSION_ACK after the last {kind} item")
                    return
                raise fail(
                    "timeout",
                    f"item {highest + 1}",
                    f"{kind} upload: no request for item {highest + 1} of {count} after "
                    f"item {last_sent} for {self.stall_s(policy):.1f} s (re-sent it {tries} times)",
                )
            # After an item, the devguide's item timeout (250 ms): re-sending it soon gets a
            # lost item through without waiting for the vehicle's own re-request (ArduPilot:
            # 1 s). Once the fast re-sends are used up, or the vehicle NACKed one (it has the
            # item and will ask for the next), wait the default timeout between re-sends.
            # Both stretch to the measured round trip when the link or the vehicles are slow.
            fast = last_sent is not None and not nacked and tries < self.retries(policy)
            wait = self.link.timeout(
                policy.item_wait_s(tries, self.link_loss()) if fast else policy.timeout_s
            )
            msg = yield min(wait, stall_at - now)
            if msg is None:
                if loop.time() >= stall_at:
                    continue  # the stall check above reports it
                if last_sent is None and tries >= self.retries(policy):
                    raise fail(
                        "timeout",
                        "MISSION_COUNT",
                        f"{kind} upload: no answer to MISSION_COUNT "
                        f"(sent {tries + 1} times, {wait:.2g} s apart)",
                    )
                if highest == count - 1 and tries >= self.retries(policy):
                    self.stats.acked = False
                    self.stats.notes.append(f"no MISSION_ACK after the last {kind} item")
                    return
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
                if seq > highest:
                    if sent_at is not None and loop.time() - sent_at < _UPLOAD_SAMPLE_MAX_S:
                        self.link.rtt_sample(loop.time() - sent_at)
                    highest = seq
                    tries = 0
                    stall_at = loop.time() + self.stall_s(policy)
                elif seq == last_sent:
                    self.stats.rerequests += 1
                if last_sent is None:
                    tries = 0
                self.send_item(items, seq)
                last_sent = seq
                sent_at = loop.time()
            elif mtype == "MISSION_ACK":
                if msg.mission_type != mission_type:
                    continue
                result = msg.type
                if result == mavlink.MAV_MISSION_ACCEPTED:
                    if highest == count - 1 or count == 0:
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
                    self.stats.invalid_sequence += 1
                    if tries > 0 and self.link_loss() < 0.02:
                        # it had the item and nothing is being lost: we re-sent too soon
                        self.link.spurious_resend(wait)
                    nacked = True
                    continue
                name = mission_result_name(result)
                if result in _RESTARTABLE_RESULTS:
                    if strikes == 0 and highest == count - 1 and tries > 0:
                        # We re-sent the last item because its ACK did not come; a vehicle
                        # that already finished answers an item outside an upload with
                        # MAV_MISSION_ERROR (ArduPilot does). Whether it stored the mission,
                        # the read-back says.
                        self.stats.acked = False
                        self.stats.notes.append(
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

    # ---- download ------------------------------------------------------------------------

    async def download(self, mission_type: int, policy: RetryPolicy) -> tuple[MissionItem, ...]:
        """Read the vehicle's ``mission_type`` items back. Raises TransferFailed."""
        received: dict[int, MissionItem] = {}
        count_before: int | None = None
        restarts = 0
        while True:
            count = await self._request_count(mission_type, policy)
            if count_before is not None and count != count_before:
                received.clear()  # the vehicle's mission changed under us
            count_before = count
            have = len(received)
            try:
                await self._request_items(count, received, mission_type, policy)
            except TransferFailed:
                if len(received) > have and restarts < policy.restarts:
                    restarts += 1
                    self.stats.restarts += 1
                    continue
                raise
            ts, tc = self._target()
            self.send(
                mavlink.MAVLink_mission_ack_message(
                    ts, tc, mavlink.MAV_MISSION_ACCEPTED, mission_type
                )
            )
            return tuple(received[i] for i in range(count))

    def _refusal(self, msg: Any, strikes: list[int]) -> str | None:
        """A download-side error ACK: its MAV_MISSION_RESULT name if it counts as a refusal.

        Answers to our upload's last re-sent items can still be on their way when the
        download starts (a finished vehicle NACKs them with MAV_MISSION_ERROR); those are
        ignored for a second (or four round trips), and any other error must answer three
        requests of one step before it counts: a stale NACK costs one re-send, not the drone.
        """
        if msg.type in (mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_INVALID_SEQUENCE):
            return None
        loop = asyncio.get_running_loop()
        if loop.time() - self.last_item_sent_at < max(1.0, 4 * self.link.rto()):
            note = f"stale {mission_result_name(msg.type)} ignored"
            if note not in self.stats.notes:
                self.stats.notes.append(note)
            return None
        strikes[0] += 1
        return mission_result_name(msg.type) if strikes[0] >= 3 else ""

    async def _request_count(self, mission_type: int, policy: RetryPolicy) -> int:
        assert self.inbox is not None
        return await self.inbox.run(self._count_steps(mission_type, policy))

    def _count_steps(self, mission_type: int, policy: RetryPolicy) -> Generator[float, Any, int]:
        ts, tc = self._target()
        kind = MISSION_TYPE_NAMES.get(mission_type, str(mission_type))
        request = mavlink.MAVLink_mission_request_list_message(ts, tc, mission_type)
        loop = asyncio.get_running_loop()
        attempt = 0
        strikes = [0]
        while attempt <= self.retries(policy):
            if attempt:
                self.stats.retries += 1
                self.stats.count_retry("MISSION_REQUEST_LIST")
            attempt += 1
            self.send(request)
            sent_at = loop.time()
            until = sent_at + self.link.timeout(policy.timeout_s)
            while (left := until - loop.time()) > 0:
                msg = yield left
                if msg is None:
                    break
                mtype = msg.get_type()
                if getattr(msg, "mission_type", 0) != mission_type:
                    continue
                if mtype == "MISSION_COUNT":
                    if attempt == 1:
                        self.link.rtt_sample(loop.time() - sent_at)
                    return int(msg.count)
                if mtype == "MISSION_ACK":
                    name = self._refusal(msg, strikes)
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

    async def _request_items(
        self, count: int, received: dict[int, MissionItem], mission_type: int, policy: RetryPolicy
    ) -> None:
        assert self.inbox is not None
        await self.inbox.run(self._item_steps(count, received, mission_type, policy))

    def _item_steps(
        self, count: int, received: dict[int, MissionItem], mission_type: int, policy: RetryPolicy
    ) -> Generator[float, Any, None]:
        loop = asyncio.get_running_loop()
        ts, tc = self._target()
        kind = MISSION_TYPE_NAMES.get(mission_type, str(mission_type))
        for seq in range(count):
            if seq in received:
                continue
            # packed once, framed again for each re-send (the fast path; signed: pymavlink)
            request = self.link.codec.payload(_MSG_ID_REQUEST_INT, (seq, ts, tc, mission_type))
            got = False
            attempt = 0
            strikes = [0]
            while not got and attempt <= self.retries(policy):
                self.check_live()
                if attempt:
                    self.stats.retries += 1
                    self.stats.count_retry("read-back item")
                attempt += 1
                self.stats.sent += 1
                self.link.send_frame(
                    self, self.link.codec.frame(_MSG_ID_REQUEST_INT, _REQUEST_INT_CRC, request)
                )
                sent_at = loop.time()
                until = sent_at + self.link.timeout(
                    policy.item_wait_s(attempt - 1, self.link_loss())
                )
                while (left := until - loop.time()) > 0:
                    msg = yield left
                    if msg is None:
                        break
                    mtype = msg.get_type()
                    if getattr(msg, "mission_type", 0) != mission_type:
                        continue
                    if mtype in ("MISSION_ITEM_INT", "MISSION_ITEM"):
                        if msg.seq == seq:
                            if attempt == 1:
                                self.link.rtt_sample(loop.time() - sent_at)
                            received[seq] = message_to_item(msg)
                            got = True
                            break
                        if msg.seq in received:
                            # a late answer to a request we already re-sent and got: too soon
                            self.link.spurious_resend(policy.item_wait_s(attempt - 2))
                        continue  # out of sequence: dropped, as the spec says
                    if mtype == "MISSION_ACK":
                        name = self._refusal(msg, strikes)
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


class NetworkLink:
    """One network's socket: decodes every datagram, routes messages by source system id.

    The socket is read by the event loop's selector directly (``add_reader``), draining every
    waiting datagram per wake-up: a fleet's telemetry arrives in thousands of datagrams a
    second, and asyncio's datagram transport would take one loop iteration for each."""

    def __init__(
        self, network: int, connection: Connection, codec: Codec, sysids: tuple[int, ...]
    ) -> None:
        self.network = network
        self.connection = connection
        self.codec = codec
        self.vehicles: dict[int, Vehicle] = {s: Vehicle(self, s) for s in sysids}
        self.active: set[Vehicle] = set()
        self.sock: socket.socket | None = None
        self.send_errors = 0  # datagrams the kernel would not take (full buffer, no route)
        self.remote: tuple[Any, ...] | None = None
        self.stray = 0  # messages from system ids this network does not hold
        self.datagrams_in = 0
        self.datagrams_out = 0
        self.skipped = 0  # packets not decoded: telemetry nobody here reads
        # what is decoded; a ground station that reads telemetry (showgen rehearse) adds ids
        self.decoded_ids: frozenset[int] = _DECODED_IDS
        self._srtt: float | None = None
        self._rttvar = 0.0
        self._floor_s = 0.0  # raised by needless re-sends, decays with fast round trips
        self.spurious = 0
        self._heartbeat_task: asyncio.Task[None] | None = None
        self.refuse_armed = True  # an armed vehicle is never written to (--force-armed: False)
        self.unsigned_sources: set[tuple[Any, ...]] = set()  # refused, never answered

    # ---- round trips -----------------------------------------------------------------------

    def rtt_sample(self, rtt_s: float) -> None:
        """One request -> answer time (never of a re-sent request: Karn's rule; in uploads
        only answers faster than the vehicle's own re-request, which would pose as one)."""
        if self._srtt is None:
            self._srtt, self._rttvar = rtt_s, rtt_s / 2
        else:
            self._rttvar = 0.75 * self._rttvar + 0.25 * abs(self._srtt - rtt_s)
            self._srtt = 0.875 * self._srtt + 0.125 * rtt_s
        if self._floor_s > 0.0 and rtt_s < self._floor_s / 4:
            self._floor_s *= 0.98

    def rto(self) -> float:
        """Retransmission timeout from the measured round trips (RFC 6298), at most 10 s."""
        if self._srtt is None:
            return 0.0
        return min(10.0, self._srtt + 4 * self._rttvar)

    def timeout(self, spec_s: float) -> float:
        """The spec's timeout, stretched when round trips on this network take longer (or a
        re-send turned out needless): a loaded fleet must not be flooded with re-sends it
        cannot answer in time."""
        return max(spec_s, self.rto(), self._floor_s)

    def spurious_resend(self, wait_s: float) -> None:
        """A re-send after ``wait_s`` was answered by the original's late answer: wait at
        least twice as long from now on (at most 2 s), easing off as fast answers come."""
        self.spurious += 1
        self._floor_s = min(2.0, max(self._floor_s, 2.0 * wait_s))

    async def open(self) -> None:
        loop = asyncio.get_running_loop()
        conn = self.connection
        try:
            infos = socket.getaddrinfo(conn.host, conn.port, type=socket.SOCK_DGRAM)
        except socket.gaierror as exc:
            raise ShowgenError(f"network {self.network}: cannot resolve {conn}: {exc}") from None
        family, _, _, _, addr = infos[0]
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            for opt in (socket.SO_RCVBUF, socket.SO_SNDBUF):
                try:
                    sock.setsockopt(socket.SOL_SOCKET, opt, _SOCKET_BUFFER_BYTES)
                except OSError:
                    pass
            if conn.mode == "udpin":
                sock.bind(addr)
            else:
                sock.bind(("::", 0) if family == socket.AF_INET6 else ("0.0.0.0", 0))
                self.remote = addr
            sock.setblocking(False)
        except OSError as exc:
            sock.close()
            raise ShowgenError(
                f"network {self.network}: cannot open {conn}: {exc.strerror or exc}"
                + (" (is another ground station listening there?)" if conn.mode == "udpin" else "")
            ) from None
        self.sock = sock
        self._loop = loop
        loop.add_reader(sock.fileno(), self._readable)
        self._heartbeat_task = loop.create_task(self._heartbeats())

    def close(self) -> None:
        if self._heartbeat_task is not None:
            self._heartbeat_task.cancel()
        if self.sock is not None:
            self._loop.remove_reader(self.sock.fileno())
            self.sock.close()
            self.sock = None

    def _readable(self) -> None:
        sock = self.sock
        if sock is None:
            return
        for _ in range(_READ_BATCH):
            try:
                data, addr = sock.recvfrom(_DATAGRAM_MAX)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                # ICMP port unreachable from a vehicle that went away (reported on the next
                # read on some systems): the protocol's timeouts handle it
                continue
            self.datagram_received(data, addr)

    def datagram_received(self, data: bytes, addr: tuple[Any, ...]) -> None:
        self.datagrams_in += 1
        # Decoding costs ~60 us a packet in pure Python; a fleet streams telemetry at several
        # packets a second per vehicle. Read the header, decode only what the mission protocol
        # and the heartbeat need, and count the rest's sequence numbers (the loss estimate).
        view = memoryview(data)
        n = len(data)
        i = 0
        while i < n:
            magic = data[i]
            if magic == 0xFD and i + 10 <= n:
                size = 12 + data[i + 1] + (13 if data[i + 2] & 0x01 else 0)
                seq, sysid, compid = data[i + 4], data[i + 5], data[i + 6]
                msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
            elif magic == 0xFE and i + 6 <= n:
                size = 8 + data[i + 1]
                seq, sysid, compid, msgid = data[i + 2], data[i + 3], data[i + 4], data[i + 5]
            else:
                self._decode(bytes(view[i:]), addr)  # not framed as expected: let pymavlink try
                return
            v = self.vehicles.get(sysid)
            signed = magic == 0xFD and bool(data[i + 2] & 0x01)
            packet = data if i == 0 and size == n else data[i : i + size]
            if v is None:
                self.stray += 1
            elif v.address is not None and addr != v.address and self.remote is None:
                # the address is pinned at the first valid heartbeat: another source of this
                # sysid is noted (the drone then fails) and never answered
                if msgid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                    msg = self.decode_one(packet)
                    if msg is not None and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
                        v.other_addresses.add(addr)
                    elif msg is None and self.codec.signed and not signed:
                        self.unsigned_sources.add(addr)
            elif msgid in self.decoded_ids:
                if signed:
                    v.signed_seen += 1
                msg = self.decode_one(packet)
                if msg is not None:
                    if self.codec.signed and not signed:
                        v.unsigned_accepted += 1
                    if v.address is None:
                        if msgid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                            v.address = addr  # pinned here
                            v.on_message(msg, msg.get_type())
                    else:
                        v.on_message(msg, msg.get_type())
                elif signed:
                    v.bad_signatures += 1  # forged, signed with another key, or corrupted
                elif self.codec.signed:
                    v.unsigned += 1  # refused: --signing-key requires signed packets
                    self.unsigned_sources.add(addr)
            else:
                self.skipped += 1
                if signed:
                    v.signed_seen += 1
                if v.address == addr:
                    v.count_sequence(compid, seq)
            i += size

    def _decode(self, packet: bytes, addr: tuple[Any, ...]) -> None:
        for msg in self.codec.decode(packet):
            v = self.vehicles.get(msg.get_srcSystem())
            if v is None:
                self.stray += 1
                continue
            if v.address is None and msg.get_type() == "HEARTBEAT":
                v.address = addr
            if v.address == addr:
                v.on_message(msg, msg.get_type())

    def send(self, vehicle: Vehicle, msg: Any) -> None:
        addr = self.remote if self.remote is not None else vehicle.address
        if addr is None or self.sock is None:
            return
        self._sendto(self.codec.encode(msg), addr)

    def send_frame(self, vehicle: Vehicle, packet: bytes) -> None:
        """A packet already framed by ``codec.frame``."""
        addr = self.remote if self.remote is not None else vehicle.address
        if addr is None or self.sock is None:
            return
        self._sendto(packet, addr)

    def decode_one(self, packet: bytes) -> Any | None:
        """One framed packet: the fast reader for the mission protocol and the heartbeat on
        unsigned links, pymavlink for the rest (and every signed packet); None if bad."""
        msg = self.codec.decode_fast(packet)
        if msg is None:
            return self.codec.decode_packet(packet)
        if msg._type == "BAD_DATA":
            return None
        return msg

    def _sendto(self, data: bytes, addr: tuple[Any, ...]) -> None:
        assert self.sock is not None
        try:
            self.sock.sendto(data, addr)
            self.datagrams_out += 1
        except OSError:
            # a full send buffer or an unreachable address: the datagram is lost, as on any
            # radio link, and the protocol's retries cover it
            self.send_errors += 1

    async def _heartbeats(self) -> None:
        """A ground-station HEARTBEAT each second: to the far end of a udpout link (so it learns
        our address) and to every vehicle in a transfer (so it sees a live GCS)."""
        hb = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
        )
        while True:
            if self.sock is not None:
                if self.remote is not None:
                    self._sendto(self.codec.encode(hb), self.remote)
                else:
                    for v in list(self.active):
                        if v.address is not None:
                            self._sendto(self.codec.encode(hb), v.address)
            await asyncio.sleep(1.0)
