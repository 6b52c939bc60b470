"""A MAVLink 2 node on one loopback UDP socket: datagrams in and out, framing and signing.

``Endpoint`` is what a fake vehicle is on the network: it binds 127.0.0.1 (or ::1), parses
every datagram into messages (dropping, delaying or ignoring them as its ``Faults`` say),
hands each to ``_dispatch``, and frames what it sends: to one address, or to its ground
address and every peer heard from recently. A subclass (``vehicle.Vehicle``) gives it its
``mav`` (``new_mavlink``) and answers the messages.
"""

from __future__ import annotations

import asyncio
import ipaddress
import struct
import time
from collections.abc import Callable
from typing import Any

from .faults import Faults
from .mavlink import mavlink, mcrf4xx

_SIGNING_EPOCH_S = 1420070400  # 2015-01-01, MAVLink 2 signing timestamps count 10 us from it
_PEER_TTL_S = 30.0
_UNSIGNED_ALLOWED = {mavlink.MAVLINK_MSG_ID_RADIO_STATUS}  # as ArduPilot accepts unsigned
# msgid -> (crc_extra, payload struct, fields in wire order): the messages ``Endpoint.pack``
# frames without pymavlink (no array or text fields)
_FAST_PACK: dict[int, tuple[int, Any, tuple[str, ...]]] = {
    c.id: (c.crc_extra, c.unpacker, tuple(c.ordered_fieldnames))
    for c in (
        mavlink.MAVLink_heartbeat_message,
        mavlink.MAVLink_mission_request_message,
        mavlink.MAVLink_mission_request_int_message,
        mavlink.MAVLink_mission_item_int_message,
        mavlink.MAVLink_mission_item_message,
        mavlink.MAVLink_mission_ack_message,
        mavlink.MAVLink_mission_count_message,
    )
}


def check_loopback(host: str) -> str:
    """``host`` if it is a loopback address; the fake fleet never binds anything else."""
    try:
        ok = ipaddress.ip_address(host).is_loopback
    except ValueError:
        ok = False
    if not ok:
        raise ValueError(
            f"sitl binds loopback addresses only (127.0.0.0/8, ::1), not {host!r}; use 127.0.0.1"
        )
    return host


def signing_key_from_hex(text: str) -> bytes:
    """32-byte key from 64 hex digits (the signing key file format)."""
    digits = text.strip()
    try:
        key = bytes.fromhex(digits)
    except ValueError:
        key = b""
    if len(key) != 32:
        raise ValueError(
            "a MAVLink 2 signing key is 64 hex digits (32 bytes); "
            f"got {len(digits)} characters that do not make one"
        )
    return key


def new_mavlink(sysid: int, compid: int, signing_key: bytes | None) -> Any:
    """A fresh pymavlink codec for (sysid, compid): robust parsing, and with a key, signing
    outgoing packets and refusing unsigned ones but RADIO_STATUS (as ArduPilot does)."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.robust_parsing = True
    if signing_key is not None:
        mav.signing.secret_key = signing_key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 0
        mav.signing.timestamp = int((time.time() - _SIGNING_EPOCH_S) * 100_000)
        mav.signing.allow_unsigned_callback = lambda _mav, msgid: msgid in _UNSIGNED_ALLOWED
    return mav


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, endpoint: Endpoint) -> None:
        self.endpoint = endpoint

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.endpoint._datagram(data, addr)

    def error_received(self, exc: Exception) -> None:  # ICMP port unreachable etc.
        self.endpoint.send_errors += 1


class Endpoint:
    """One loopback UDP socket speaking MAVLink 2; ``_dispatch`` answers what it receives."""

    mav: Any  # the codec: sequence numbers and signing (``new_mavlink``, set by the subclass)

    def __init__(self, host: str, ground: tuple[str, int], faults: Faults) -> None:
        self.host = check_loopback(host)
        self.ground = (check_loopback(ground[0]), int(ground[1]))
        self.faults = faults
        self.loop: asyncio.AbstractEventLoop | None = None
        self.transport: asyncio.DatagramTransport | None = None
        self.port = 0
        self.peers: dict[tuple[str, int], float] = {}
        self.rejected_unsigned = 0
        self.received = 0
        self.sent = 0
        self.send_errors = 0
        self._down_until = 0.0  # loop time until which the node is silent (a reboot)

    async def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        transport, _ = await loop.create_datagram_endpoint(
            lambda: _Protocol(self), local_addr=(self.host, 0)
        )
        self.transport = transport  # type: ignore[assignment]
        self.port = transport.get_extra_info("sockname")[1]

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
            self.transport = None

    @property
    def address(self) -> tuple[str, int]:
        return (self.host, self.port)

    def wall_time(self) -> float:
        assert self.loop is not None
        return self.loop.time()

    def call_later(self, delay_s: float, fn: Callable[[], None]) -> Any:
        assert self.loop is not None
        return self.loop.call_later(delay_s, fn)

    @property
    def down(self) -> bool:
        if self.faults.dead:
            return True
        return (
            self._down_until > 0.0 and self.loop is not None and self.loop.time() < self._down_until
        )

    # ---- receiving -----------------------------------------------------------------------
    def _datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.down or self.faults.drop():
            return
        if self.faults.latency_s > 0:
            self.call_later(self.faults.latency_s, lambda: self._receive(data, addr))
        else:
            self._receive(data, addr)

    def _receive(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.down:
            return
        msgs = self._packets(data)
        if msgs is None:
            msgs = self._parse_stream(data)
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                if "signature" in str(getattr(msg, "reason", "")).lower():
                    self.rejected_unsigned += 1
                continue
            self.received += 1
            self.peers[addr] = self.wall_time()
            self._dispatch(msg, addr)

    def _dispatch(self, msg: Any, addr: tuple[str, int]) -> None:
        """Answer one received message (the subclass's part)."""
        raise NotImplementedError

    def _packets(self, data: bytes) -> list[Any] | None:
        """The messages of a datagram of whole MAVLink packets, each decoded on its own
        (``MAVLink.decode``: CRC, signature and the signing rules, as the byte-stream parser
        applies them, without its per-byte buffering); a packet that fails becomes BAD_DATA
        as the robust parser makes it. None: not framed packet after packet (the parser
        then reads it, resynchronising on garbage as it does)."""
        mav = self.mav
        out: list[Any] = []
        n = len(data)
        i = 0
        while i < n:
            magic = data[i]
            if magic == 0xFD:
                if i + 10 > n:
                    return None
                flags = data[i + 2]
                size = 12 + data[i + 1] + (13 if flags & 0x01 else 0)
            elif magic == 0xFE:
                if i + 6 > n:
                    return None
                flags = 0
                size = 8 + data[i + 1]
            else:
                return None
            if i + size > n:
                return None
            packet = bytearray(data[i : i + size])
            i += size
            mav.total_bytes_received += size
            mav.total_packets_received += 1
            if flags & ~0x01:
                out.append(mavlink.MAVLink_bad_data(packet, "invalid incompat_flags"))
                continue
            try:
                out.append(mav.decode(packet))
            except mavlink.MAVError as exc:
                mav.total_receive_errors += 1
                out.append(mavlink.MAVLink_bad_data(packet, exc.message))
            except (struct.error, IndexError) as exc:
                mav.total_receive_errors += 1
                out.append(mavlink.MAVLink_bad_data(packet, str(exc)))
        return out

    def _parse_stream(self, data: bytes) -> list[Any]:
        try:
            msgs = self.mav.parse_buffer(data) or []
        except mavlink.MAVError:
            msgs = []
        # a datagram holds whole packets: never let a torn one poison the next datagram
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        return msgs

    # ---- sending -------------------------------------------------------------------------
    def send(self, msg: Any, addr: tuple[str, int] | None = None) -> None:
        """Send ``msg`` to ``addr`` (None: to the ground and every recent peer)."""
        if self.down or self.transport is None:
            return
        buf = self.pack(msg)
        self.mav.seq = (self.mav.seq + 1) % 256
        targets = [addr] if addr is not None else self._stream_targets()
        for target in targets:
            self._emit(buf, target)

    def pack(self, msg: Any) -> bytes:
        """``msg`` framed with the next sequence number, as ``msg.pack(self.mav)`` frames it.

        The mission protocol's messages and the heartbeat of an unsigned vehicle are framed
        here (struct payload, trailing zeros cut, CRC in C): pymavlink's generic framing
        costs several times as much. Signed vehicles and other messages go to pymavlink."""
        mav = self.mav
        msgid = type(msg).id  # not msg.id: a field of that name (STATUSTEXT's) shadows it
        spec = _FAST_PACK.get(msgid)
        if spec is None or mav.signing.sign_outgoing:
            return bytes(msg.pack(mav))
        crc_extra, unpacker, fields = spec
        payload = unpacker.pack(*[getattr(msg, f) for f in fields])
        n = len(payload)
        while n > 1 and payload[n - 1] == 0:
            n -= 1
        body = (
            bytes(
                (
                    0xFD,
                    n,
                    0,
                    0,
                    mav.seq,
                    mav.srcSystem,
                    mav.srcComponent,
                    msgid & 0xFF,
                    (msgid >> 8) & 0xFF,
                    msgid >> 16,
                )
            )
            + payload[:n]
        )
        crc = mcrf4xx(body[1:] + bytes((crc_extra,)))
        return body + bytes((crc & 0xFF, crc >> 8))

    def broadcast(self, msg: Any) -> None:
        self.send(msg, None)

    def statustext(self, severity: int, text: str) -> None:
        self.broadcast(self.mav.statustext_encode(severity, text.encode()[:50]))

    def _stream_targets(self) -> list[tuple[str, int]]:
        now = self.wall_time()
        targets = [self.ground]
        for peer, seen in list(self.peers.items()):
            if now - seen > _PEER_TTL_S:
                del self.peers[peer]
            elif peer != self.ground:
                targets.append(peer)
        return targets

    def _emit(self, buf: bytes, addr: tuple[str, int]) -> None:
        if self.faults.drop():
            return
        if self.faults.latency_s > 0:
            self.call_later(self.faults.latency_s, lambda: self._sendto(buf, addr))
        else:
            self._sendto(buf, addr)

    def _sendto(self, buf: bytes, addr: tuple[str, int]) -> None:
        if self.transport is None or self.down:
            return
        self.transport.sendto(buf, addr)
        self.sent += 1
