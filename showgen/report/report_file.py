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
    wind_max_force_ms2: float  # wind.max_force_ms2 of show.yaml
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
    try:
        site, lim, reh = data["site"], data["limits"], data["rehearsal"]
        wind = data["wind"]
        settings = wind["settings"] if isinstance(wind.get("settings"), dict) else wind
        start = dt.datetime.strptime(data["start_utc"], "%Y-%m-%dT%H:%M:%SZ")
        return ReportFile(
            path=path,
            version=int(data["version"]),
            show=str(data["show"]),
            config_sha256=str(data["config_sha256"]),
            start_utc=start.replace(tzinfo=dt.UTC),
            firmware=str(data["firmware"]),
            drone_count=int(data["drone_count"]),
            site=Site(
                lat_deg=float(site["lat_deg"]),
                lon_deg=float(site["lon_deg"]),
                alt_amsl_m=float(site["alt_amsl_m"]),
                heading_deg=float(site["heading_deg"]),
            ),
            limits=ReportLimits(**{k: float(lim[k]) for k in _LIMIT_KEYS}),
            rehearsal=RehearsalTolerances(
                max_deviation_m=float(reh["max_deviation_m"]),
                arrival_tolerance_m=float(reh["arrival_tolerance_m"]),
                min_separation_m=float(reh["min_separation_m"]),
            ),
            segments=tuple(
                ReportSegment(
                    str(s["name"]), str(s["kind"]), float(s["t_start_s"]), float(s["t_end_s"])
                )
                for s in data["segments"]
            ),
            sample_s=float(data["choreography"]["sample_s"]),
            wind_max_force_ms2=float(settings["max_force_ms2"]),
            data=data,
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        what = exc.args[0] if isinstance(exc, KeyError) else exc
        raise ShowgenError(
            f"{path}: lacks {what!r} or holds it in another form (limits, rehearsal, site, "
            "segments, wind); rebuild the mission set"
        ) from None


_LIMIT_KEYS = tuple(ReportLimits.__dataclass_fields__)
