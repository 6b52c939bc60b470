"""A small pymavlink ground station for the sitl tests (loopback only, every wait bounded).

Written for the tests, apart from both sitl (the vehicle side) and showgen.link: it follows
the MAVLink devguide's client side (1.5 s default timeout, 250 ms for items, 5 retries).
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable, Sequence
from typing import Any

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Ground:
    """A ground station on 127.0.0.1: bind ``port`` (udpin) or send to ``peer`` (udpout)."""

    def __init__(
        self,
        port: int = 0,
        peer: tuple[str, int] | None = None,
        sysid: int = 255,
        compid: int = 190,
        signing_key: bytes | None = None,
        sign: bool = True,
        timeout_s: float = 1.5,
    ) -> None:
        self.timeout_s = timeout_s  # the spec's default timeout; tests may shorten it
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = sign
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
            self.mav.signing.link_id = 1
        self.peers: dict[int, tuple[str, int]] = {}
        if peer is not None:
            self.peers[0] = peer
        self.log: list[tuple[float, Any]] = []

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> Ground:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- wire ----------------------------------------------------------------------------
    def send(self, msg: Any, sysid: int = 1) -> None:
        addr = self.peers.get(sysid) or self.peers.get(0)
        assert addr is not None, "no vehicle address known yet (wait for a heartbeat)"
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.sock.sendto(buf, addr)

    def recv(self, timeout_s: float) -> list[Any]:
        self.sock.settimeout(max(0.0005, timeout_s))
        try:
            data, addr = self.sock.recvfrom(65536)
        except (TimeoutError, BlockingIOError):
            return []
        try:
            msgs = self.mav.parse_buffer(data) or []
        except mavlink.MAVError:
            msgs = []
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        out = []
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                continue
            self.peers.setdefault(m.get_srcSystem(), addr)
            self.peers.setdefault(0, addr)
            self.log.append((time.monotonic(), m))
            out.append(m)
        return out

    def wait(
        self,
        types: str | Sequence[str],
        timeout_s: float = 3.0,
        cond: Callable[[Any], bool] | None = None,
    ) -> Any | None:
        """The first message of ``types`` (and ``cond``) within ``timeout_s``, else None."""
        if isinstance(types, str):
            types = (types,)
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            for m in self.recv(left):
                if m.get_type() in types and (cond is None or cond(m)):
                    return m
        return None

    def collect(self, seconds: float) -> list[Any]:
        deadline = time.monotonic() + seconds
        out: list[Any] = []
        while (left := deadline - time.monotonic()) > 0:
            out.extend(self.recv(left))
        return out

    # ---- mission client ------------------------------------------------------------------
    def upload(
        self,
        items: Sequence[Any],
        mission_type: int = 0,
        sysid: int = 1,
        timeout_s: float | None = None,
        item_timeout_s: float = 0.25,
        retries: int = 5,
        request_wait_s: float = 1.2,
    ) -> tuple[int | None, list[str]]:
        """Upload MISSION_ITEM_INT messages; (final MISSION_ACK type or None, event log)."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        events: list[str] = []
        count = self.mav.mission_count_encode(sysid, 1, len(items), mission_type)
        tries = 0
        self.send(count, sysid)
        expected_first = True
        last_item: Any = None
        while True:
            # the vehicle drives the upload and re-requests after 1 s (ArduPilot)
            wait = timeout_s if expected_first else max(item_timeout_s, request_wait_s)
            m = self.wait(
                ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"),
                wait,
                lambda m: m.get_srcSystem() == sysid and m.mission_type == mission_type,
            )
            if m is None:
                tries += 1
                events.append("timeout")
                if tries > retries:
                    return None, events
                self.send(count if expected_first else last_item, sysid)
                continue
            tries = 0
            if m.get_type() == "MISSION_ACK":
                events.append(f"ack {m.type}")
                if m.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                    continue  # recoverable: wait for the vehicle's re-request
                return m.type, events
            expected_first = False
            events.append(f"req {m.seq}")
            if not 0 <= m.seq < len(items):
                events.append("bad request")
                return None, events
            it = items[m.seq]
            last_item = self.mav.mission_item_int_encode(
                sysid, 1, m.seq, it.frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mission_type,
            )  # fmt: skip
            self.send(last_item, sysid)

    def download(
        self,
        mission_type: int = 0,
        sysid: int = 1,
        timeout_s: float | None = None,
        item_timeout_s: float = 0.25,
        retries: int = 5,
    ) -> tuple[list[Any] | None, list[str]]:
        """Download; (MISSION_ITEM_INT messages or None on failure, event log)."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        events: list[str] = []
        count_msg = None
        for _ in range(retries + 1):
            self.send(self.mav.mission_request_list_encode(sysid, 1, mission_type), sysid)
            count_msg = self.wait(
                ("MISSION_COUNT", "MISSION_ACK"),
                timeout_s,
                lambda m: m.get_srcSystem() == sysid and m.mission_type == mission_type,
            )
            if count_msg is not None:
                break
            events.append("timeout count")
        if count_msg is None:
            return None, events
        if count_msg.get_type() == "MISSION_ACK":
            events.append(f"ack {count_msg.type}")
            return None, events
        got: list[Any] = []
        for seq in range(count_msg.count):
            item = None
            for _ in range(retries + 1):
                self.send(self.mav.mission_request_int_encode(sysid, 1, seq, mission_type), sysid)
                m = self.wait(
                    ("MISSION_ITEM_INT", "MISSION_ACK"),
                    item_timeout_s,
                    lambda m: m.get_srcSystem() == sysid and m.mission_type == mission_type,
                )
                if m is None:
                    events.append(f"timeout {seq}")
                    continue
                if m.get_type() == "MISSION_ACK":
                    events.append(f"ack {m.type}")
                    return None, events
                if m.seq != seq:
                    events.append(f"wrong seq {m.seq} for {seq}")
                    continue
                item = m
                break
            if item is None:
                return None, events
            got.append(item)
        self.send(
            self.mav.mission_ack_encode(sysid, 1, mavlink.MAV_MISSION_ACCEPTED, mission_type),
            sysid,
        )
        return got, events

    def command(self, command: int, *params: float, sysid: int = 1, timeout_s: float = 2.0) -> Any:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.mav.command_long_encode(sysid, 1, command, 0, *p), sysid)
        return self.wait(
            "COMMAND_ACK", timeout_s, lambda m: m.command == command and m.get_srcSystem() == sysid
        )
