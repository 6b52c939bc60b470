"""QGC WPL 110 mission files (``drone_0001.waypoints``): write and read, field-exact.

One line per item, 12 tab-separated columns:
``seq current frame command p1 p2 p3 p4 x y z autocontinue``. Latitude and longitude are
printed with exactly 7 decimals from the int32 the wire carries (pymavlink's own writer
cuts to 6, about 0.1 m), p1..p4 and z as the shortest text of the float32 value's double,
so every field reads back exactly after the float32 / int32 cast.

A mission file names its drone on the line after the header (``identity_line``)::

    QGC WPL 110
    # showgen mission version 1: drone 17 network 0 sysid 17

so a file handed to the wrong drone (a manifest whose entries were swapped, files renamed)
is caught by the uploader before anything is sent. The line is a ``#`` comment: MAVProxy's
``wp load`` (pymavlink ``mavwp._read_waypoints_v110``) skips lines starting with ``#`` and
Mission Planner reads the items after it. QGroundControl's text loader
(``MissionController::_loadTextMissionFile``) takes every line after the header as a
12-column item and calls the file corrupted otherwise -- no line can be added that it
accepts -- so QGroundControl opens the drone's ``.plan``, which names the drone in its
top-level ``showgen`` key.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np

from ..errors import ShowgenError
from ..model import MissionItem

WPL_HEADER = "QGC WPL 110"
#: The version of showgen's identity line (``identity_line``); checked on read.
WPL_IDENTITY_VERSION = 1
_IDENTITY_PREFIX = "# showgen mission"
_IDENTITY = re.compile(
    r"^# showgen mission version (\d+): drone (\d+) network (\d+) sysid (\d+)\s*$"
)
_IDENTITY_VERSION = re.compile(r"^# showgen mission version (\S+?):?(\s|$)")


@dataclass(frozen=True)
class MissionIdentity:
    """The drone a mission file was written for: its id and its address (network, sysid)."""

    drone_id: int
    network: int
    sysid: int

    def describe(self) -> str:
        return f"drone {self.drone_id} (network {self.network}, sysid {self.sysid})"


def identity_line(identity: MissionIdentity) -> str:
    """The comment line (no newline) that names the drone of a ``.waypoints`` file."""
    return (
        f"{_IDENTITY_PREFIX} version {WPL_IDENTITY_VERSION}: drone {identity.drone_id} "
        f"network {identity.network} sysid {identity.sysid}"
    )


def parse_identity_line(line: str, where: str) -> MissionIdentity | None:
    """The identity a ``# showgen mission`` line states; None for any other line.
    ShowgenError for a showgen line of another version or malformed."""
    line = line.strip()
    if not line.startswith(_IDENTITY_PREFIX):
        return None
    m = _IDENTITY.match(line)
    if m is None:
        v = _IDENTITY_VERSION.match(line)
        if v is not None and v.group(1) != str(WPL_IDENTITY_VERSION):
            raise ShowgenError(
                f"{where}: mission identity version {v.group(1)}, this showgen reads version "
                f"{WPL_IDENTITY_VERSION}; rebuild the mission set"
            )
        raise ShowgenError(
            f"{where}: malformed identity line {line[:80]!r}; expected "
            f"'{_IDENTITY_PREFIX} version {WPL_IDENTITY_VERSION}: drone N network N sysid N'"
        )
    version, drone, network, sysid = (int(g) for g in m.groups())
    if version != WPL_IDENTITY_VERSION:
        raise ShowgenError(
            f"{where}: mission identity version {version}, this showgen reads version "
            f"{WPL_IDENTITY_VERSION}; rebuild the mission set"
        )
    return MissionIdentity(drone, network, sysid)


_COLUMNS = 12
_INT32 = (-(2**31), 2**31 - 1)


def format_float32(v: float) -> str:
    """The float32 value of ``v`` as text that reads back to the same float32 (NaN as nan)."""
    f = float(np.float32(v))
    if math.isnan(f):
        return "nan"
    return repr(f)


def format_degrees_e7(v: int) -> str:
    """An int32 degrees × 1e7 as degrees with exactly 7 decimals, by integer arithmetic."""
    sign = "-" if v < 0 else ""
    whole, frac = divmod(abs(int(v)), 10_000_000)
    return f"{sign}{whole}.{frac:07d}"


def format_waypoints(
    items: tuple[MissionItem, ...] | list[MissionItem], identity: MissionIdentity | None = None
) -> str:
    """The text of a QGC WPL 110 file holding ``items`` in order (naming its drone on the
    second line if ``identity`` is given)."""
    lines = [WPL_HEADER]
    if identity is not None:
        lines.append(identity_line(identity))
    for it in items:
        cols = (
            str(int(it.seq)),
            str(int(it.current)),
            str(int(it.frame)),
            str(int(it.command)),
            format_float32(it.param1),
            format_float32(it.param2),
            format_float32(it.param3),
            format_float32(it.param4),
            format_degrees_e7(it.x),
            format_degrees_e7(it.y),
            format_float32(it.z),
            str(int(it.autocontinue)),
        )
        lines.append("\t".join(cols))
    return "\n".join(lines) + "\n"


def _parse_e7(text: str, where: str) -> int:
    """Degrees text -> int32 × 1e7, exactly (Decimal, no binary rounding)."""
    try:
        d = Decimal(text) * 10_000_000
    except InvalidOperation:
        raise ShowgenError(f"{where}: {text!r} is not a number of degrees") from None
    if not d.is_finite():
        raise ShowgenError(f"{where}: {text!r} is not a finite number of degrees")
    v = int(d.to_integral_value())
    if not _INT32[0] <= v <= _INT32[1]:
        raise ShowgenError(f"{where}: {text!r} degrees is out of the int32 × 1e7 range")
    return v


def _parse_f32(text: str, where: str) -> float:
    try:
        return float(np.float32(float(text)))
    except ValueError:
        raise ShowgenError(f"{where}: {text!r} is not a number") from None


def _parse_int(text: str, where: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise ShowgenError(f"{where}: {text!r} is not a whole number") from None


def parse_waypoints(text: str, source: str = "<waypoints>") -> tuple[MissionItem, ...]:
    """Items of a QGC WPL 110 text; ShowgenError names the file and line of any problem."""
    return parse_mission_file(text, source)[1]


def parse_mission_file(
    text: str, source: str = "<waypoints>"
) -> tuple[MissionIdentity | None, tuple[MissionItem, ...]]:
    """The identity line (None if the file has none) and the items of a QGC WPL 110 text."""
    identity: MissionIdentity | None = None
    lines = text.splitlines()
    if not lines or lines[0].strip() != WPL_HEADER:
        first = lines[0].strip() if lines else ""
        raise ShowgenError(
            f"{source}: first line must be {WPL_HEADER!r}, got {first!r}; "
            "this is not a QGC WPL 110 mission file"
        )
    items: list[MissionItem] = []
    for n, raw in enumerate(lines[1:], start=2):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            found = parse_identity_line(line, f"{source}:{n}")
            if found is not None:
                if identity is not None or items:
                    raise ShowgenError(
                        f"{source}:{n}: the identity line must come once, right after the header"
                    )
                identity = found
            continue
        cols = line.split("\t") if "\t" in line else line.split()
        where = f"{source}:{n}"
        if len(cols) != _COLUMNS:
            raise ShowgenError(
                f"{where}: {len(cols)} columns, QGC WPL 110 needs {_COLUMNS} "
                "(seq current frame command p1 p2 p3 p4 x y z autocontinue)"
            )
        seq = _parse_int(cols[0], where)
        if seq != len(items):
            raise ShowgenError(f"{where}: seq {seq} out of order, expected {len(items)}")
        items.append(
            MissionItem(
                seq=seq,
                current=_parse_int(cols[1], where),
                frame=_parse_int(cols[2], where),
                command=_parse_int(cols[3], where),
                param1=_parse_f32(cols[4], where),
                param2=_parse_f32(cols[5], where),
                param3=_parse_f32(cols[6], where),
                param4=_parse_f32(cols[7], where),
                x=_parse_e7(cols[8], where),
                y=_parse_e7(cols[9], where),
                z=_parse_f32(cols[10], where),
                autocontinue=_parse_int(cols[11], where),
            )
        )
    return identity, tuple(items)


def read_waypoints(path: str | Path) -> tuple[MissionItem, ...]:
    """Read a ``.waypoints`` file (QGC WPL 110); ShowgenError if unreadable or malformed."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ShowgenError(f"{path}: cannot be read ({exc}); rebuild the mission set") from None
    return parse_waypoints(text, str(path))


def read_mission_file(path: str | Path) -> tuple[MissionIdentity | None, tuple[MissionItem, ...]]:
    """``read_waypoints`` with the identity line the file carries (None if it has none)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ShowgenError(f"{path}: cannot be read ({exc}); rebuild the mission set") from None
    return parse_mission_file(text, str(path))


def read_identity(path: str | Path) -> MissionIdentity | None:
    """The identity line of a ``.waypoints`` file, reading only its first lines (None if it
    has none, or the file cannot be read)."""
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            head = [f.readline() for _ in range(2)]
    except OSError:
        return None
    try:
        return parse_identity_line(head[1], str(path)) if len(head) > 1 else None
    except ShowgenError:
        return None


_FIELDS = (
    "seq",
    "current",
    "frame",
    "command",
    "param1",
    "param2",
    "param3",
    "param4",
    "x",
    "y",
    "z",
    "autocontinue",
)


class ItemTexts:
    """Many missions' items as columns, and their fields as the files print them (each
    value converted once, for the ``.waypoints`` and the ``.plan`` alike)."""

    def __init__(self, rows: list[tuple], start: list[int]) -> None:
        cols = list(zip(*rows, strict=True)) if rows else [()] * len(_FIELDS)
        (
            self.seq,
            self.current,
            self.frame,
            self.command,
            p1,
            p2,
            p3,
            p4,
            self.x,
            self.y,
            self.z,
            self.autocontinue,
        ) = cols
        self.start = start
        # float32 values as the shortest text that reads back to them (NaN as nan)
        self.floats = [
            _texts(np.asarray(c, dtype=np.float64).astype(np.float32).astype(float).tolist())
            for c in (p1, p2, p3, p4, self.z)
        ]

    @classmethod
    def of(cls, missions: list[tuple[MissionItem, ...]] | tuple) -> ItemTexts:
        from itertools import chain
        from operator import attrgetter

        get = attrgetter(*_FIELDS)
        rows = list(map(get, chain.from_iterable(missions)))
        start = [0]
        for m in missions:
            start.append(start[-1] + len(m))
        return cls(rows, start)

    def json_floats(self) -> list[list[str]]:
        """p1..p4 and z as JSON numbers: NaN is null, infinities are refused (as json does)."""
        out = []
        for col in self.floats:
            if "inf" in col or "-inf" in col:
                raise ValueError("Out of range float values are not JSON compliant")
            out.append(["null" if v == "nan" else v for v in col])
        return out

    def waypoints(self, identities: list[MissionIdentity] | None = None) -> list[str]:
        """``format_waypoints`` of every mission (naming each its drone, if given)."""
        ints = [
            _texts(list(map(int, c))) for c in (self.seq, self.current, self.frame, self.command)
        ]
        degrees = [_degrees_e7_many(c) for c in (self.x, self.y)]
        auto = _texts(list(map(int, self.autocontinue)))
        f = self.floats
        lines = list(map("\t".join, zip(*ints, *f[:4], *degrees, f[4], auto, strict=True)))
        head = WPL_HEADER + "\n"
        s = self.start
        heads = (
            [head] * (len(s) - 1)
            if identities is None
            else [head + identity_line(i) + "\n" for i in identities]
        )
        return [
            h + "\n".join(lines[a:b]) + "\n" if b > a else h
            for h, a, b in zip(heads, s[:-1], s[1:], strict=True)
        ]


def _texts(values: list) -> list[str]:
    """``repr`` of each value (ints and floats: ``str`` is ``repr``), each distinct value
    converted once: a fleet's items repeat a few thousand values (0.0, 0.5, seq numbers...)."""
    memo: dict = {}
    get = memo.get
    out = []
    append = out.append
    for v in values:
        t = get(v)
        if t is None:
            t = repr(v)
            if v != 0 or type(v) is int:  # 0.0 and -0.0 are one key but two texts
                memo[v] = t
        append(t)
    return out


def _degrees_e7_many(values) -> list[str]:
    """``format_degrees_e7`` of many int32 values, digits made by numpy."""
    v = np.asarray(values, dtype=np.int64)
    if len(v) == 0:
        return []
    if (np.abs(v) >= 10**10).any():  # beyond int32 degrees: the plain way
        return [format_degrees_e7(int(a)) for a in v.tolist()]
    neg = v < 0
    whole, frac = np.divmod(np.abs(v), 10_000_000)
    nd = 1 + (whole >= 10) + (whole >= 100)
    width = 12
    chars = np.zeros((len(v), width), dtype=np.uint8)
    sgn = neg.astype(np.int64)
    dot = sgn + nd
    for j in range(width):
        c = np.zeros(len(v), dtype=np.int64)
        c[(j < sgn)] = ord("-")
        in_whole = (j >= sgn) & (j < dot)
        pw = np.maximum(nd - 1 - (j - sgn), 0)
        c[in_whole] = ord("0") + (whole[in_whole] // 10 ** pw[in_whole]) % 10
        c[j == dot] = ord(".")
        in_frac = (j > dot) & (j <= dot + 7)
        fpw = np.maximum(7 - (j - dot), 0)
        c[in_frac] = ord("0") + (frac[in_frac] // 10 ** fpw[in_frac]) % 10
        chars[:, j] = c
    return chars.view(f"S{width}").ravel().astype(f"U{width}").tolist()


def format_waypoints_many(
    seq: list,
    current: list,
    frame: list,
    command: list,
    params: tuple[list, list, list, list],
    x: list,
    y: list,
    z: list,
    autocontinue: list,
    start: list[int],
    identities: list[MissionIdentity] | None = None,
) -> list[str]:
    """``format_waypoints`` of many missions at once, from their fields as columns (mission d
    is rows start[d]:start[d+1]); the same text, built column by column."""
    rows = list(zip(seq, current, frame, command, *params, x, y, z, autocontinue, strict=True))
    return ItemTexts(rows, list(start)).waypoints(identities)
