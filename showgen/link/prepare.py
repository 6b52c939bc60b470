"""What ``showgen upload`` checks before anything is sent, as plain calls.

``prepare_upload``: the manifest is read, every file's SHA-256 checked, every mission file
parsed and its drone identity matched, fleet.yaml read and every selected drone's (network,
sysid) found in it; ``dry_run_text`` says what would be sent. The command itself (its
arguments, output and exit codes) is ``showgen.cli.upload``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ShowgenError
from .fleet_file import FleetFile, read_fleet_file
from .upload import DroneJob


@dataclass(frozen=True)
class PreparedUpload:
    """An upload checked and ready to send (``prepare_upload``): one job a drone, fleet.yaml."""

    folder: Path
    show: str
    jobs: tuple[DroneJob, ...]
    fleet: FleetFile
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


def id_ranges(ids: list[int]) -> str:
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
) -> PreparedUpload:
    """Check the mission set and the fleet; ShowgenError names the first problem.

    ``params_mode`` "set" / "check" needs the manifest's parameter sheet (params.parm)."""
    from ..files import read_fence, read_manifest, read_mission_file, verify_files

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
    fleet = read_fleet_file(fleet_path)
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
        from ..files import read_param_sheet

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
    return PreparedUpload(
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
    from ..files import read_plan

    return read_plan(folder / entry.files["plan"]).identity


def dry_run_text(prepared: PreparedUpload, signed: bool) -> str:
    """What ``showgen upload --dry-run`` says: what was checked, what each network would be
    sent (drones, sysids, mission and fence items, signing), and one line a drone."""
    lines = [
        f"dry run: {len(prepared.jobs)} drones of {prepared.show!r} checked (manifest, SHA-256 "
        f"of every file, mission files, {prepared.fleet.path}); nothing sent.",
        "would send:",
    ]
    for net in prepared.fleet.networks:
        jobs = [j for j in prepared.jobs if j.network == net.network]
        if not jobs:
            continue
        items = sum(len(j.items) for j in jobs)
        lines.append(
            f"  network {net.network} via {net.connection}: {len(jobs)} drones "
            f"(sysids {jobs[0].sysid}..{jobs[-1].sysid}), {items} mission items"
            + (
                f", {prepared.fence_items} fence items each"
                if prepared.fence_items is not None
                else ""
            )
            + (", signed" if signed else "")
        )
    lines.append("")
    lines.append("drone  network  sysid  items")
    for j in prepared.jobs:
        lines.append(f"{j.drone_id:>5}  {j.network:>7}  {j.sysid:>5}  {len(j.items):>5}")
    return "\n".join(lines)


PARAMS_MODES = ("set", "check", "skip")
