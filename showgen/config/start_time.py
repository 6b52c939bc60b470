"""Is the show's liftoff far enough ahead for an upload? (checked against a clock)"""

from __future__ import annotations

import datetime as dt

from ..errors import ConfigError
from .schema import Show


def upload_lead_s(drones: int) -> float:
    """Seconds a show's start must lie ahead of now for the fleet to be uploaded, checked and
    started in time: 5 minutes, and 1 s a drone beyond 300 (the uploader verified 900 drones
    on loopback in well under that; a real radio link and a crew's checks take longer)."""
    return 300.0 + max(0, drones - 300) * 1.0


def check_start_time(
    show: Show, now: dt.datetime, *, allow_past: bool = False, drones: int | None = None
) -> str | None:
    """Refuse a start in the past or too soon for an upload (ConfigError naming the key and
    line); with ``allow_past`` (a replay or a rehearsal of an old show) return the sentence
    that says so instead. None when the start is fine."""
    start = show.timing.start_utc
    n = drones if drones is not None else (show.fleet.count or show.launch.rows * show.launch.cols)
    lead = upload_lead_s(n)
    ahead = (start - now).total_seconds()
    if ahead >= lead:
        return None
    when = start.strftime("%Y-%m-%dT%H:%M:%SZ")
    if ahead < 0:
        what = f"{when} is {_duration(-ahead)} in the past"
    else:
        what = f"{when} is only {_duration(ahead)} ahead, less than the {lead:.0f} s an upload of {n} drones needs"
    if allow_past:
        return f"timing.start_utc {what}; accepted for a replay (--allow-past-start)"
    line = show.raw_lines.get("timing.start_utc") if show.raw_lines else None
    where = f"{show.source}:{line}" if line else str(show.source)
    raise ConfigError(
        f"{where}: timing.start_utc: {what}; set a start at least {lead:.0f} s from now "
        "(or pass --allow-past-start for a replay)"
    )


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    if seconds < 172_800:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86_400:.0f} days"
