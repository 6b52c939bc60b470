"""The pure stages in order, formation to the missions as flown, for every command that plans.

``build_show(show, progress) -> BuiltShow`` runs them (build, validate, report, rehearse and
the benchmarks all call it); ``write_show`` writes a built show into a folder (formations,
mission set, report.json, the report) and ``publish_show`` does that into a staging folder
that replaces the show's output whole. No files, sockets or clocks in ``build_show`` beyond
the formation stage's image reads and the stages' timing; a caller's ``Progress`` hears each
stage start and end (the CLI prints them: ``showgen.cli.console``).
"""

from __future__ import annotations

import datetime as dt
import math
import os
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from .errors import ShowgenError, UnsafeShowError
from .model import Choreography, DisplayFormation, DroneMission, Trajectories, ValidationResult

if TYPE_CHECKING:
    from .config import Show
    from .mission import CornerResult


class Progress(Protocol):
    """Hears each stage of a build start and end (``showgen.cli.console.Console`` prints
    them as '[3/8] choreography ... 1.2 s')."""

    def stage(self, name: str) -> None:
        """The stage ``name`` starts."""

    def done(self, name: str, seconds: float) -> None:
        """The stage ``name`` ended after ``seconds`` of wall time."""


@contextmanager
def timed_stage(
    name: str, progress: Progress | None, timings: dict[str, float] | None = None
) -> Iterator[None]:
    """Time the stage ``name``: ``progress`` hears it start and end, ``timings`` keeps its
    seconds. A stage that raises is neither done nor timed."""
    if progress is not None:
        progress.stage(name)
    t0 = time.perf_counter()
    yield
    seconds = time.perf_counter() - t0
    if timings is not None:
        timings[name] = seconds
    if progress is not None:
        progress.done(name, seconds)


# ---------------------------------------------------------------- bounded work

#: Peak memory per drone and keyframe of a build (trajectories (N, K, 3) float64, colours,
#: the validator's copies, the missions flown by the autopilot model, the wind replay):
#: measured 127 B on the default show at choreography.sample_s 0.02 (900 drones x 10,777
#: keyframes, 1.41 GB peak RSS, one worker); 160 leaves a margin.
BYTES_PER_DRONE_KEYFRAME = 160
#: What the process holds whatever the show (Python, numpy, scipy, OpenCV, matplotlib).
BASE_BYTES = 150_000_000  # measured: the small show validates in 187 MB peak
#: The share of the machine's RAM a show may plan in, unless SHOWGEN_MEMORY_BUDGET says.
DEFAULT_BUDGET_FRACTION = 0.5
BUDGET_ENV = "SHOWGEN_MEMORY_BUDGET"
#: The stage in which the parameter spread's corners and the wind replay share the workers.
SPREAD_STAGE = "parameter spread and wind sensitivity"


class WorkBoundError(ShowgenError):
    """The show would need more memory than the budget, or longer than the batteries fly."""


def machine_ram_bytes() -> int:
    """Physical RAM (MemTotal of /proc/meminfo, else sysconf)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemTotal:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8 * 1024**3


def parse_budget(text: str, ram: int) -> int:
    """'50%' -> that share of ``ram``; '4G', '512M', '2.5GB', '1000000' -> bytes."""
    t = text.strip().upper().removesuffix("B")
    try:
        if t.endswith("%"):
            pct = float(t[:-1])
            if not 0.0 < pct <= 100.0:
                raise ValueError
            return int(ram * pct / 100.0)
        mult = {"K": 1024, "M": 1024**2, "G": 1024**3, "T": 1024**4}.get(t[-1:], 1)
        value = float(t[:-1] if t[-1:] in "KMGT" else t)
        if not (math.isfinite(value) and value > 0):
            raise ValueError
        return int(value * mult)
    except (ValueError, IndexError, OverflowError):
        raise ShowgenError(
            f"memory budget {text!r}: give a size such as 4G or 512M, or a share of RAM such "
            f"as 50% (--memory-budget or {BUDGET_ENV})"
        ) from None


def memory_budget() -> tuple[int, str]:
    """(bytes, where it came from) : SHOWGEN_MEMORY_BUDGET, else half the machine's RAM."""
    ram = machine_ram_bytes()
    env = os.environ.get(BUDGET_ENV, "").strip()
    if env:
        return parse_budget(env, ram), f"{BUDGET_ENV}={env}"
    return int(ram * DEFAULT_BUDGET_FRACTION), (
        f"{DEFAULT_BUDGET_FRACTION:.0%} of {_gb(ram)} RAM; set --memory-budget or {BUDGET_ENV}"
    )


def _gb(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e8 else f"{n / 1e6:.0f} MB"


def _leg_time_s(d_h: np.ndarray, d_v: np.ndarray, limits: Any) -> np.ndarray:
    """A lower bound on the time a drone needs for a move of d_h across and d_v up/down:
    the slower axis at full speed, with the ramps under max_accel_ms2 (trapezoid)."""
    out = np.zeros_like(d_h)
    for d, v in ((d_h, limits.max_speed_h_ms), (d_v, limits.max_speed_v_ms)):
        a = limits.max_accel_ms2
        t = np.where(d >= v * v / a, d / v + v / a, 2.0 * np.sqrt(np.maximum(d, 0.0) / a))
        out = np.maximum(out, t)
    return out


def _move_lower_bound_s(a: np.ndarray, b: np.ndarray, limits: Any) -> float:
    """A lower bound on a transition's duration from the slots ``a`` to ``b``, whatever the
    assignment: every slot of b is reached from some slot of a, every drone of a leaves it."""
    from scipy.spatial import cKDTree

    scale = np.array(
        [1 / limits.max_speed_h_ms, 1 / limits.max_speed_h_ms, 1 / limits.max_speed_v_ms]
    )
    best = 0.0
    for src, dst in ((a, b), (b, a)):
        _, idx = cKDTree(src * scale).query(dst * scale)
        delta = dst - src[idx]
        d_h = np.hypot(delta[:, 0], delta[:, 1])
        # the scaled nearest neighbour is within sqrt(2) of the time-nearest one
        t = _leg_time_s(d_h, np.abs(delta[:, 2]), limits) / math.sqrt(2.0)
        best = max(best, float(t.max()) if len(t) else 0.0)
    return best


def duration_lower_bound_s(show: Any, formations: list[np.ndarray]) -> float:
    """The show lasts at least this long: takeoff from the launch grid, every display's move
    and hold, landing, each move at the limits' speeds whatever the assignment."""
    from .choreograph import launch_grid

    grid = launch_grid(show.launch, show.launch.rows * show.launch.cols)
    stops = [grid, *formations, grid]
    total = sum(float(d.hold_s) for d in show.displays)
    for a, b in zip(stops[:-1], stops[1:], strict=True):
        total += _move_lower_bound_s(a, b, show.limits)
    return total


def check_work(show: Any, drones: int, duration_s: float, *, exact: bool = False) -> None:
    """Refuse a plan of ``drones`` x (``duration_s`` / sample_s) keyframes over the memory
    budget, or a show longer than the batteries fly (``report.flight_time_s``, unless
    ``--force`` overrode it: ``show`` carries no such flag, the caller checks that)."""
    budget, source = memory_budget()
    step = float(show.choreography.sample_s)
    keyframes = int(duration_s / step) + 2
    need = BASE_BYTES + drones * keyframes * BYTES_PER_DRONE_KEYFRAME
    if need > budget:
        fit_step = drones * duration_s * BYTES_PER_DRONE_KEYFRAME / max(budget - BASE_BYTES, 1)
        about = "" if exact else "at least "
        raise WorkBoundError(
            f"the plan needs {about}{_gb(need)} ({drones} drones x {keyframes} keyframes: "
            f"a {duration_s:.0f} s show at choreography.sample_s {step:g} s), over the memory "
            f"budget of {_gb(budget)} ({source}); raise choreography.sample_s to "
            f"{_nice_up(fit_step)} s or more, or fly fewer drones (fleet.count)"
        )


def _nice_up(x: float) -> str:
    for v in (0.01, 0.02, 0.05, 0.1, 0.2, 0.25, 0.5, 1.0, 2.0, 5.0, 10.0):
        if v >= x:
            return f"{v:g}"
    return f"{x:.3g}"


def check_config_work(show: Any) -> None:
    """Before anything is decoded: the images' pixels (from their headers) and the keyframes
    of the least the show can last (climb to the lowest display and back, the holds) for the
    drones show.yaml names (1 for fleet.count auto: the formations decide, checked after)."""
    from .formation import IMAGE_BYTES_PER_PIXEL, _where, check_image_size

    budget, source = memory_budget()
    pixels = []
    for i, d in enumerate(show.displays):
        if Path(d.image).is_file():
            pixels.append(check_image_size(Path(d.image), _where(show, i)))
    if pixels:
        need = BASE_BYTES + max(pixels) * IMAGE_BYTES_PER_PIXEL + sum(pixels) * 8
        if need > budget:
            raise WorkBoundError(
                f"the pictures need about {_gb(need)} to find their edges "
                f"({max(pixels) / 1e6:.1f} Mpx the largest, {sum(pixels) / 1e6:.1f} Mpx in all), "
                f"over the memory budget of {_gb(budget)} ({source}); scale the images in "
                "displays[].image down"
            )
    drones = show.fleet.count or 1
    low = min(float(d.base_altitude_m) for d in show.displays)
    climb = float(_leg_time_s(np.array([0.0]), np.array([low]), show.limits)[0])
    least = 2.0 * climb + sum(float(d.hold_s) for d in show.displays)
    check_work(show, drones, least)


def check_battery(show: Any, duration_s: float, *, force: bool, lower_bound: bool) -> str | None:
    """Refuse a show longer than report.flight_time_s unless ``force``; with ``force`` return
    the line to print (the memo says "do not hold"). None when the batteries last."""
    flight = float(show.report.flight_time_s)
    if duration_s <= flight:
        return None
    what = (
        f"the show lasts {'at least ' if lower_bound else ''}{duration_s:.0f} s, longer than "
        f"the batteries' report.flight_time_s of {flight:.0f} s"
    )
    if force:
        return f"{what}: built anyway (--force); the memo says do not hold"
    raise WorkBoundError(
        f"{what}; shorten the holds (displays[].hold_s), raise limits.max_speed_*, or set "
        "report.flight_time_s to what the packs fly (--force builds it anyway, marked do not hold)"
    )


#: What a PX4 build says: its missions are timed on ArduCopter's model.
PX4_NOTE = (
    "PX4 missions are timed on ArduCopter's model; their timing is unverified against PX4's "
    "own controller"
)


@dataclass(frozen=True)
class BuiltShow:
    """Every stage's result for one show, formation to the missions as the autopilots fly them.

    ``planned_check`` validates the choreography, ``flown_check`` the trajectories the
    nominal autopilot flies from the missions alone (``flown``); ``spread`` holds the missions
    flown by every autopilot of the parameter spread and ``spread_failures`` one line per
    corner that breaks the show; ``wind`` the wind sensitivity when it was asked for; ``notes``
    the lines the build says (the battery override, PX4's unverified timing); ``timings`` the
    wall seconds of each stage ``build_show`` ran (report.json quotes them)."""

    displays: tuple[DisplayFormation, ...]
    choreography: Choreography
    planned_check: ValidationResult
    missions: tuple[DroneMission, ...]
    flown: Trajectories
    flown_check: ValidationResult
    spread: tuple[CornerResult, ...]
    spread_failures: tuple[str, ...]
    wind: Mapping[str, Any] | None = None
    notes: tuple[str, ...] = ()
    timings: Mapping[str, float] = field(default_factory=dict, compare=False)

    @property
    def ok(self) -> bool:
        """Every check holds: as planned, as flown, at every corner of the spread."""
        return self.planned_check.ok and self.flown_check.ok and not self.spread_failures


def build_show(
    show: Show,
    progress: Progress | None = None,
    *,
    force: bool = False,
    refuse_unsafe: bool = False,
    wind: bool = True,
    wind_runs: int | None = None,
) -> BuiltShow:
    """Run the pure stages in order: formations, choreography, validation, missions, the
    missions flown by the nominal autopilot and by the parameter spread, the wind sensitivity.

    The work is bounded before each costly stage: the images' pixels and the least keyframes
    before the formations, the drones x keyframes the formations imply before the
    choreography (``check_work``), and the battery (``check_battery``).

    Parameters
    ----------
    show : Show
        The validated show.yaml (``config.load_show``).
    progress : Progress or None
        Hears each stage ("formations", "choreography", "validation", "missions",
        ``SPREAD_STAGE``: the parameter spread and the wind sensitivity side by side in the
        workers, or "parameter spread" without the wind) start and end; None: nobody listens.
    force : bool
        Build a show that outlasts the batteries (its line goes into ``notes``) and, with
        ``refuse_unsafe``, one that fails validation.
    refuse_unsafe : bool
        Raise UnsafeShowError as soon as the plan, the missions as flown or a corner of the
        parameter spread break a limit (unless ``force``); the later stages then do not run.
    wind : bool
        Run the wind sensitivity (``wind.wind_sensitivity``); ``BuiltShow.wind`` is None
        without it. It runs even when a corner of the spread refuses the show (it shares
        the spread's workers).
    wind_runs : int or None
        Wind replays (None: show.yaml's ``wind.runs``).

    Returns
    -------
    BuiltShow
        ``displays``: one DisplayFormation a display, ``formation.positions`` (N, 3) float64
        show-frame ENU metres. ``choreography.trajectories``: ``t`` (K,) float64 s from
        liftoff, ``positions`` (N, K, 3) float64 ENU metres, ``colors`` (N, K, 3) uint8.
        ``missions``: N DroneMission in drone order, ``waypoints`` (M, 3) ENU metres at
        ``waypoints_t`` (M,) s. ``flown``: the missions flown by the nominal autopilot model
        on the same ``t`` (K,). Then the validation of both, the spread, the wind, the
        notes and each stage's seconds (``timings``).

    Raises
    ------
    WorkBoundError
        Over the memory budget, or longer than the batteries without ``force``.
    UnsafeShowError
        With ``refuse_unsafe``, a broken limit without ``force``.
    """
    from . import choreograph, formation, mission, validate
    from .parallel import run_jobs
    from .wind import wind_job

    notes: list[str] = []
    timings: dict[str, float] = {}
    check_config_work(show)
    with timed_stage("formations", progress, timings):
        displays = tuple(formation.build_displays(show))
    least = duration_lower_bound_s(show, [np.asarray(d.formation.positions) for d in displays])
    check_work(show, len(displays[0].formation.positions), least)
    said = check_battery(show, least, force=force, lower_bound=True)
    if said:
        notes.append(said)
    with timed_stage("choreography", progress, timings):
        choreo = choreograph.choreograph(show, displays)
    duration = float(choreo.trajectories.t[-1])
    said = check_battery(show, duration, force=force, lower_bound=False)
    if said:  # the show's own length replaces the lower bound's line
        notes = [n for n in notes if not n.startswith("the show lasts")] + [said]
    with timed_stage("validation", progress, timings):
        planned = validate.validate(choreo.trajectories, show.limits)
    refuse = refuse_unsafe and not force
    if refuse and not planned.ok:
        raise UnsafeShowError(
            validate.describe(planned) + "; missions not written (--force to override)"
        )
    with timed_stage("missions", progress, timings):
        missions = tuple(mission.build_missions(show, choreo))
        flown, flights = mission.fly_nominal(show, missions, choreo)
        flown_check = validate.validate(flown, show.limits)
    # the wind replay needs only the plan: it runs in the workers beside the spread's
    # corners, the longest piece first (one stage, both cores busy to its end)
    jobs = [mission.spread_job(show, choreo, missions, flights)]
    if wind:
        jobs.insert(0, wind_job(show, choreo, runs=wind_runs))
    with timed_stage(SPREAD_STAGE if wind else "parameter spread", progress, timings):
        *wind_results, spread = run_jobs(jobs)
    failures = tuple(validate.spread_failures(show, spread))
    if refuse and not flown_check.ok:
        raise UnsafeShowError(
            "the missions as the autopilot flies them: "
            + validate.describe(flown_check)
            + "; missions not written (--force to override)"
        )
    if refuse and failures:
        raise UnsafeShowError(
            failures[0] + f" ({len(failures)} corners of the parameter spread fail); "
            "missions not written (--force to override)"
        )
    if show.mission.dialect == "px4":
        notes.append(PX4_NOTE)
    wind_result = wind_results[0] if wind_results else None
    return BuiltShow(
        displays=displays,
        choreography=choreo,
        planned_check=planned,
        missions=missions,
        flown=flown,
        flown_check=flown_check,
        spread=spread,
        spread_failures=failures,
        wind=wind_result,
        notes=tuple(notes),
        timings=timings,
    )


def summary_of(show: Show, built: BuiltShow) -> dict:
    """report.json as a dict (``report.summarize``, quoting ``built.timings``) with the
    show's rehearsal tolerances (``rehearsal``, what a rehearsal of the built folder judges
    by). Needs ``built.wind``."""
    from .report import summarize
    from .report.summary import rehearsal_settings

    if built.wind is None:
        raise ValueError("summary_of: the show was built without its wind sensitivity")
    summary = summarize(
        show,
        displays=built.displays,
        choreo=built.choreography,
        check_planned=built.planned_check,
        check_flown=built.flown_check,
        missions=built.missions,
        wind=built.wind,
        stage_timings=built.timings,
        spread=built.spread,
    )
    summary["rehearsal"] = rehearsal_settings(show)
    return summary


def write_show(
    stage: Path,
    show: Show,
    built: BuiltShow,
    progress: Progress | None = None,
    *,
    report: bool = True,
) -> dict:
    """Write a built show into ``stage``: the formations, the mission set (``.waypoints``,
    ``.plan``, fence, parameter sheet, manifest), report.json and, when ``report`` and
    show.yaml's ``report.enabled``, the figures, animation and memo into ``stage/report``.

    Parameters
    ----------
    stage : Path
        The folder to write into, usually ``fsio.staged_folder(show.output)``'s.
    show : Show
        The show ``built`` was built from.
    built : BuiltShow
        ``build_show``'s result, with its wind sensitivity; report.json quotes its
        ``timings``.
    progress : Progress or None
        Hears the stages "export" and "report" start and end.
    report : bool
        Write the figures, animation and memo too (``--no-report`` turns it off); the
        "report" stage is timed either way.

    Returns
    -------
    dict
        report.json's content (``summary_of``), as written.
    """
    from .files import write_mission_set
    from .formation import write_formations
    from .fsio import atomic_write_json
    from .report import write_report

    with timed_stage("export", progress):
        write_formations(stage, list(built.displays))
        write_mission_set(stage, show, built.missions)
        summary = summary_of(show, built)
        atomic_write_json(stage / "report.json", summary)
    with timed_stage("report", progress):
        if report and show.report.enabled:
            write_report(stage / "report", show, built.displays, built.choreography, summary)
    return summary


def publish_show(
    show: Show,
    built: BuiltShow,
    progress: Progress | None = None,
    *,
    report: bool = True,
    on_kept: Callable[[str], None] | None = None,
) -> dict:
    """``write_show`` into a staging folder beside ``show.output`` that replaces it whole
    (``fsio.staged_folder``); ``on_kept`` hears what is left on disk should the process be
    stopped from then on. Returns report.json's content."""
    from .fsio import staged_folder

    kept = on_kept or (lambda text: None)
    kept(f"the staging folder was removed; {show.output} is as it was")
    with staged_folder(show.output) as stage:
        summary = write_show(stage, show, built, progress, report=report)
    kept(f"{show.output} was published whole")
    return summary


def load_checked_show(
    path: Path | str,
    *,
    allow_past_start: bool = False,
    drones: int | None = None,
    check_output: bool = True,
    now: dt.datetime | None = None,
) -> tuple[Show, str | None]:
    """show.yaml loaded, its start time checked against ``now`` (default: the clock) and, with
    ``check_output``, its output folder checked before any work. Returns the show and the
    replay line to say (``allow_past_start`` and a start that has passed), else None."""
    from .config import check_start_time, load_show
    from .fsio import check_show_folder

    show = load_show(path)
    said = check_start_time(
        show, now or dt.datetime.now(dt.UTC), allow_past=allow_past_start, drones=drones
    )
    if check_output:
        check_show_folder(show.output)
    return show, said


def __getattr__(name: str) -> Any:
    """``spread_failures`` and ``DISPLAY_LATE_MAX_S`` live in ``showgen.validate`` (below
    both this module and the report); the old names here still reach them."""
    if name in ("spread_failures", "DISPLAY_LATE_MAX_S"):
        from . import validate

        return getattr(validate, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
