"""``params.parm``: the ArduPilot parameters a show's timing model assumes, set on every drone.

The format MAVProxy (``param load``) and Mission Planner read: one ``NAME VALUE`` per line,
``#`` starts a comment. showgen's sheet opens with a version line and lists the names sorted::

    # showgen parameter sheet, version 1
    WPNAV_ACCEL 250
    WPNAV_SPEED 1000.0

Values are printed exactly: an integral value as an integer, any other as the shortest text
that reads back to the same double (``repr``). On the vehicle a parameter is a float32
(PARAM_VALUE carries float32), so the uploader compares at float32 precision.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path

from ..errors import ShowgenError

PARAM_SHEET_VERSION = 1
PARAM_SHEET_NAME = "params.parm"
_VERSION_LINE = re.compile(r"^#\s*showgen parameter sheet, version (\d+)\s*$")
# ArduPilot parameter names: upper-case letters, digits and underscores, at most 16 characters
# (AP_MAX_NAME_SIZE; PARAM_VALUE's param_id is char[16]).
_NAME = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")


def format_value(v: float) -> str:
    """``250`` for 250.0, ``0.35`` for 0.35: integral values as integers, others by ``repr``."""
    f = float(v)
    if not math.isfinite(f):
        raise ShowgenError(f"parameter value {v!r} is not a finite number")
    if f.is_integer() and abs(f) < 2**53:
        return str(int(f))
    return repr(f)


def format_param_sheet(values: Mapping[str, float]) -> str:
    """The text of a parameter sheet: the version line, then ``NAME VALUE`` sorted by name."""
    lines = [f"# showgen parameter sheet, version {PARAM_SHEET_VERSION}"]
    for name in sorted(values):
        if not _NAME.match(name):
            raise ShowgenError(
                f"parameter name {name!r}: ArduPilot names are 1..16 characters A-Z, 0-9, _"
            )
        lines.append(f"{name} {format_value(values[name])}")
    return "\n".join(lines) + "\n"


def parse_param_sheet(text: str, source: str = PARAM_SHEET_NAME) -> dict[str, float]:
    """The values of a sheet's text; ShowgenError names the line and the cause."""
    lines = text.splitlines()
    first = lines[0].strip() if lines else ""
    m = _VERSION_LINE.match(first)
    if m is None:
        raise ShowgenError(
            f"{source}:1: first line must be '# showgen parameter sheet, version "
            f"{PARAM_SHEET_VERSION}', got {first[:60]!r}; rebuild the mission set"
        )
    if int(m.group(1)) != PARAM_SHEET_VERSION:
        raise ShowgenError(
            f"{source}:1: parameter sheet version {m.group(1)}, this showgen reads version "
            f"{PARAM_SHEET_VERSION}; rebuild the mission set with this showgen"
        )
    values: dict[str, float] = {}
    where_of: dict[str, int] = {}
    for n, raw in enumerate(lines[1:], start=2):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        where = f"{source}:{n}"
        cols = line.replace(",", " ").split()
        if len(cols) != 2:
            raise ShowgenError(f"{where}: expected 'NAME VALUE', got {raw.strip()[:60]!r}")
        name, text_value = cols
        if not _NAME.match(name):
            raise ShowgenError(
                f"{where}: {name[:40]!r} is not an ArduPilot parameter name "
                "(1..16 characters A-Z, 0-9, _)"
            )
        try:
            value = float(text_value)
        except ValueError:
            raise ShowgenError(
                f"{where}: {name} value {text_value[:40]!r} is not a number"
            ) from None
        if not math.isfinite(value):
            raise ShowgenError(f"{where}: {name} value {text_value!r} is not a finite number")
        if name in values:
            raise ShowgenError(f"{where}: {name} is set twice (first on line {where_of[name]})")
        values[name] = value
        where_of[name] = n
    return values


def read_param_sheet(path: str | Path) -> dict[str, float]:
    """Read a ``params.parm``; ShowgenError names the file, line and cause of any problem."""
    path = Path(path)
    try:
        if not path.is_file():
            if path.exists():
                raise ShowgenError(f"{path}: not a regular file; a parameter sheet is a text file")
            raise ShowgenError(f"{path}: no such parameter sheet; rebuild the mission set")
        data = path.read_bytes()
    except OSError as exc:
        raise ShowgenError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ShowgenError(
            f"{path}: not UTF-8 text; a parameter sheet is NAME VALUE lines"
        ) from None
    return parse_param_sheet(text, str(path))


__all__ = [
    "PARAM_SHEET_NAME",
    "PARAM_SHEET_VERSION",
    "format_param_sheet",
    "format_value",
    "parse_param_sheet",
    "read_param_sheet",
]
