"""The built show a rehearsal flies (``RehearsedShow``): its mission folder, what the flight is
compared with (a show.yaml built first: its choreography; a built folder: its missions flown
by the autopilot model) and the tolerances it is judged by (``load_rehearsed_show``)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config import Site
from ..errors import ShowgenError
from ..model import Segment, Trajectories
from .options import RehearsalOptions


@dataclass
class RehearsedShow:
    """The built mission folder a rehearsal flies, what the flight is compared with, and the
    limits it is judged by (report.json's ``rehearsal``)."""

    folder: Path
    trajectories: Trajectories
    source: str  # "choreography" | "missions (reconstructed)"
    max_deviation_m: float
    arrival_tolerance_m: float
    min_separation_m: float
    wind_ms2: float
    notes: list[str] = field(default_factory=list)
    # the mission files flown by the builder's autopilot model, when the plan is the
    # choreography: tells a fake vehicle straying from its mission from a mission straying
    # from the plan
    model: Trajectories | None = None


def _from_show(path: Path, opts: RehearsalOptions) -> RehearsedShow:
    """Build the show as ``showgen build --no-report`` does, once, and take its choreography."""
    from ..files import read_manifest
    from ..fsio import LAST_PUBLISH
    from ..pipeline import build_show, load_checked_show, publish_show
    from ..report import one_line, read_report

    tell = opts.listener
    show, said = load_checked_show(path, allow_past_start=opts.allow_past_start)
    if said and tell is not None:
        tell.say(f"showgen rehearse: {said}")
    progress = None if opts.quiet else tell
    built = build_show(show, progress, refuse_unsafe=True)
    if tell is not None:
        for line in built.notes:
            tell.say(f"showgen build: {line}")
    summary = publish_show(show, built, progress, report=False, on_kept=opts.on_kept)
    if tell is not None:
        if LAST_PUBLISH["method"] != "exchange":
            tell.say(f"showgen build: {LAST_PUBLISH['method']}")
        tell.result(one_line(summary, show.output))
    if opts.on_kept is not None:
        opts.on_kept(
            f"{show.output} (built for this rehearsal) was kept; the fake fleet was ended and "
            "its temp folder removed"
        )
    # the limits as the folder's report.json holds them, read as a rehearsal of the folder
    # reads them
    report = read_report(show.output / "report.json")
    traj = built.choreography.trajectories
    model = Trajectories(
        t=traj.t,
        positions=fly_mission_files(show.output, read_manifest(show.output), show.site, traj.t),
        colors=traj.colors,
        segments=traj.segments,
    )
    return RehearsedShow(
        folder=show.output,
        trajectories=traj,
        model=model,
        source="choreography",
        max_deviation_m=report.rehearsal.max_deviation_m,
        arrival_tolerance_m=report.rehearsal.arrival_tolerance_m,
        min_separation_m=report.rehearsal.min_separation_m,
        wind_ms2=report.wind_max_force_ms2,
    )


def _from_folder(folder: Path) -> RehearsedShow:
    """The plan rebuilt from the mission files (the autopilot model flying each mission with
    the folder's params.parm), its time line, limits and tolerances from report.json."""
    from ..files import read_manifest, verify_files
    from ..report import read_report

    manifest = read_manifest(folder)
    verify_files(folder, manifest)
    report = read_report(folder / "report.json")
    step = report.sample_s
    t_end = max(s.t_end_s for s in report.segments)
    t = np.arange(0.0, t_end + step / 2, step)
    if t[-1] < t_end:
        t = np.append(t, t_end)
    positions = fly_mission_files(folder, manifest, report.site, t)
    segs = tuple(
        Segment(
            s.name,
            s.kind,
            s.t_start_s,
            s.t_end_s,
            int(np.argmin(np.abs(t - s.t_start_s))),
            int(np.argmin(np.abs(t - s.t_end_s))),
        )
        for s in report.segments
    )
    traj = Trajectories(
        t=t,
        positions=positions,
        colors=np.zeros((len(manifest.drones), len(t), 3), dtype=np.uint8),
        segments=segs,
    )
    return RehearsedShow(
        folder=folder,
        trajectories=traj,
        source="missions (reconstructed with the autopilot model)",
        max_deviation_m=report.rehearsal.max_deviation_m,
        arrival_tolerance_m=report.rehearsal.arrival_tolerance_m,
        min_separation_m=report.rehearsal.min_separation_m,
        wind_ms2=report.wind_max_force_ms2,
    )


def fly_mission_files(folder: Path, manifest: Any, site: Site, t: np.ndarray) -> np.ndarray:
    """(N, K, 3) show-frame metres at the times ``t`` (K,) s: every drone's mission file flown
    by the one ArduCopter model (``showgen.autopilot``, nominal autopilot), each from its
    launch slot; ``site`` the show frame's origin and heading."""
    from ..files import geodesy, read_waypoints
    from ..flight import fly_items

    items, homes = [], []
    for i, d in enumerate(manifest.drones):
        if d.id != i + 1:
            raise ShowgenError(f"{folder}: manifest drones are not numbered 1..N; rebuild")
        items.append(read_waypoints(folder / d.files["waypoints"]))
        homes.append((d.launch.lat_deg, d.launch.lon_deg, d.launch.alt_amsl_m))
    h = np.asarray(homes, dtype=np.float64).reshape(-1, 3)
    enu = geodesy.geodetic_to_enu(site, h[:, 0], h[:, 1], h[:, 2])
    return fly_items(site, manifest.start_utc, items, enu, t, _folder_params(folder, manifest))


def _folder_params(folder: Path, manifest: Any) -> Any:
    """The parameters the drones fly with: the folder's params.parm (ArduCopter's defaults
    where a parameter is not on it, or for a folder built before the sheet existed)."""
    from ..autopilot.params import from_sheet
    from ..files import read_param_sheet

    if manifest.params is None:
        return from_sheet({})
    return from_sheet(read_param_sheet(folder / manifest.params.file))


def load_rehearsed_show(target: str | Path, opts: RehearsalOptions | None = None) -> RehearsedShow:
    """The show a rehearsal of ``target`` flies: a show.yaml built first (compared with its
    choreography), or a built folder (compared with its missions flown by the autopilot
    model); the tolerances from the folder's report.json either way."""
    path = Path(target)
    if path.is_dir():
        return _from_folder(path)
    if path.suffix in (".yaml", ".yml") or path.is_file():
        return _from_show(path, opts or RehearsalOptions())
    raise ShowgenError(
        f"{path}: no such show.yaml or mission folder; give a show.yaml or missions/<show>"
    )
