"""``showgen upload``: check everything, then upload and verify, then report.

Before anything is sent: the manifest is read, every file's SHA-256 checked, every mission
file parsed, fleet.yaml read and every selected drone's (network, sysid) found in it.
"""

from __future__ import annotations

import argparse
import asyncio
import datetime as dt
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ShowgenError
from ..fsio import atomic_write_json
from .fleet import FleetConfig, read_fleet
from .progress import UploadProgress, format_table, report_dict, summary_line
from .upload import DroneJob, DroneResult, UploadTimings, upload_jobs_async
from .wire import read_signing_key

EXIT_OK = 0
EXIT_FAILED = 1


@dataclass(frozen=True)
class UploadPlan:
    """Everything checked and ready to send."""

    folder: Path
    show: str
    jobs: tuple[DroneJob, ...]
    fleet: FleetConfig
    fence_items: int | None


def parse_only(text: str | None) -> list[int] | None:
    """'3,17,20-25' -> [3, 17, 20, 21, ..., 25]; None for no selection."""
    if text is None:
        return None
    ids: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise ShowgenError(
                f"--only {text!r}: {part!r} is not a drone id or range; write e.g. --only 3,17,20-25"
            ) from None
        if a < 1 or b < a:
            raise ShowgenError(f"--only {text!r}: {part!r} is not a range of drone ids 1 or more")
        ids.extend(range(a, b + 1))
    if not ids:
        raise ShowgenError(f"--only {text!r} names no drone; write e.g. --only 3,17")
    return sorted(set(ids))


def _id_ranges(ids: list[int]) -> str:
    """[1, 2, 3, 7] -> '1-3,7' (what --only reads)."""
    parts: list[str] = []
    for i in sorted(ids):
        if parts and "-" in parts[-1] and int(parts[-1].split("-")[1]) == i - 1:
            parts[-1] = f"{parts[-1].split('-')[0]}-{i}"
        elif parts and "-" not in parts[-1] and int(parts[-1]) == i - 1:
            parts[-1] = f"{parts[-1]}-{i}"
        else:
            parts.append(str(i))
    return ",".join(parts)


def home_tolerance_m(manifest: Any) -> float:
    """How far an ArduPilot vehicle's home may lie from its launch slot and still count as
    that slot: half the closest spacing of two launch slots, within 0.5..5 m."""
    import numpy as np
    import pymap3d
    from scipy.spatial import cKDTree

    o = manifest.origin
    lat = np.array([d.launch.lat_deg for d in manifest.drones])
    lon = np.array([d.launch.lon_deg for d in manifest.drones])
    alt = np.array([d.launch.alt_amsl_m for d in manifest.drones])
    if len(lat) < 2:
        return 5.0
    e, n, _u = pymap3d.geodetic2enu(lat, lon, alt, o.lat_deg, o.lon_deg, o.alt_amsl_m)
    dist, _ = cKDTree(np.column_stack([e, n])).query(np.column_stack([e, n]), k=2)
    return float(np.clip(0.5 * dist[:, 1].min(), 0.5, 5.0))


def prepare_upload(
    missions: str | Path,
    fleet_path: str | Path | None,
    only: str | None = None,
    fence: bool = False,
    params_mode: str = "skip",
) -> UploadPlan:
    """Check the mission set and the fleet; ShowgenError names the first problem.

    ``params_mode`` "set" / "check" needs the manifest's parameter sheet (params.parm)."""
    from ..mission import read_fence, read_manifest, verify_files
    from ..mission.wpl import read_mission_file

    folder = Path(missions)
    if not folder.is_dir():
        raise ShowgenError(f"{folder}: not a folder; give the mission set, missions/<show>")
    manifest = read_manifest(folder)
    verify_files(folder, manifest)
    if fleet_path is None:
        raise ShowgenError(
            "--fleet FILE is needed: fleet.yaml says how to reach each network "
            "(`python -m sitl --manifest ... --fleet-out FILE` writes one for the fake fleet)"
        )
    fleet = read_fleet(fleet_path)
    selected = parse_only(only)
    entries = manifest.drones if selected is None else tuple(manifest.drone(i) for i in selected)
    unreachable = []
    for d in entries:
        net = fleet.network(d.network)
        if net is None or d.sysid not in net.sysids:
            unreachable.append(d)
    if unreachable:
        first = ", ".join(
            f"drone {d.id} (network {d.network}, sysid {d.sysid})" for d in unreachable[:5]
        )
        more = f" and {len(unreachable) - 5} more" if len(unreachable) > 5 else ""
        raise ShowgenError(
            f"{fleet.path}: no way to reach {first}{more}; add the network and sysid to the "
            "fleet file, or leave those drones out with --only"
        )
    fence_items = None
    if fence:
        if manifest.fence is None:
            raise ShowgenError(
                f"{folder}: --fence given but the mission set has no geofence; "
                "set one in show.yaml and rebuild, or drop --fence"
            )
        fence_items = read_fence(folder, manifest)
    home_tol = home_tolerance_m(manifest) if manifest.dialect == "ardupilot" else None
    params: tuple[tuple[str, float], ...] = ()
    if params_mode not in PARAMS_MODES:
        raise ShowgenError(f"--params {params_mode!r}: use one of {', '.join(PARAMS_MODES)}")
    if params_mode != "skip":
        from ..mission.paramsheet import read_param_sheet

        entry = getattr(manifest, "params", None)
        if entry is None:
            raise ShowgenError(
                f"{folder}: the mission set has no parameter sheet (params.parm; built by an "
                "older showgen): rebuild it, or upload with --params skip"
            )
        params = tuple(sorted(read_param_sheet(folder / entry.file).items()))
    jobs = []
    wrong: list[str] = []
    for d in entries:
        path = folder / d.files["waypoints"]
        identity, items = read_mission_file(path)
        problem = identity_problem(d, d.files["waypoints"], identity)
        if problem is None and "plan" in d.files:
            problem = identity_problem(d, d.files["plan"], read_plan_identity(folder, d))
        if problem is not None:
            wrong.append(problem)
            continue
        if len(items) != d.items:
            raise ShowgenError(
                f"{path}: {len(items)} items, the manifest says {d.items}; rebuild the mission set"
            )
        jobs.append(
            DroneJob(
                d.id,
                d.network,
                d.sysid,
                items,
                fence_items,
                home_tol,
                dialect=manifest.dialect,
                params=params,
                params_mode=params_mode,
            )
        )
    if wrong:
        more = f"; and {len(wrong) - 4} more" if len(wrong) > 4 else ""
        raise ShowgenError(
            f"{folder}: mission files are not the drones' the manifest lists them for: "
            + "; ".join(wrong[:4])
            + more
            + ". Nothing was sent; rebuild or re-copy the whole mission folder"
        )
    return UploadPlan(
        folder, manifest.show, tuple(jobs), fleet, None if fence_items is None else len(fence_items)
    )


def identity_problem(entry: Any, name: str, identity: Any) -> str | None:
    """Why the file ``name`` does not belong to the manifest's ``entry`` (None if it does):
    the drone (id, network, sysid) it names must be the entry's."""
    want = f"drone {entry.id} (network {entry.network}, sysid {entry.sysid})"
    if identity is None:
        return f"{want}: {name} names no drone (written by an older showgen, or edited)"
    if (identity.drone_id, identity.network, identity.sysid) != (
        entry.id,
        entry.network,
        entry.sysid,
    ):
        return f"{want} is given {name}, which is {identity.describe()}'s"
    return None


def read_plan_identity(folder: Path, entry: Any) -> Any:
    """The drone a ``.plan`` names (its top-level ``showgen`` key), or None."""
    from ..mission.qgcplan import read_plan

    return read_plan(folder / entry.files["plan"]).identity


def _dry_run_text(plan: UploadPlan, signed: bool) -> str:
    lines = [
        f"dry run: {len(plan.jobs)} drones of {plan.show!r} checked (manifest, SHA-256 of every "
        f"file, mission files, {plan.fleet.path}); nothing sent.",
        "would send:",
    ]
    for net in plan.fleet.networks:
        jobs = [j for j in plan.jobs if j.network == net.network]
        if not jobs:
            continue
        items = sum(len(j.items) for j in jobs)
        lines.append(
            f"  network {net.network} via {net.connection}: {len(jobs)} drones "
            f"(sysids {jobs[0].sysid}..{jobs[-1].sysid}), {items} mission items"
            + (f", {plan.fence_items} fence items each" if plan.fence_items is not None else "")
            + (", signed" if signed else "")
        )
    lines.append("")
    lines.append("drone  network  sysid  items")
    for j in plan.jobs:
        lines.append(f"{j.drone_id:>5}  {j.network:>7}  {j.sysid:>5}  {len(j.items):>5}")
    return "\n".join(lines)


PARAMS_MODES = ("set", "check", "skip")


def add_upload_options(parser: argparse.ArgumentParser) -> None:
    """The options of ``showgen upload`` that showgen.cli's parser does not define yet
    (--params, --allow-unsigned); call it on the upload sub-parser."""
    parser.add_argument(
        "--params",
        choices=PARAMS_MODES,
        default="set",
        help="the parameter sheet (params.parm): set and verify it on every drone (default), "
        "only check it, or skip it",
    )
    parser.add_argument(
        "--allow-unsigned",
        action="store_true",
        help="with --signing-key: accept unsigned packets from vehicles (not recommended)",
    )


def _finite(name: str, value: float, minimum: float = 0.0) -> float:
    import math

    if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= minimum:
        raise ShowgenError(f"{name} {value} must be a finite number more than {minimum:g}")
    return float(value)


def run_upload_cli(args: argparse.Namespace) -> int:
    """``showgen upload``: 0 if every drone is verified, 1 otherwise (ShowgenError: bad input)."""
    _finite("--heartbeat-timeout", args.heartbeat_timeout)
    if args.heartbeat_timeout > 3600:
        raise ShowgenError(f"--heartbeat-timeout {args.heartbeat_timeout} s is over an hour")
    if args.concurrency < 1:
        raise ShowgenError(f"--concurrency {args.concurrency} must be at least 1")
    # ``--params`` comes from add_upload_options; a parser without it sets the sheet when
    # the mission set has one and says so when it has none
    params_mode = getattr(args, "params", None)
    if params_mode is None:
        from ..mission import read_manifest as _rm

        folder = Path(args.missions)
        has_sheet = folder.is_dir() and getattr(_rm(folder), "params", None) is not None
        params_mode = "set" if has_sheet else "skip"
        if not has_sheet:
            print(
                "showgen upload: the mission set has no parameter sheet (params.parm); "
                "the drones' parameters are not set",
                file=sys.stderr,
            )
    allow_unsigned = bool(getattr(args, "allow_unsigned", False))
    plan = prepare_upload(args.missions, args.fleet, args.only, args.fence, params_mode)
    key = read_signing_key(args.signing_key) if args.signing_key else None
    if allow_unsigned and key is None:
        raise ShowgenError("--allow-unsigned needs --signing-key (it loosens signing)")
    if allow_unsigned:
        print(
            "showgen upload: --allow-unsigned: unsigned packets from vehicles are accepted; "
            "an unsigned impostor with the fleet's sysids could answer",
            file=sys.stderr,
        )
    if args.dry_run:
        print(_dry_run_text(plan, key is not None))
        return EXIT_OK
    started = dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    progress = UploadProgress(len(plan.jobs))
    timings = UploadTimings()
    finished: dict[int, DroneResult] = {}

    def on_result(r: DroneResult) -> None:
        finished[r.drone_id] = r
        progress(r)

    try:
        results = asyncio.run(
            upload_jobs_async(
                list(plan.jobs),
                plan.fleet,
                signing_key=key,
                force_armed=args.force_armed,
                concurrency=args.concurrency,
                heartbeat_timeout_s=args.heartbeat_timeout,
                on_result=on_result,
                timings=timings,
                allow_unsigned=allow_unsigned,
            )
        )
    except KeyboardInterrupt:
        # one line, and no second one from showgen.cli: the exit code says interrupted
        progress.close()
        done = sorted(d for d, r in finished.items() if r.verified)
        rest = [j.drone_id for j in plan.jobs if j.drone_id not in done]
        print(
            f"showgen upload: interrupted after {len(done)} of {len(plan.jobs)} drones were "
            "verified; the others may hold a partial mission (ArduPilot replaces items as they "
            f"arrive). Run again (--only {_id_ranges(rest) or 'none'}) to upload and verify them.",
            file=sys.stderr,
        )
        return 130
    finally:
        progress.close()
    print(format_table(results))
    print(summary_line(results, timings.wall_s))
    if args.json_out:
        atomic_write_json(
            Path(args.json_out),
            report_dict(
                results,
                show=plan.show,
                missions=str(plan.folder),
                fleet=plan.fleet.path,
                started_utc=started,
                wall_s=timings.wall_s,
                signed=key is not None,
                fence=plan.fence_items is not None,
            ),
        )
    failed: list[DroneResult] = [r for r in results if not r.verified]
    for r in failed:
        print(
            f"showgen upload: drone {r.drone_id} (network {r.network}, sysid {r.sysid}) "
            f"not verified: {r.reason}",
            file=sys.stderr,
        )
    if failed:
        ids = _id_ranges([r.drone_id for r in failed])
        print(f"showgen upload: re-run just these with --only {ids}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK
