"""The pure stages in order, formation to the missions as flown, for every command that plans.

No files, sockets or clocks here beyond the formation stage's image reads; ``Progress``
prints one line per stage on stderr (the only output), so build, report and rehearse agree.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


class Progress:
    """Per-stage progress lines on stderr: '[3/6] choreography ... 1.2 s'."""

    def __init__(self, total: int, quiet: bool = False) -> None:
        self.total = total
        self.done = 0
        self.quiet = quiet
        self.timings: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        self.done += 1
        tty = sys.stderr.isatty()
        if not self.quiet:
            end = "" if tty else "\n"
            print(f"[{self.done}/{self.total}] {name} ...", end=end, file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        yield
        dt = time.perf_counter() - t0
        self.timings[name] = dt
        if not self.quiet:
            if tty:
                print(f" {dt:.1f} s", file=sys.stderr, flush=True)
            else:
                print(f"[{self.done}/{self.total}] {name} done in {dt:.1f} s", file=sys.stderr)


def plan_show(show: Any, progress: Progress) -> dict[str, Any]:
    """Run the pure stages, formation to validation; return what the exporters need."""
    from . import choreograph, formation, validate

    with progress.stage("formations"):
        displays = formation.build_displays(show)
    with progress.stage("choreography"):
        choreo = choreograph.choreograph(show, displays)
    with progress.stage("validation"):
        planned = validate.validate(choreo.trajectories, show.limits)
    return {"displays": displays, "choreography": choreo, "validation": planned}


def fly_show(
    show: Any, choreo: Any, progress: Progress, *, check_wind: bool = True
) -> dict[str, Any]:
    """Missions from the choreography, the trajectories the autopilots fly from them alone,
    their validation and (``check_wind``) the wind sensitivity of the plan."""
    from . import mission, sensitivity, validate

    with progress.stage("missions"):
        missions = mission.build_missions(show, choreo)
        flown = mission.reconstruct_trajectories(show, missions, choreo)
        check_flown = validate.validate(flown, show.limits)
    out: dict[str, Any] = {"missions": missions, "flown": flown, "validation": check_flown}
    if check_wind:
        with progress.stage("wind sensitivity"):
            out["wind"] = sensitivity.wind_sensitivity(show, choreo)
    return out
