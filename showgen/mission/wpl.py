"""QGC WPL 110 mission files (``drone_0001.waypoints``): write and read, field-exact.

One line per item, 12 tab-separated columns:
``seq current frame command p1 p2 p3 p4 x y z autocontinue``. Latitude and longitude are
printed with exactly 7 decimals from the int32 the wire carries (pymavlink's own writer
cuts to 6, about 0.1 m), p1..p4 and z as the shortest text of the float32 value's double,
so every field reads back exactly after the float32 / int32 cast.
"""

from __future__ import annotations

import math
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np

from ..errors import ShowgenError
from ..model import MissionItem

WPL_HEADER = "QGC WPL 110"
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


def format_waypoints(items: tuple[MissionItem, ...] | list[MissionItem]) -> str:
    """The text of a QGC WPL 110 file holding ``items`` in order."""
    lines = [WPL_HEADER]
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
        if not line or line.startswith("#"):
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
    return tuple(items)


def read_waypoints(path: str | Path) -> tuple[MissionItem, ...]:
    """Read a ``.waypoints`` file (QGC WPL 110); ShowgenError if unreadable or malformed."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ShowgenError(f"{path}: cannot be read ({exc}); rebuild the mission set") from None
    return parse_waypoints(text, str(path))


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

    def waypoints(self) -> list[str]:
        """``format_waypoints`` of every mission."""
        ints = [
            _texts(list(map(int, c))) for c in (self.seq, self.current, self.frame, self.command)
        ]
        degrees = [_degrees_e7_many(c) for c in (self.x, self.y)]
        auto = _texts(list(map(int, self.autocontinue)))
        f = self.floats
        lines = list(map("\t".join, zip(*ints, *f[:4], *degrees, f[4], auto, strict=True)))
        head = WPL_HEADER + "\n"
        s = self.start
        return [
            head + "\n".join(lines[a:b]) + "\n" if b > a else head
            for a, b in zip(s[:-1], s[1:], strict=True)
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
) -> list[str]:
    """``format_waypoints`` of many missions at once, from their fields as columns (mission d
    is rows start[d]:start[d+1]); the same text, built column by column."""
    rows = list(zip(seq, current, frame, command, *params, x, y, z, autocontinue, strict=True))
    return ItemTexts(rows, list(start)).waypoints()
