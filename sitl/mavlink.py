"""pymavlink's ArduPilot dialect, MAVLink 2 (the environment variable must precede the import).

pymavlink computes MAVLink's CRC-16/MCRF4XX byte by byte in Python unless the optional
``fastcrc`` package is installed; a fleet of a thousand vehicles spends a large share of its
CPU there. Without ``fastcrc``, pymavlink is given the same CRC computed in C by
``binascii.crc_hqx`` (CRC-CCITT, the same polynomial unreflected) on bit-reversed bytes --
the function pymavlink itself would take from ``fastcrc``: ``mcrf4xx(data, crc) -> crc``.
"""

from __future__ import annotations

import binascii
import os

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402
from pymavlink.generator import mavcrc  # noqa: E402

_REV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))


def mcrf4xx(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX of ``data`` continuing from ``crc``: the reflected CRC-CCITT as the
    unreflected one over bit-reversed bytes, with the register reversed in and out."""
    init = (_REV8[crc & 0xFF] << 8) | _REV8[crc >> 8]
    c = binascii.crc_hqx(bytes(data).translate(_REV8), init)
    return (_REV8[c & 0xFF] << 8) | _REV8[c >> 8]


if getattr(mavcrc, "mcrf4xx", None) is None and hasattr(mavcrc, "x25crc_fast"):
    mavcrc.mcrf4xx = mcrf4xx
    mavcrc.x25crc = mavcrc.x25crc_fast
    mavlink.x25crc = mavcrc.x25crc_fast

__all__ = ["mavlink", "mcrf4xx"]
