"""The ground side of the MAVLink mission protocol, for many vehicles on one socket per network.

One ``NetworkLink`` owns a UDP socket (asyncio datagram endpoint) and a pymavlink codec; it
routes every decoded message to the ``Vehicle`` of its source system id and answers each
vehicle at the address that system id was last heard from. A ``Vehicle`` runs the mission
protocol (upload, download) as a coroutine with the devguide's timeouts and retries:
https://mavlink.io/en/services/mission.html ("Timeouts and Retries": 1500 ms default,
250 ms for mission items, 5 retries).
"""

from __future__ import annotations

import asyncio
import math
import socket
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from ..errors import ShowgenError
from ..model import MissionItem
from .fleet import Connection
from .wire import (
    GCS_COMPID,
    GCS_SYSID,
    MISSION_TYPE_NAMES,
    Codec,
    item_to_message,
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
    }
)
# Upload NACKs after which starting again from MISSION_COUNT can succeed (only if the attempt
# got further than the one before): the vehicle cancelled on its own timeout, or forgot the
# upload (a reboot; ArduPilot answers an item outside an upload with MAV_MISSION_ERROR).
_RESTARTABLE_RESULTS = frozenset(
    {mavlink.MAV_MISSION_OPERATION_CANCELLED, mavlink.MAV_MISSION_ERROR}
)
_SOCKET_BUFFER_BYTES = 4 * 1024 * 1024  # bursts from hundreds of vehicles must not overflow


@dataclass(frozen=True)
class RetryPolicy:
    """Timeouts and retries of the mission protocol (defaults: the MAVLink devguide's).

    ``retries`` is the devguide's 5 on a clean link. On a lossy one (the loss measured from
    the gaps in the vehicle's MAVLink packet sequence numbers) a step gets as many retries as
    make its failure less likely than ``step_failure`` (at most ``max_retries``): 30 % loss
    each way needs about 20, and 5 would fail one step in 55. A vehicle that answers nothing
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


class Inbox:
    """A vehicle's mission-protocol messages, awaited with a timeout (no task per wait)."""

    __slots__ = ("_loop", "_queue", "_waiter")

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._queue: deque[Any] = deque()
        self._waiter: asyncio.Future[Any] | None = None

    def put(self, msg: Any) -> None:
        w = self._waiter
        if w is not None and not w.done():
            w.set_result(msg)
            self._waiter = None
        else:
            self._queue.append(msg)

    async def get(self, timeout_s: float) -> Any | None:
        """The next message, or None after ``timeout_s`` seconds."""
        if self._queue:
            return self._queue.popleft()
        if timeout_s <= 0:
            return None
        fut: asyncio.Future[Any] = self._loop.create_future()
        self._waiter = fut
        handle = self._loop.call_later(timeout_s, _expire, fut)
        try:
            return await fut
        finally:
            handle.cancel()
            if self._waiter is fut:
                self._waiter = None


def _expire(fut: asyncio.Future[Any]) -> None:
    if not fut.done():
        fut.set_result(None)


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
        self._last_seq: dict[int, int] = {}  # per source component
        self.rx_packets = 0
        self.rx_lost = 0  # packets missing from the vehicle's sequence numbers

    def link_loss(self) -> float:
        """The fraction of this vehicle's packets that did not reach us (0 until we have a
        dozen samples); the link is taken to lose as much the other way."""
        total = self.rx_packets + self.rx_lost
        return self.rx_lost / total if self.rx_packets >= 12 else 0.0

    def retries(self, policy: RetryPolicy) -> int:
        return policy.retries_at(self.link_loss())

    def stall_s(self, policy: RetryPolicy) -> float:
        return policy.stall_s(self.link_loss())

    def _count_sequence(self, msg: Any) -> None:
        comp = msg.get_srcComponent()
        seq = msg.get_seq()
        last = self._last_seq.get(comp)
        self._last_seq[comp] = seq
        self.rx_packets += 1
        if last is not None:
            gap = (seq - last - 1) % 256
            if gap < 128:  # a bigger jump is a reboot or a reordering, not loss
                self.rx_lost += gap

    @property
    def armed(self) -> bool:
        hb = self.heartbeat
        return bool(hb is not None and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    # ---- routing -------------------------------------------------------------------------

    def on_message(self, msg: Any, mtype: str) -> None:
        self._count_sequence(msg)
        if mtype == "HEARTBEAT":
            # The autopilot's heartbeat names the component to talk to; a GCS or a companion
            # computer sharing the system id does not.
            if msg.type == mavlink.MAV_TYPE_GCS or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                return
            if self.compid is None or msg.get_srcComponent() == self.compid:
                self.compid = msg.get_srcComponent()
                self.heartbeat = msg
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
        self.link.send(self, msg)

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
        self.inbox = None
        self.link.active.discard(self)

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
        loop = asyncio.get_running_loop()
        inbox = self.inbox
        count = len(items)
        ts, tc = self._target()
        kind = MISSION_TYPE_NAMES.get(mission_type, str(mission_type))
        count_msg = mavlink.MAVLink_mission_count_message(ts, tc, count, mission_type)
        self.send(count_msg)
        highest = -1  # highest seq requested in this attempt
        last_sent: int | None = None
        tries = 0  # re-sends since the last progress
        nacked = False  # the vehicle NACKed our re-send: it has the item, wait for its request
        stall_at = loop.time() + self.stall_s(policy)

        def fail(kind_: str, step: str, message: str, result: str | None = None) -> TransferFailed:
            exc = TransferFailed(kind_, step, message, result)
            exc.progressed = highest > best
            exc.highest = max(highest, best)
            return exc

        while True:
            now = loop.time()
            if now >= stall_at:
                if last_sent is None:
                    raise fail(
                        "timeout",
                        "MISSION_COUNT",
                        f"{kind} upload: no answer to MISSION_COUNT "
                        f"(sent {tries + 1} times in {self.stall_s(policy):.1f} s)",
                    )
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
            fast = last_sent is not None and not nacked and tries < self.retries(policy)
            wait = policy.item_timeout_s if fast else policy.timeout_s
            msg = await inbox.get(min(wait, stall_at - now))
            if msg is None:
                if loop.time() >= stall_at:
                    continue  # the stall check above reports it
                if last_sent is None and tries >= self.retries(policy):
                    raise fail(
                        "timeout",
                        "MISSION_COUNT",
                        f"{kind} upload: no answer to MISSION_COUNT "
                        f"(sent {tries + 1} times, {policy.timeout_s:g} s apart)",
                    )
                if highest == count - 1 and tries >= self.retries(policy):
                    self.stats.acked = False
                    self.stats.notes.append(f"no MISSION_ACK after the last {kind} item")
                    return
                tries += 1
                self.stats.retries += 1
                if last_sent is None:
                    self.send(count_msg)
                else:
                    self.send(item_to_message(items[last_sent], ts, tc))
                continue
            mtype = msg.get_type()
            if mtype in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                if msg.mission_type != mission_type:
                    continue
                seq = msg.seq
                if not 0 <= seq < count:
                    continue  # stale, from another transfer; the stall check bounds a loop of them
                nacked = False
                if seq > highest:
                    highest = seq
                    tries = 0
                    stall_at = loop.time() + self.stall_s(policy)
                elif seq == last_sent:
                    self.stats.rerequests += 1
                if last_sent is None:
                    tries = 0
                self.send(item_to_message(items[seq], ts, tc))
                last_sent = seq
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
                    nacked = True
                    continue
                name = mission_result_name(result)
                if result == mavlink.MAV_MISSION_ERROR and highest == count - 1 and tries > 0:
                    # We re-sent the last item because its ACK did not come; a vehicle that
                    # already finished answers an item outside an upload with MAV_MISSION_ERROR
                    # (ArduPilot does). Whether it stored the mission, the read-back says.
                    self.stats.acked = False
                    self.stats.notes.append(
                        f"final {kind} MISSION_ACK lost; the re-sent last item got {name}"
                    )
                    return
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

    async def _request_count(self, mission_type: int, policy: RetryPolicy) -> int:
        assert self.inbox is not None
        ts, tc = self._target()
        kind = MISSION_TYPE_NAMES.get(mission_type, str(mission_type))
        request = mavlink.MAVLink_mission_request_list_message(ts, tc, mission_type)
        loop = asyncio.get_running_loop()
        attempt = 0
        while attempt <= self.retries(policy):
            if attempt:
                self.stats.retries += 1
            attempt += 1
            self.send(request)
            until = loop.time() + policy.timeout_s
            while (left := until - loop.time()) > 0:
                msg = await self.inbox.get(left)
                if msg is None:
                    break
                mtype = msg.get_type()
                if getattr(msg, "mission_type", 0) != mission_type:
                    continue
                if mtype == "MISSION_COUNT":
                    return int(msg.count)
                if mtype == "MISSION_ACK" and msg.type not in (
                    mavlink.MAV_MISSION_ACCEPTED,
                    mavlink.MAV_MISSION_INVALID_SEQUENCE,
                ):
                    name = mission_result_name(msg.type)
                    raise TransferFailed(
                        "rejected",
                        "read-back MISSION_REQUEST_LIST",
                        f"{kind} read-back refused with {name}",
                        name,
                    )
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
        loop = asyncio.get_running_loop()
        ts, tc = self._target()
        kind = MISSION_TYPE_NAMES.get(mission_type, str(mission_type))
        for seq in range(count):
            if seq in received:
                continue
            request = mavlink.MAVLink_mission_request_int_message(ts, tc, seq, mission_type)
            got = False
            attempt = 0
            while attempt <= self.retries(policy):
                if attempt:
                    self.stats.retries += 1
                attempt += 1
                self.send(request)
                until = loop.time() + policy.item_timeout_s
                while (left := until - loop.time()) > 0:
                    msg = await self.inbox.get(left)
                    if msg is None:
                        break
                    mtype = msg.get_type()
                    if getattr(msg, "mission_type", 0) != mission_type:
                        continue
                    if mtype in ("MISSION_ITEM_INT", "MISSION_ITEM"):
                        if msg.seq == seq:
                            received[seq] = message_to_item(msg)
                            got = True
                            break
                        continue  # out of sequence: dropped, as the spec says
                    if mtype == "MISSION_ACK" and msg.type not in (
                        mavlink.MAV_MISSION_ACCEPTED,
                        mavlink.MAV_MISSION_INVALID_SEQUENCE,
                    ):
                        name = mission_result_name(msg.type)
                        raise TransferFailed(
                            "rejected",
                            f"read-back item {seq}",
                            f"{kind} read-back refused at item {seq} of {count} with {name}",
                            name,
                        )
                if got:
                    break
            if not got:
                raise TransferFailed(
                    "timeout",
                    f"read-back item {seq}",
                    f"{kind} read-back: no item {seq} of {count} (requested {attempt} times)",
                )


class NetworkLink(asyncio.DatagramProtocol):
    """One network's socket: decodes every datagram, routes messages by source system id."""

    def __init__(
        self, network: int, connection: Connection, codec: Codec, sysids: tuple[int, ...]
    ) -> None:
        self.network = network
        self.connection = connection
        self.codec = codec
        self.vehicles: dict[int, Vehicle] = {s: Vehicle(self, s) for s in sysids}
        self.active: set[Vehicle] = set()
        self.transport: asyncio.DatagramTransport | None = None
        self.remote: tuple[Any, ...] | None = None
        self.stray = 0  # messages from system ids this network does not hold
        self.datagrams_in = 0
        self.datagrams_out = 0
        self.decode_s = 0.0
        self._heartbeat_task: asyncio.Task[None] | None = None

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
        await loop.create_datagram_endpoint(lambda: self, sock=sock)
        self._heartbeat_task = loop.create_task(self._heartbeats())

    def close(self) -> None:
        if self._heartbeat_task is not None:
            self._heartbeat_task.cancel()
        if self.transport is not None:
            self.transport.close()

    # asyncio.DatagramProtocol
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[Any, ...]) -> None:
        self.datagrams_in += 1
        for msg in self.codec.decode(data):
            v = self.vehicles.get(msg.get_srcSystem())
            if v is None:
                self.stray += 1
                continue
            v.address = addr
            v.on_message(msg, msg.get_type())

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable from a vehicle that went away: the protocol timeouts handle it.
        pass

    def send(self, vehicle: Vehicle, msg: Any) -> None:
        addr = self.remote if self.remote is not None else vehicle.address
        if addr is None or self.transport is None:
            return
        self.transport.sendto(self.codec.encode(msg), addr)
        self.datagrams_out += 1

    async def _heartbeats(self) -> None:
        """A ground-station HEARTBEAT each second: to the far end of a udpout link (so it learns
        our address) and to every vehicle in a transfer (so it sees a live GCS)."""
        hb = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3
        )
        while True:
            if self.transport is not None:
                if self.remote is not None:
                    self.transport.sendto(self.codec.encode(hb), self.remote)
                else:
                    for v in list(self.active):
                        if v.address is not None:
                            self.transport.sendto(self.codec.encode(hb), v.address)
            await asyncio.sleep(1.0)
