"""The ground side of the MAVLink mission protocol, for many vehicles on one socket per network.

One ``NetworkLink`` owns a UDP socket (read by the event loop's selector) and a pymavlink
codec; it routes every message to the ``Vehicle`` of its source system id and answers each
vehicle at the address that system id was last heard from. A ``Vehicle`` holds what is
known of one (network, sysid) — its heartbeat, address, packet loss, signing — and runs the
transfers with it: the mission transaction (``mission_transfer``: upload, download) and
parameters (``param_transfer``), each a coroutine with the devguide's timeouts and retries,
https://mavlink.io/en/services/mission.html ("Timeouts and Retries": 1500 ms default,
250 ms for mission items, 5 retries). Each vehicle's round trips (RFC 6298, Karn's rule)
shorten those waits once it has shown it answers sooner, never below a floor; a vehicle or
network slower than the devguide's waits stretches them, a fleet too slow to answer backs
them off, and the retries grow with the loss measured from the vehicle's packet sequence
numbers (``transfer.RetryPolicy``, ``Vehicle.wait_s``).
"""

from __future__ import annotations

import asyncio
import socket
from typing import Any

from ..errors import ShowgenError
from ..model import MissionItem
from . import mission_transfer
from .fleet_file import Connection
from .param_transfer import param_steps
from .transfer import Inbox, RetryPolicy, RttEstimator, TransferFailed, TransferStats
from .wire import (
    GCS_COMPID,
    GCS_SYSID,
    MISSION_ITEM_INT_CRC_EXTRA,
    MSG_ID_MISSION_ITEM_INT,
    Codec,
    item_payload,
    mavlink,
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
_READ_BATCH = 256  # datagrams read per selector wake-up at most (others' turn comes after)
_DATAGRAM_MAX = 2048  # a MAVLink 2 packet is at most 280 bytes; a datagram may hold several
_SOCKET_BUFFER_BYTES = 4 * 1024 * 1024  # bursts from hundreds of vehicles must not overflow
# packets heard before a link's loss estimate may call it clean (20 % loss: 1 in 5,000
# chance of at most one of 50 missing)
_CLEAN_LINK_PACKETS = 50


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
        self.rtt = RttEstimator()  # its round trips (every exchange of it sent once)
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

    def clean_link(self) -> bool:
        """The link is known to lose (almost) nothing: 50 of its packets heard, fewer than
        2 % missing. (With fewer, a link losing 20 % could pass for clean: 12 packets all
        arrive 7 % of the time.)"""
        return self.rx_packets >= _CLEAN_LINK_PACKETS and self.link_loss() < 0.02

    def retries(self, policy: RetryPolicy) -> int:
        if self.rx_lost == 0:
            return policy.retries  # a clean link: the devguide's count (no log to take)
        return policy.retries_at(self.link_loss())

    def stall_s(self, policy: RetryPolicy) -> float:
        retries = self.retries(policy)
        return max(policy.stall_s(self.link_loss()), (retries + 1) * self.link.rto())

    # ---- round trips -----------------------------------------------------------------------

    def wait_s(self, policy: RetryPolicy, tries: int, item: bool) -> float:
        """How long to wait for the answer to a request re-sent ``tries`` times: the item
        wait (``item``) or a step's, as ``policy`` gives them for this vehicle's RTO.

        Until the vehicle has shown a round trip shorter than the devguide's value, that
        value as before: stretched to the network's RTO and its needless-re-send floor
        (``NetworkLink.timeout``). After, the policy's shorter wait (never under its floor),
        held up only by that needless-re-send floor."""
        rto = self.rtt.rto(policy.floor_s)
        loss = self.link_loss()
        if item:
            wait = policy.item_wait_s(tries, loss, rto)
            spec = policy.item_timeout_s
        else:
            wait = policy.step_wait_s(tries, loss, rto)
            spec = policy.timeout_s
        if rto is None or rto >= spec:
            return self.link.timeout(wait)
        return max(wait, self.link.resend_floor_s)

    def rtt_sample(self, rtt_s: float) -> None:
        """One request -> answer time of an exchange sent once (Karn's rule): this vehicle's
        estimate and its network's."""
        self.rtt.sample(rtt_s)
        self.link.rtt_sample(rtt_s)

    def spurious_resend(self, wait_s: float) -> None:
        """A re-send after ``wait_s`` turned out needless (the first answer came late)."""
        self.link.spurious_resend(wait_s)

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
        """A decoded message of this vehicle: its autopilot's HEARTBEAT (the component to
        talk to, armed or not), or a mission-protocol message for us into the inbox."""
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
        target = self.target()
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

    def send_frame(self, packet: bytes) -> None:
        """A packet already framed by ``link.codec.frame``, counted as sent."""
        self.stats.sent += 1
        self.link.send_frame(self, packet)

    def target(self) -> tuple[int, int]:
        """(sysid, compid) to address: the autopilot's component once its heartbeat named it."""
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

    # ---- transfers ----------------------------------------------------------------------

    async def param(self, name: str, value: float | None, policy: RetryPolicy) -> float:
        """PARAM_SET ``name`` to ``value`` (None: PARAM_REQUEST_READ it) and return the value
        the vehicle reports in PARAM_VALUE. ArduPilot ignores an unknown name (no answer):
        TransferFailed after the retries, naming the parameter."""
        assert self.inbox is not None
        return await self.inbox.run(param_steps(self, name, value, policy))

    async def upload(
        self, items: tuple[MissionItem, ...], mission_type: int, policy: RetryPolicy
    ) -> None:
        """Upload ``items`` (as ``mission_type``); returns once the vehicle accepted them, or
        once every item was requested and sent but the final ACK never came (stats.acked
        False: the read-back decides). Raises TransferFailed."""
        await mission_transfer.upload(self, items, mission_type, policy)

    async def download(self, mission_type: int, policy: RetryPolicy) -> tuple[MissionItem, ...]:
        """Read the vehicle's ``mission_type`` items back. Raises TransferFailed."""
        return await mission_transfer.download(self, mission_type, policy)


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
        self._rtt = RttEstimator()  # every vehicle's round trips on this network
        self._floor_s = 0.0  # raised by needless re-sends, decays with fast round trips
        self.spurious = 0
        self._heartbeat_task: asyncio.Task[None] | None = None
        self.refuse_armed = True  # an armed vehicle is never written to (--force-armed: False)
        self.unsigned_sources: set[tuple[Any, ...]] = set()  # refused, never answered

    # ---- round trips -----------------------------------------------------------------------

    def rtt_sample(self, rtt_s: float) -> None:
        """One request -> answer time of any vehicle here (never of a re-sent request:
        Karn's rule; in uploads only answers faster than the vehicle's own re-request, which
        would pose as one): the network's estimate (a vehicle without samples of its own
        waits the devguide's value stretched to it), and the needless-re-send floor's decay."""
        self._rtt.sample(rtt_s)
        if self._floor_s > 0.0 and rtt_s < self._floor_s / 4:
            self._floor_s *= 0.98

    def rto(self) -> float:
        """Retransmission timeout from the measured round trips (RFC 6298), at most 10 s;
        0 before any."""
        rto = self._rtt.rto()
        return 0.0 if rto is None else rto

    @property
    def resend_floor_s(self) -> float:
        """The shortest wait since a re-send turned out needless (0: none did)."""
        return self._floor_s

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
        """Open the network's UDP socket (bound for ``udpin``, sending to the address for
        ``udpout``), read it on the loop and start sending our heartbeats."""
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
        """Every MAVLink frame of one datagram, by its header: the heartbeat and the mission
        protocol's messages decoded and handed to their vehicle (its address pinned at its
        first valid heartbeat; another source of the sysid noted, never answered; unsigned
        or badly signed packets counted and refused when signing), the rest only counted."""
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
