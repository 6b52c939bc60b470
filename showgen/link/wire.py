"""MAVLink 2 on the wire: one pymavlink codec per network, signing, items to and from messages.

pymavlink does the encoding, decoding and signing; this module only sets it up for a ground
station that talks to many vehicles through one socket.
"""

from __future__ import annotations

import binascii
import math
import os
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ["MAVLINK20"] = "1"  # before the dialect import: MAVLink 2 framing and extensions

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from ..errors import ShowgenError  # noqa: E402
from ..files.canonical import ITEM_FIELDS  # noqa: E402
from ..model import MissionItem  # noqa: E402

GCS_SYSID = 255
GCS_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER
MISSION_TYPE_MISSION = mavlink.MAV_MISSION_TYPE_MISSION
MISSION_TYPE_FENCE = mavlink.MAV_MISSION_TYPE_FENCE
MISSION_TYPE_NAMES = {
    mavlink.MAV_MISSION_TYPE_MISSION: "mission",
    mavlink.MAV_MISSION_TYPE_FENCE: "fence",
    mavlink.MAV_MISSION_TYPE_RALLY: "rally",
}
# MAVLink 2 signing timestamps count 10 microsecond units since 2015-01-01 00:00:00 UTC.
_SIGNING_EPOCH_UNIX_S = 1420070400


def mission_result_name(code: int) -> str:
    """'MAV_MISSION_NO_SPACE' for 4; the number itself if the enum has no such entry."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT {code}"


def read_signing_key(path: str | Path) -> bytes:
    """The 32-byte MAVLink 2 secret key from a file holding 64 hex digits."""
    path = Path(path)
    try:
        text = path.read_text(encoding="ascii").strip()
    except FileNotFoundError:
        raise ShowgenError(f"signing key file {path} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ShowgenError(f"signing key file {path} cannot be read: {exc}") from None
    if len(text) != 64:
        raise ShowgenError(
            f"signing key file {path} holds {len(text)} characters; it must hold exactly "
            "64 hex digits (a 32-byte MAVLink 2 secret key)"
        )
    try:
        return bytes.fromhex(text)
    except ValueError:
        raise ShowgenError(
            f"signing key file {path} is not hexadecimal; it must hold 64 hex digits (0-9, a-f)"
        ) from None


# ---- a fast path for the mission protocol's messages --------------------------------------
# pymavlink packs and parses in pure Python with its own CRC loop (~10-15 us a packet); a
# fleet upload moves four packets an item. For unsigned links the mission-protocol messages
# and the heartbeat are framed and read here: CRC-16/MCRF4XX (MAVLink's X.25) computed by
# binascii's C CRC-CCITT on bit-reversed bytes, payloads packed and unpacked with the
# dialect's own struct layouts. Signed links keep pymavlink (its signature and replay rules).

_REV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))
_BYTE = tuple(bytes((i,)) for i in range(256))


def x25_crc(data: bytes | bytearray | memoryview) -> int:
    """MAVLink's CRC-16/MCRF4XX of ``data`` (init 0xFFFF): the reflected CRC-CCITT, by
    ``binascii.crc_hqx`` over the bit-reversed bytes, the result reversed back."""
    c = binascii.crc_hqx(bytes(data).translate(_REV8), 0xFFFF)
    return (_REV8[c & 0xFF] << 8) | _REV8[c >> 8]


class FastMessage:
    """A decoded mission-protocol message with the pymavlink accessors the client uses."""

    __slots__ = ("__dict__", "_type", "_msgid", "_src_system", "_src_component", "_seq")

    def __init__(self, mtype: str, msgid: int, seq: int, sysid: int, compid: int) -> None:
        self._type = mtype
        self._msgid = msgid
        self._seq = seq
        self._src_system = sysid
        self._src_component = compid

    def get_type(self) -> str:
        return self._type

    def get_msgId(self) -> int:  # noqa: N802 (pymavlink's name)
        return self._msgid

    def get_srcSystem(self) -> int:  # noqa: N802
        return self._src_system

    def get_srcComponent(self) -> int:  # noqa: N802
        return self._src_component

    def get_seq(self) -> int:
        return self._seq


_FAST_CLASSES = (
    mavlink.MAVLink_heartbeat_message,
    mavlink.MAVLink_mission_item_int_message,
    mavlink.MAVLink_mission_item_message,
    mavlink.MAVLink_mission_request_message,
    mavlink.MAVLink_mission_request_int_message,
    mavlink.MAVLink_mission_ack_message,
    mavlink.MAVLink_mission_count_message,
    mavlink.MAVLink_mission_request_list_message,
)
# msgid -> (name, crc_extra, struct, field names in wire order)
_FAST: dict[int, tuple[str, int, struct.Struct, tuple[str, ...]]] = {
    c.id: (c.msgname, c.crc_extra, c.unpacker, tuple(c.ordered_fieldnames)) for c in _FAST_CLASSES
}


class _Sink:
    """pymavlink's MAVLink object writes packed bytes to a file; this one keeps the last."""

    __slots__ = ("data",)

    def __init__(self) -> None:
        self.data = b""

    def write(self, data: bytes) -> None:
        self.data = bytes(data)


class Codec:
    """Encoder and decoder for one network: our identity, packet sequence and signing state."""

    def __init__(
        self,
        signing_key: bytes | None = None,
        src_system: int = GCS_SYSID,
        src_component: int = GCS_COMPID,
        link_id: int = 0,
        allow_unsigned: bool = False,
    ) -> None:
        self._sink = _Sink()
        self.mav = mavlink.MAVLink(self._sink, srcSystem=src_system, srcComponent=src_component)
        # Bad bytes become BAD_DATA messages instead of exceptions: one garbled datagram must
        # not stop the uploads of the other vehicles on the socket.
        self.mav.robust_parsing = True
        self.signed = signing_key is not None
        self._packet_signed = False  # the packet being decoded carries a signature
        if signing_key is not None:
            s = self.mav.signing
            s.secret_key = signing_key
            s.link_id = link_id
            s.sign_outgoing = True
            s.timestamp = int((time.time() - _SIGNING_EPOCH_UNIX_S) * 100_000)
            # With a key every packet taken from a vehicle must carry a good signature: an
            # unsigned impostor with the fleet's sysids must not be answered, nor its
            # read-back believed. ``allow_unsigned`` (--allow-unsigned) loosens that for
            # unsigned packets; a *badly* signed one is refused either way (pymavlink asks
            # this callback for both: we tell them apart).
            self.allow_unsigned = allow_unsigned
            s.allow_unsigned_callback = lambda _mav, _msgid: (
                self.allow_unsigned and not self._packet_signed
            )

    def encode(self, msg: Any) -> bytes:
        """Pack (and sign) one message, advancing the packet sequence number."""
        if not self.signed:
            spec = _FAST.get(msg.id)
            if spec is not None:
                values = [getattr(msg, name) for name in spec[3]]
                return self.frame(msg.id, spec[1], spec[2].pack(*values))
        self.mav.send(msg)
        return self._sink.data

    def payload(self, msgid: int, values: tuple[Any, ...] | list[Any]) -> bytes:
        """The packed payload of message ``msgid`` (fields in wire order), to frame later,
        any number of times: a mission item is packed once however often it is sent."""
        return _FAST[msgid][2].pack(*values)

    def frame(self, msgid: int, crc_extra: int, payload: bytes) -> bytes:
        """One MAVLink 2 packet around a packed ``payload`` (trailing zeros cut, as MAVLink 2
        does), with the next sequence number; signed links go through pymavlink."""
        if self.signed:
            cls = mavlink.mavlink_map[msgid]
            values = cls.unpacker.unpack(payload)
            msg = cls(**dict(zip(cls.ordered_fieldnames, values, strict=True)))
            self.mav.send(msg)
            return self._sink.data
        n = len(payload)
        while n > 1 and payload[n - 1] == 0:
            n -= 1
        mav = self.mav
        head = bytes(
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
        body = head + payload[:n]
        crc = x25_crc(body[1:] + bytes((crc_extra,)))
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(body) + 2
        return body + bytes((crc & 0xFF, crc >> 8))

    def decode_fast(self, packet: bytes | memoryview) -> FastMessage | None:
        """A mission-protocol message or heartbeat of an unsigned link, read without
        pymavlink (CRC checked); None when this path does not apply (use ``decode_packet``)."""
        if self.signed or packet[0] != 0xFD or packet[2] & 0x01:
            return None
        msgid = packet[7] | (packet[8] << 8) | (packet[9] << 16)
        spec = _FAST.get(msgid)
        if spec is None:
            return None
        name, crc_extra, unpacker, fields = spec
        n = packet[1]
        end = 10 + n
        if len(packet) < end + 2:
            return None
        got = packet[end] | (packet[end + 1] << 8)
        c = binascii.crc_hqx((bytes(packet[1:end]) + _BYTE[crc_extra]).translate(_REV8), 0xFFFF)
        if ((_REV8[c & 0xFF] << 8) | _REV8[c >> 8]) != got:
            return FastMessage("BAD_DATA", -1, 0, 0, 0)
        payload = bytes(packet[10:end])
        size = unpacker.size
        if n < size:
            payload = payload + bytes(size - n)
        elif n > size:
            payload = payload[:size]
        msg = FastMessage(name, msgid, packet[4], packet[5], packet[6])
        msg.__dict__.update(zip(fields, unpacker.unpack(payload), strict=True))
        return msg

    def decode(self, data: bytes) -> list[Any]:
        """Every valid message in one datagram (bad bytes and bad signatures dropped)."""
        self._packet_signed = True  # unknown framing: accept only good signatures (if keyed)
        try:
            msgs = self.mav.parse_buffer(data)
        except mavlink.MAVError:
            # A bad signature raises even in robust mode; drop what was buffered.
            self.mav.buf = bytearray()
            self.mav.buf_index = 0
            return []
        if not msgs:
            return []
        return [m for m in msgs if m.get_type() != "BAD_DATA"]

    def decode_packet(self, packet: bytes) -> Any | None:
        """One whole packet already framed by the caller (CRC and signature checked), or None.

        Skips pymavlink's byte-stream parser, which costs as much again as the decoding."""
        self._packet_signed = packet[0] == 0xFD and bool(packet[2] & 0x01)
        try:
            msg = self.mav.decode(bytearray(packet))
        except (mavlink.MAVError, struct.error, IndexError):
            return None
        if msg is None or msg.get_type() == "BAD_DATA":
            return None
        return msg


def item_to_message(item: MissionItem, target_system: int, target_component: int) -> Any:
    """A MISSION_ITEM_INT carrying ``item`` exactly (float fields are sent as float32)."""
    return mavlink.MAVLink_mission_item_int_message(
        target_system,
        target_component,
        item.seq,
        item.frame,
        item.command,
        item.current,
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        item.x,
        item.y,
        item.z,
        item.mission_type,
    )


MSG_ID_MISSION_ITEM_INT = mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT
MISSION_ITEM_INT_CRC_EXTRA = mavlink.MAVLink_mission_item_int_message.crc_extra


def item_payload(
    codec: Codec, item: MissionItem, target_system: int, target_component: int
) -> bytes:
    """The packed MISSION_ITEM_INT payload of ``item`` (``item_to_message``'s, in wire order)."""
    return codec.payload(
        MSG_ID_MISSION_ITEM_INT,
        (
            item.param1,
            item.param2,
            item.param3,
            item.param4,
            item.x,
            item.y,
            item.z,
            item.seq,
            item.command,
            target_system,
            target_component,
            item.frame,
            item.current,
            item.autocontinue,
            item.mission_type,
        ),
    )


def message_to_item(msg: Any) -> MissionItem:
    """The MissionItem a MISSION_ITEM_INT (or legacy float MISSION_ITEM) carries."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        # The legacy message carries degrees as float32: scale back, exactly as far as float32
        # allows (a read-back over MISSION_ITEM is therefore coarser; comparison will say so).
        x, y = round(x * 1e7), round(y * 1e7)
    return MissionItem(
        seq=msg.seq,
        frame=msg.frame,
        command=msg.command,
        current=msg.current,
        autocontinue=msg.autocontinue,
        param1=msg.param1,
        param2=msg.param2,
        param3=msg.param3,
        param4=msg.param4,
        x=int(x),
        y=int(y),
        z=msg.z,
        mission_type=getattr(msg, "mission_type", 0),
    )


# Fields a read-back compares: every field of mission content (``current`` is left out: on
# download it reports which item the vehicle is executing now, and ArduPilot rewrites it).
COMPARED_FIELDS = ITEM_FIELDS
_FLOAT_FIELDS = frozenset({"param1", "param2", "param3", "param4", "z"})


def _float32_equal(a: float, b: float) -> bool:
    fa, fb = np.float32(a), np.float32(b)
    if math.isnan(fa) or math.isnan(fb):
        return bool(math.isnan(fa) and math.isnan(fb))
    return bool(fa == fb)


def first_difference(expected: MissionItem, actual: MissionItem) -> tuple[str, Any, Any] | None:
    """The first compared field where ``actual`` differs from ``expected`` (float32-exact,
    NaN equal to NaN), as (field, expected value, actual value); None if they agree."""
    for name in COMPARED_FIELDS:
        a, b = getattr(expected, name), getattr(actual, name)
        if name in _FLOAT_FIELDS:
            if not _float32_equal(a, b):
                return name, float(np.float32(a)), float(np.float32(b))
        elif int(a) != int(b):
            return name, int(a), int(b)
    return None
