"""Write a mission set: ``drone_NNNN.waypoints``, ``drone_NNNN.plan``, ``fence.plan`` and
``manifest.json`` (written last, with the SHA-256 of every file).

Every file goes through ``fsio.atomic_write_*``; the CLI writes the whole set into a staged
folder that replaces the old set in one rename, so a failed build leaves the previous set whole.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from .. import fsio
from ..config import Show
from ..errors import ShowgenError
from ..model import DroneMission, MissionItem
from ..parallel import fork_map, split, workers
from . import geodesy
from .manifest import (
    MANIFEST_NAME,
    MANIFEST_VERSION,
    DroneEntry,
    FenceEntry,
    GeoPoint,
    Manifest,
    format_manifest,
    network_of,
    networks_of,
)
from .mavcmd import MAV_FRAME_GLOBAL
from .qgcplan import FencePolygon, fence_items, format_plan, format_plans_of, plan_to_dict
from .wpl import ItemTexts, MissionIdentity

FENCE_FILE = "fence.plan"
#: Missions formatted at a time (their texts are held in memory until written).
WRITE_CHUNK = 256
#: From this many missions the files are written by forked workers (showgen.parallel).
PARALLEL_MIN_MISSIONS = 2000


#: Folders of a staged write in progress -> an open descriptor of the folder.
_STAGED: dict[Path, int] = {}


def atomic_write_text(path: Path, text: str) -> None:
    """``fsio.atomic_write_text``; but inside a staging folder (which replaces the previous
    mission set in one rename, so a failed build leaves no trace), each file is written in
    place, without a temporary file and a rename of its own: 2 x N files are the bulk of a
    large fleet's export."""
    path = Path(path)
    fd = _STAGED.get(path.parent)
    if fd is None:
        fsio.atomic_write_text(path, text)
        return
    data = text.encode("utf-8")
    f = os.open(path.name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o644, dir_fd=fd)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(f, view) :]
        os.fchmod(f, 0o644)  # readable by the crew whatever the umask, as fsio writes
    finally:
        os.close(f)


def drone_file_stem(drone_id: int) -> str:
    return f"drone_{drone_id:04d}"


def launch_point(show: Show, mission: DroneMission) -> GeoPoint:
    """The drone's launch slot in WGS84, int32 × 1e7 exact (ArduPilot: its home item)."""
    if (
        show.mission.dialect == "ardupilot"
        and mission.items
        and mission.items[0].frame == MAV_FRAME_GLOBAL
    ):
        h = mission.items[0]
        return GeoPoint(h.x / 1e7, h.y / 1e7, float(h.z))
    lat, lon, alt = geodesy.enu_to_geodetic(show.site, mission.waypoints[:1])
    return GeoPoint(
        int(geodesy.to_e7(lat)[0]) / 1e7,
        int(geodesy.to_e7(lon)[0]) / 1e7,
        geodesy.f32(float(alt[0])),
    )


def launch_points(show: Show, missions: tuple[DroneMission, ...]) -> list[GeoPoint]:
    """``launch_point`` of every mission; the WGS84 conversions in one pymap3d call."""
    out: list[GeoPoint | None] = [None] * len(missions)
    need = []
    for i, m in enumerate(missions):
        if show.mission.dialect == "ardupilot" and m.items and m.items[0].frame == MAV_FRAME_GLOBAL:
            h = m.items[0]
            out[i] = GeoPoint(h.x / 1e7, h.y / 1e7, float(h.z))
        else:
            need.append(i)
    if need:
        enu = np.array([missions[i].waypoints[0] for i in need], dtype=np.float64)
        lat, lon, alt = geodesy.enu_to_geodetic(show.site, enu)
        la, lo = geodesy.to_e7(lat), geodesy.to_e7(lon)
        for j, i in enumerate(need):
            out[i] = GeoPoint(int(la[j]) / 1e7, int(lo[j]) / 1e7, geodesy.f32(float(alt[j])))
    return out  # type: ignore[return-value]


def fence_polygons(show: Show) -> tuple[FencePolygon, ...]:
    """The show's geofence polygon in WGS84 (lat, lon), int32 × 1e7 exact."""
    poly = np.array(show.limits.geofence.polygon_en_m, dtype=float)
    enu = np.column_stack([poly, np.zeros(len(poly))])
    lat, lon, _ = geodesy.enu_to_geodetic(show.site, enu)
    la, lo = geodesy.to_e7(lat), geodesy.to_e7(lon)
    return (
        FencePolygon(
            True, tuple((int(a) / 1e7, int(b) / 1e7) for a, b in zip(la, lo, strict=True))
        ),
    )


def _check(show: Show, missions: tuple[DroneMission, ...]) -> None:
    if not missions:
        raise ShowgenError("no missions to write; the show has no drones")
    per_net = show.fleet.drones_per_network
    for i, m in enumerate(missions):
        if m.drone_id != i + 1:
            raise ShowgenError(
                f"mission {i} belongs to drone {m.drone_id}, expected drone {i + 1}: "
                "missions must be in drone order 1..N"
            )
        if (m.network, m.sysid) != network_of(m.drone_id, per_net):
            raise ShowgenError(
                f"drone {m.drone_id}: network {m.network}, sysid {m.sysid} do not follow "
                f"fleet.drones_per_network = {per_net}"
            )
        if not m.items:
            raise ShowgenError(f"drone {m.drone_id}: mission has no items")
        if len(m.items) > show.mission.capacity_items:
            raise ShowgenError(
                f"drone {m.drone_id}: {len(m.items)} mission items exceed "
                f"mission.capacity_items = {show.mission.capacity_items}"
            )


def write_mission_set(folder: Path, show: Show, missions: tuple[DroneMission, ...]) -> None:
    """Write every drone's ``.waypoints`` and ``.plan``, ``fence.plan``, then ``manifest.json``."""
    folder = Path(folder)
    if fsio._in_stage(folder.absolute() / MANIFEST_NAME) and folder not in _STAGED:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
        _STAGED[folder] = fd
        try:
            _write_mission_set(folder, show, missions)
        finally:
            del _STAGED[folder]
            os.close(fd)
        return
    _write_mission_set(folder, show, missions)


def _write_mission_set(folder: Path, show: Show, missions: tuple[DroneMission, ...]) -> None:
    missions = tuple(missions)
    _check(show, missions)
    dialect = show.mission.dialect
    speed = show.limits.max_speed_h_ms
    polygons = fence_polygons(show)
    origin = GeoPoint(show.site.lat_deg, show.site.lon_deg, show.site.alt_amsl_m)

    fence_text = format_plan(
        plan_to_dict(
            (),
            dialect=dialect,
            home=origin,
            cruise_speed_ms=speed,
            hover_speed_ms=speed,
            fence_polygons=polygons,
        )
    )
    atomic_write_text(folder / FENCE_FILE, fence_text)
    fence = FenceEntry(
        FENCE_FILE, len(fence_items(polygons)), hashlib.sha256(fence_text.encode()).hexdigest()
    )

    launches = launch_points(show, missions)
    payload = (folder, show, missions, launches, polygons)
    parts = 1 if len(missions) < PARALLEL_MIN_MISSIONS else workers()
    drones = [
        e for part in fork_map(_write_drones, payload, split(len(missions), parts)) for e in part
    ]
    # the parameter sheet: every ArduCopter parameter the timing model assumes
    from ..autopilot.params import to_sheet
    from ..moves import copter_params
    from .manifest import ParamsEntry
    from .paramsheet import PARAM_SHEET_NAME, format_param_sheet

    sheet_text = format_param_sheet(to_sheet(copter_params(show)))
    atomic_write_text(folder / PARAM_SHEET_NAME, sheet_text)
    params = ParamsEntry(PARAM_SHEET_NAME, hashlib.sha256(sheet_text.encode()).hexdigest())
    manifest = Manifest(
        version=MANIFEST_VERSION,
        show=show.name,
        start_utc=show.timing.start_utc,
        dialect=dialect,
        drones_per_network=show.fleet.drones_per_network,
        origin=origin,
        networks=networks_of(len(missions), show.fleet.drones_per_network),
        drones=tuple(drones),
        fence=fence,
        params=params,
    )
    atomic_write_text(folder / MANIFEST_NAME, format_manifest(manifest))


def _write_drones(payload: tuple, rng: tuple[int, int]) -> list[DroneEntry]:
    """Write the files of missions rng[0]..rng[1]-1; their manifest entries."""
    folder, show, missions, launches, polygons = payload
    dialect = show.mission.dialect
    speed = show.limits.max_speed_h_ms
    drones = []
    for c0 in range(rng[0], rng[1], WRITE_CHUNK):
        c1 = min(c0 + WRITE_CHUNK, rng[1])
        chunk = missions[c0:c1]
        homes = launches[c0:c1]
        item_texts = ItemTexts.of([m.items for m in chunk])
        # each file names its drone: the uploader checks it against the manifest entry
        identities = [MissionIdentity(m.drone_id, m.network, m.sysid) for m in chunk]
        wpl_texts = item_texts.waypoints(identities)
        plan_texts = format_plans_of(
            item_texts,
            homes,
            dialect=dialect,
            cruise_speed_ms=speed,
            hover_speed_ms=speed,
            fence_polygons=polygons,
            identities=identities,
        )
        for m, launch, wpl_text, plan_text in zip(chunk, homes, wpl_texts, plan_texts, strict=True):
            stem = drone_file_stem(m.drone_id)
            texts = {f"{stem}.waypoints": wpl_text, f"{stem}.plan": plan_text}
            sha = {}
            for name, text in texts.items():
                data = text.encode("utf-8")
                atomic_write_text(folder / name, text)
                sha[name] = hashlib.sha256(data).hexdigest()
            drones.append(
                DroneEntry(
                    id=m.drone_id,
                    network=m.network,
                    sysid=m.sysid,
                    launch=launch,
                    files={"waypoints": f"{stem}.waypoints", "plan": f"{stem}.plan"},
                    items=len(m.items),
                    sha256=sha,
                )
            )
    return drones


def read_fence(folder: Path, manifest: Manifest) -> tuple[MissionItem, ...]:
    """The mission set's geofence as MAV_MISSION_TYPE_FENCE items (empty if it has none).

    Call ``verify_files`` first: this reads the file the manifest names, unchecked.
    """
    from .qgcplan import read_plan

    if manifest.fence is None:
        return ()
    plan = read_plan(Path(folder) / manifest.fence.file)
    items = fence_items(plan.fence_polygons, plan.fence_circles)
    if len(items) != manifest.fence.items:
        raise ShowgenError(
            f"{Path(folder) / manifest.fence.file}: {len(items)} fence items, the manifest "
            f"says {manifest.fence.items}; rebuild the mission set"
        )
    return items
