"""report.json read back: its version, and the typed parts other commands read (rehearse).

The build writes report.json (``summary.summarize``); ``read_report`` checks its ``version``
and types the fields a rehearsal of the built folder needs, naming the file and what it
lacks when it cannot.
"""

from __future__ import annotations

import datetime as dt
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..config import Site
from ..errors import ShowgenError

REPORT_VERSION = 1


@dataclass(frozen=True)
class ReportLimits:
    """show.yaml's limits as the build recorded them (report.json ``limits``): m, m/s, m/s²."""

    min_separation_m: float
    max_speed_h_ms: float
    max_speed_v_ms: float
    max_accel_ms2: float
    max_altitude_m: float


@dataclass(frozen=True)
class RehearsalTolerances:
    """What a rehearsal of the built folder is judged by (report.json ``rehearsal``), metres."""

    max_deviation_m: float
    arrival_tolerance_m: float
    min_separation_m: float  # show.yaml's rehearsal.min_separation_m, else limits'


@dataclass(frozen=True)
class ReportSegment:
    """One stretch of the show's time line (report.json ``segments``), seconds from liftoff."""

    name: str
    kind: str  # "takeoff" | "transition" | "hold" | "landing"
    t_start_s: float
    t_end_s: float


@dataclass(frozen=True)
class ReportFile:
    """The parts of a built folder's report.json that other commands read back (rehearse).

    ``read_report`` checks the version and every field here; ``data`` is the whole file."""

    path: Path
    version: int
    show: str
    config_sha256: str
    start_utc: dt.datetime
    firmware: str
    drone_count: int
    site: Site
    limits: ReportLimits
    rehearsal: RehearsalTolerances
    segments: tuple[ReportSegment, ...]
    sample_s: float  # choreography.sample_s: the planned keyframes' step
    wind_max_force_ms2: float  # wind.settings.max_force_ms2: show.yaml's wind.max_force_ms2
    data: Mapping[str, Any] = field(repr=False, compare=False, default_factory=dict)


def read_report(path: Path | str) -> ReportFile:
    """report.json of a built folder, its ``version`` checked (REPORT_VERSION) and the fields
    of ``ReportFile`` typed; ShowgenError naming the file and what it lacks otherwise.

    Parameters
    ----------
    path : the report.json (``missions/<show>/report.json``).

    Returns
    -------
    ReportFile

    Raises
    ------
    ShowgenError
        The file is absent, not JSON, of another ``version``, or lacks a field (or holds it
        as another type): the message names the file and the field (``limits.max_speed_v_ms``).
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ShowgenError(
            f"{path} not found: the mission set lacks the build report that holds its "
            "time line; rebuild it with `showgen build show.yaml`, or rehearse the show.yaml"
        ) from None
    except json.JSONDecodeError as exc:
        raise ShowgenError(f"{path}: not valid JSON ({exc}); rebuild the mission set") from None
    if not isinstance(data, dict) or data.get("version") != REPORT_VERSION:
        version = data.get("version") if isinstance(data, dict) else None
        raise ShowgenError(
            f"{path}: version {version!r}, this showgen reads {REPORT_VERSION}; rebuild"
        )
    field_of = _Fields(path, data)
    start = field_of.text("start_utc")
    try:
        start_utc = dt.datetime.strptime(start, "%Y-%m-%dT%H:%M:%SZ").replace(tzinfo=dt.UTC)
    except ValueError:
        raise field_of.refuse(("start_utc",), f"is {start!r}, not a UTC time") from None
    segments = field_of.get("segments")
    if not isinstance(segments, list) or not segments:
        raise field_of.refuse(("segments",), f"is {segments!r}, not a list of segments")
    return ReportFile(
        path=path,
        version=REPORT_VERSION,
        show=field_of.text("show"),
        config_sha256=field_of.text("config_sha256"),
        start_utc=start_utc,
        firmware=field_of.text("firmware"),
        drone_count=field_of.whole("drone_count"),
        site=Site(**{k: field_of.number("site", k) for k in _SITE_KEYS}),
        limits=ReportLimits(**{k: field_of.number("limits", k) for k in _LIMIT_KEYS}),
        rehearsal=RehearsalTolerances(
            **{k: field_of.number("rehearsal", k) for k in _TOLERANCE_KEYS}
        ),
        segments=tuple(
            ReportSegment(
                name=field_of.text("segments", k, "name"),
                kind=field_of.text("segments", k, "kind"),
                t_start_s=field_of.number("segments", k, "t_start_s"),
                t_end_s=field_of.number("segments", k, "t_end_s"),
            )
            for k in range(len(segments))
        ),
        sample_s=field_of.number("choreography", "sample_s"),
        wind_max_force_ms2=field_of.number("wind", "settings", "max_force_ms2"),
        data=data,
    )


class _Fields:
    """report.json's fields by their keys, each refused by its dotted name
    (``limits.max_speed_v_ms``, ``segments[2].t_end_s``) when absent or of another type."""

    def __init__(self, path: Path, data: Mapping[str, Any]) -> None:
        self.path, self.data = path, data

    def refuse(self, keys: tuple[str | int, ...], what: str) -> ShowgenError:
        """The error naming the file, the field and what is wrong with it."""
        return ShowgenError(
            f"{self.path}: {_dotted(keys)} {what}; this showgen reads report.json version "
            f"{REPORT_VERSION} as `showgen build` writes it: rebuild the mission set"
        )

    def get(self, *keys: str | int) -> Any:
        """The value at ``keys`` (mapping keys, list indices); refused when absent."""
        node: Any = self.data
        for depth, key in enumerate(keys):
            holds = (
                key in node
                if isinstance(key, str) and isinstance(node, Mapping)
                else isinstance(key, int) and isinstance(node, list) and 0 <= key < len(node)
            )
            if not holds:
                if depth and not isinstance(node, Mapping | list):
                    raise self.refuse(keys[:depth], f"is {node!r}, not a table")
                raise self.refuse(keys[: depth + 1], "is missing")
            node = node[key]
        return node

    def number(self, *keys: str | int) -> float:
        """A real number (an int or a float, not a bool)."""
        value = self.get(*keys)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.refuse(keys, f"is {value!r}, not a number")
        return float(value)

    def whole(self, *keys: str | int) -> int:
        """A whole number (not a bool)."""
        value = self.get(*keys)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.refuse(keys, f"is {value!r}, not a whole number")
        return value

    def text(self, *keys: str | int) -> str:
        """A string."""
        value = self.get(*keys)
        if not isinstance(value, str):
            raise self.refuse(keys, f"is {value!r}, not a text")
        return value


def _dotted(keys: tuple[str | int, ...]) -> str:
    """("segments", 2, "t_end_s") -> "segments[2].t_end_s"."""
    out = ""
    for key in keys:
        out += f"[{key}]" if isinstance(key, int) else (f".{key}" if out else key)
    return out


_SITE_KEYS = ("lat_deg", "lon_deg", "alt_amsl_m", "heading_deg")
_LIMIT_KEYS = tuple(ReportLimits.__dataclass_fields__)
_TOLERANCE_KEYS = tuple(RehearsalTolerances.__dataclass_fields__)
