"""Helpers for the upload tests: hand-made missions, a hand-written mission set, free ports,
and a sitl fleet of a mission set's vehicles to upload to (``sitl_show``, ``run``, ``by_id``).

Mission sets are written with showgen.files' own writers (waypoints, plan, manifest), so the
uploader reads exactly what `showgen build` would write.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import socket
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from showgen.files import canonical
from showgen.files.manifest import (
    MANIFEST_NAME,
    MANIFEST_VERSION,
    DroneEntry,
    FenceEntry,
    GeoPoint,
    Manifest,
    manifest_to_dict,
    network_of,
    networks_of,
)
from showgen.files.qgcplan import FencePolygon, fence_items, format_plan, plan_to_dict
from showgen.files.wpl import MissionIdentity, format_waypoints
from showgen.fsio import atomic_write_json, atomic_write_text
from showgen.link import DroneResult, prepare_upload, upload_jobs
from showgen.model import MissionItem
from sitl import Fleet

# the fields of a mission item that a vehicle keeps as uploaded (``current`` is its state)
ITEM_FIELDS = tuple(f for f in canonical.ITEM_FIELDS if f != "mission_type")

ORIGIN = GeoPoint(30.7503, 103.9306, 500.0)
FENCE = (
    FencePolygon(
        True, ((30.7490, 103.9290), (30.7490, 103.9320), (30.7515, 103.9320), (30.7515, 103.9290))
    ),
)


def f32(v: float) -> float:
    return float(np.float32(v))


def make_items(drone_id: int, n: int = 12) -> tuple[MissionItem, ...]:
    """An ArduPilot-shaped mission of ``n`` >= 4 items (home at seq 0) with awkward values: NaN
    yaw, float32 fractions, negative and extreme coordinates, absolute-time NAV_DELAY."""
    lat0, lon0 = 307503000 + 37 * drone_id, 1039306000 - 41 * drone_id
    items = [
        MissionItem(0, 0, 16, 1, 1, 0.0, 0.0, 0.0, 0.0, lat0, lon0, f32(500.123)),
        MissionItem(
            1, 3, 22, 0, 1, 0.0, 0.0, 0.0, float("nan"), lat0, lon0, f32(5.0 + drone_id % 7)
        ),
        MissionItem(2, 2, 93, 0, 1, -1.0, 20.0, 0.0, 3.0, 0, 0, 0.0),
    ]
    k = 3
    while len(items) < n - 1:
        if k % 4 == 0:
            items.append(
                MissionItem(k, 2, 178, 0, 1, 1.0, f32(3.7 + k * 0.01), -1.0, 0.0, 0, 0, 0.0)
            )
        else:
            items.append(
                MissionItem(
                    k,
                    3,
                    16,
                    0,
                    1,
                    float(k % 3),
                    0.0,
                    0.0,
                    float("nan"),
                    lat0 + 1234 * k,
                    lon0 - 987 * k if k % 5 else -1799999999,
                    f32(20.0 + k * 0.123),
                )
            )
        k += 1
    items.append(MissionItem(k, 3, 21, 0, 1, 0.0, 0.0, 0.0, float("nan"), lat0, lon0, 0.0))
    return tuple(items)


def write_mission_set(
    folder: Path,
    missions: dict[int, tuple[MissionItem, ...]],
    drones_per_network: int = 250,
    with_fence: bool = True,
    show: str = "upload-test",
) -> Path:
    """Write waypoints, plans, fence.plan and manifest.json for ``missions`` (drone id -> items)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fence = None
    if with_fence:
        text = format_plan(
            plan_to_dict(
                (),
                dialect="ardupilot",
                home=ORIGIN,
                cruise_speed_ms=5.0,
                hover_speed_ms=5.0,
                fence_polygons=FENCE,
            )
        )
        atomic_write_text(folder / "fence.plan", text)
        fence = FenceEntry(
            "fence.plan", len(fence_items(FENCE)), hashlib.sha256(text.encode()).hexdigest()
        )
    drones = []
    for did in sorted(missions):
        items = missions[did]
        stem = f"drone_{did:04d}"
        ident = MissionIdentity(did, *network_of(did, drones_per_network))
        texts = {
            f"{stem}.waypoints": format_waypoints(items, ident),
            f"{stem}.plan": format_plan(
                plan_to_dict(
                    items,
                    dialect="ardupilot",
                    home=ORIGIN,
                    cruise_speed_ms=5.0,
                    hover_speed_ms=5.0,
                    identity=ident,
                )
            ),
        }
        sha = {}
        for name, text in texts.items():
            atomic_write_text(folder / name, text)
            sha[name] = hashlib.sha256(text.encode()).hexdigest()
        net, sysid = network_of(did, drones_per_network)
        launch = GeoPoint(items[0].x / 1e7, items[0].y / 1e7, items[0].z)
        drones.append(
            DroneEntry(
                did,
                net,
                sysid,
                launch,
                {"waypoints": f"{stem}.waypoints", "plan": f"{stem}.plan"},
                len(items),
                sha,
            )
        )
    manifest = Manifest(
        MANIFEST_VERSION,
        show,
        dt.datetime(2026, 12, 31, 20, 0, 0, tzinfo=dt.UTC),
        "ardupilot",
        drones_per_network,
        ORIGIN,
        networks_of(len(drones), drones_per_network),
        tuple(drones),
        fence,
    )
    atomic_write_json(folder / MANIFEST_NAME, manifest_to_dict(manifest))
    return folder


def free_udp_ports(n: int) -> list[int]:
    """``n`` UDP ports on 127.0.0.1 that were free a moment ago."""
    socks, ports = [], []
    for _ in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        socks.append(s)
        ports.append(s.getsockname()[1])
    for s in socks:
        s.close()
    return ports


def write_fleet(path: Path, networks: list[tuple[int, str, list[int]]]) -> Path:
    """A fleet.yaml: (network, connection, sysids) per network."""
    lines = ["version: 1", "networks:"]
    for net, conn, sysids in networks:
        lines += [f"  - network: {net}", f'    connection: "{conn}"', f"    sysids: {sysids}"]
    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def free_port_block(k: int) -> int:
    """A base port b with b..b+k-1 all free on 127.0.0.1 a moment ago (one per network)."""
    import random

    rng = random.Random()
    for _ in range(200):
        base = rng.randrange(20000, 60000 - k)
        socks = []
        try:
            for p in range(base, base + k):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", p))
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
        return base
    raise RuntimeError(f"no block of {k} free UDP ports found")


# ---------------------------------------------------------------- a sitl fleet to upload to


@contextmanager
def sitl_show(
    tmp_path: Path, drones: int, items: int = 12, per_network: int = 250, **fleet_kw: Any
) -> Iterator[tuple[Path, Path, Fleet]]:
    """A hand-made mission set of ``drones`` drones, and a sitl fleet of its vehicles."""
    missions = {d: make_items(d, items) for d in range(1, drones + 1)}
    folder = write_mission_set(tmp_path / "missions", missions, drones_per_network=per_network)
    nets = (drones - 1) // per_network + 1
    fleet = Fleet.from_manifest(
        folder / "manifest.json", base_port=free_port_block(nets), **fleet_kw
    )
    with fleet:
        fleet_yaml = fleet.write_fleet_yaml(tmp_path / "fleet.yaml")
        yield folder, fleet_yaml, fleet


def run(
    folder: Path, fleet_yaml: Path, only: str | None = None, fence: bool = False, **kw: Any
) -> list[DroneResult]:
    """``showgen upload``'s checks and upload of ``folder`` to the drones of ``fleet_yaml``
    (a heartbeat timeout of 5 s unless ``kw`` gives one)."""
    prepared = prepare_upload(folder, fleet_yaml, only, fence=fence)
    kw.setdefault("heartbeat_timeout_s", 5.0)
    return upload_jobs(list(prepared.jobs), prepared.fleet, **kw)


def by_id(results: list[DroneResult]) -> dict[int, DroneResult]:
    """The upload's results by drone id."""
    return {r.drone_id: r for r in results}
