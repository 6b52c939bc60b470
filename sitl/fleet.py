"""Many fake vehicles in one process: one asyncio loop, one UDP socket per vehicle.

``with Fleet(specs) as fleet:`` runs the loop in a background thread; ``fleet.vehicle(sysid,
network)`` gives each vehicle (its mission, state, faults). ``Fleet.from_manifest`` reads a
showgen ``manifest.json`` (as JSON, version checked) and places one vehicle per drone at its
launch slot; ``write_fleet_yaml`` writes the fleet.yaml ``showgen upload`` reads.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import random
import tempfile
import threading
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
import yaml

from .autopilot import VehicleParams
from .clock import SimClock, parse_utc
from .endpoint import check_loopback
from .faults import Faults
from .mission_server import MissionSettings
from .vehicle import Vehicle

MANIFEST_VERSION = 1
FLEET_YAML_VERSION = 1


class SitlError(Exception):
    """A problem the operator can fix; the message names the cause and the fix."""


@dataclass(frozen=True)
class VehicleSpec:
    """Where one fake vehicle sits: network, sysid, home (lat deg, lon deg, alt AMSL m)."""

    sysid: int
    home: tuple[float, float, float]
    network: int = 0
    drone_id: int | None = None


def grid_specs(
    count: int,
    origin: tuple[float, float, float] = (30.7503, 103.9306, 500.0),
    spacing_m: float = 3.0,
    drones_per_network: int = 250,
) -> list[VehicleSpec]:
    """``count`` vehicles on a square launch grid east/north of ``origin``, the showgen
    numbering: drone d -> network (d-1) // per_network, sysid (d-1) % per_network + 1."""
    if count < 1:
        raise SitlError(f"--count must be at least 1 (got {count})")
    if not 1 <= drones_per_network <= 250:
        raise SitlError(f"drones per network must be 1..250 (got {drones_per_network})")
    cols = math.ceil(math.sqrt(count))
    row, col = np.divmod(np.arange(count), cols)
    lat, lon, alt = pymap3d.enu2geodetic(col * spacing_m, row * spacing_m, np.zeros(count), *origin)
    return [
        VehicleSpec(
            sysid=i % drones_per_network + 1,
            network=i // drones_per_network,
            home=(float(lat[i]), float(lon[i]), float(alt[i])),
            drone_id=i + 1,
        )
        for i in range(count)
    ]


def read_manifest(path: str | Path) -> dict[str, Any]:
    """The manifest.json of a mission set, version checked (no showgen import: the JSON)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise SitlError(
            f"{path}: no such manifest; build the show first (showgen build show.yaml)"
        ) from None
    except json.JSONDecodeError as exc:
        raise SitlError(f"{path}: not valid JSON ({exc}); rebuild the mission set") from None
    if not isinstance(data, dict) or data.get("version") != MANIFEST_VERSION:
        found = data.get("version") if isinstance(data, dict) else None
        raise SitlError(
            f"{path}: manifest version {found!r}, this sitl reads version {MANIFEST_VERSION}; "
            "rebuild the mission set with this showgen"
        )
    drones = data.get("drones")
    if not isinstance(drones, list) or not drones:
        raise SitlError(f"{path}: the manifest lists no drones; rebuild the mission set")
    return data


def manifest_specs(
    manifest: dict[str, Any], path: str | Path = "manifest.json"
) -> list[VehicleSpec]:
    """One vehicle a drone of ``manifest`` (read from ``path``), at its launch slot; a
    SitlError naming the entry when a field is missing, a sysid is out of range or two
    drones share a (network, sysid)."""
    specs: list[VehicleSpec] = []
    seen: set[tuple[int, int]] = set()
    for i, drone in enumerate(manifest["drones"]):
        try:
            launch = drone["launch"]
            spec = VehicleSpec(
                sysid=int(drone["sysid"]),
                network=int(drone["network"]),
                home=(
                    float(launch["lat_deg"]),
                    float(launch["lon_deg"]),
                    float(launch["alt_amsl_m"]),
                ),
                drone_id=int(drone["id"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise SitlError(
                f"{path}: drones[{i}] lacks a valid {exc} (id, network, sysid, launch "
                "lat_deg/lon_deg/alt_amsl_m); rebuild the mission set"
            ) from None
        if not 1 <= spec.sysid <= 250 or spec.network < 0:
            raise SitlError(f"{path}: drones[{i}] has network {spec.network} sysid {spec.sysid}")
        if (spec.network, spec.sysid) in seen:
            raise SitlError(
                f"{path}: two drones share network {spec.network} sysid {spec.sysid}; "
                "rebuild the mission set"
            )
        seen.add((spec.network, spec.sysid))
        specs.append(spec)
    return specs


def fleet_yaml_of(specs: Iterable[VehicleSpec], host: str, base_port: int) -> dict[str, Any]:
    """The fleet.yaml that reaches these vehicles: network k's ground port is base_port + k
    (whichever process runs them)."""
    nets: dict[int, list[int]] = {}
    for s in specs:
        nets.setdefault(s.network, []).append(s.sysid)
    return {
        "version": FLEET_YAML_VERSION,
        "networks": [
            {
                "network": net,
                "connection": f"udpin:{host}:{base_port + net}",
                "sysids": sorted(sysids),
            }
            for net, sysids in sorted(nets.items())
        ],
    }


def write_fleet_yaml(
    path: str | Path, specs: Iterable[VehicleSpec], host: str, base_port: int
) -> Path:
    path = Path(path)
    _atomic_write_text(path, yaml.safe_dump(fleet_yaml_of(specs, host, base_port), sort_keys=False))
    return path


def _atomic_write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


class Fleet:
    """Fake vehicles sharing one asyncio loop (in a background thread) and one clock."""

    def __init__(
        self,
        specs: Iterable[VehicleSpec],
        *,
        base_port: int = 14550,
        clock: SimClock | None = None,
        params: VehicleParams | None = None,
        loss: float = 0.0,
        latency_s: float = 0.0,
        seed: int = 0,
        signing_key: bytes | None = None,
        mission_settings: MissionSettings | None = None,
        telemetry_hz: float = 2.0,
        streams: str = "default",
        host: str = "127.0.0.1",
        faults_for: Callable[[VehicleSpec], Faults] | None = None,
    ) -> None:
        self.specs = list(specs)
        if not self.specs:
            raise SitlError("a fleet needs at least one vehicle")
        keys = [(s.network, s.sysid) for s in self.specs]
        if len(set(keys)) != len(keys):
            raise SitlError("two vehicles share a (network, sysid); give each its own")
        self.base_port = base_port
        self.host = check_loopback(host)
        self.clock = clock or SimClock()
        self.vehicles: list[Vehicle] = []
        for i, spec in enumerate(self.specs):
            faults = (
                faults_for(spec)
                if faults_for is not None
                else Faults(loss=loss, latency_s=latency_s, seed=seed * 1_000_003 + i)
            )
            self.vehicles.append(
                Vehicle(
                    spec.sysid,
                    spec.home,
                    self.clock,
                    network=spec.network,
                    ground=(self.host, self.ground_port(spec.network)),
                    host=self.host,
                    params=params,
                    faults=faults,
                    signing_key=signing_key,
                    mission_settings=mission_settings,
                    telemetry_hz=telemetry_hz,
                    streams=streams,
                    drone_id=spec.drone_id,
                )
            )
        self._by_key = {(v.network, v.sysid): v for v in self.vehicles}
        self._by_drone = {v.drone_id: v for v in self.vehicles if v.drone_id is not None}
        self.loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self.start_wall_s: float | None = None

    # ---- constructors --------------------------------------------------------------------
    @classmethod
    def from_manifest(
        cls, path: str | Path, *, clock: SimClock | None = None, lead_s: float = 120.0, **kw: Any
    ) -> Fleet:
        """One vehicle per manifest drone; the clock starts ``lead_s`` before the show start."""
        manifest = read_manifest(path)
        if clock is None and manifest.get("start_utc"):
            try:
                start = parse_utc(str(manifest["start_utc"]))
            except ValueError:
                raise SitlError(
                    f"{path}: start_utc {manifest['start_utc']!r} is not an ISO UTC time"
                ) from None
            clock = SimClock(start, speed=kw.pop("speed", 1.0))
            clock.jump_to(-lead_s)
        kw.pop("speed", None)
        fleet = cls(manifest_specs(manifest, path), clock=clock, **kw)
        fleet.manifest = manifest
        return fleet

    # ---- addressing ----------------------------------------------------------------------
    def ground_port(self, network: int) -> int:
        return self.base_port + network

    def vehicle(self, sysid: int, network: int = 0) -> Vehicle:
        try:
            return self._by_key[(network, sysid)]
        except KeyError:
            raise KeyError(f"no vehicle with network {network} sysid {sysid}") from None

    def by_drone(self, drone_id: int) -> Vehicle:
        return self._by_drone[drone_id]

    def networks(self) -> dict[int, list[int]]:
        out: dict[int, list[int]] = {}
        for v in self.vehicles:
            out.setdefault(v.network, []).append(v.sysid)
        return {k: sorted(s) for k, s in sorted(out.items())}

    def fleet_yaml(self) -> dict[str, Any]:
        return fleet_yaml_of(self.specs, self.host, self.base_port)

    def write_fleet_yaml(self, path: str | Path) -> Path:
        return write_fleet_yaml(path, self.specs, self.host, self.base_port)

    # ---- running -------------------------------------------------------------------------
    def start(self, timeout_s: float = 60.0) -> Fleet:
        """Start the loop thread and bind every vehicle; returns once all are up."""
        if self._thread is not None:
            return self
        self._thread = threading.Thread(target=self._run, name="sitl-fleet", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise SitlError(f"the fleet did not start within {timeout_s} s")
        if self._error is not None:
            err = self._error
            self.stop()
            raise SitlError(f"the fleet could not start: {err}") from err
        return self

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        loop._sitl_thread = threading.current_thread()  # type: ignore[attr-defined]
        self.loop = loop
        asyncio.set_event_loop(loop)
        try:
            loop.run_until_complete(self._start_all(loop))
        except BaseException as exc:  # reported by start()
            self._error = exc
            self._ready.set()
            self._close_all()
            loop.close()
            return
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            self._close_all()
            loop.run_until_complete(asyncio.sleep(0))
            loop.close()

    async def _start_all(self, loop: asyncio.AbstractEventLoop) -> None:
        rng = random.Random(0)
        t0 = loop.time()
        # every socket first, then the streams: a busy loop must not slow the binding
        for v in self.vehicles:
            await v.bind(loop)
        for v in self.vehicles:
            # spread the streams over the second so 1,000 heartbeats do not leave at once
            v.start_streams(phase_s=rng.random())
        self.start_wall_s = loop.time() - t0

    def _close_all(self) -> None:
        for v in self.vehicles:
            v.close()

    def stop(self) -> None:
        loop, thread = self.loop, self._thread
        if loop is not None and thread is not None and thread.is_alive():
            loop.call_soon_threadsafe(loop.stop)
            thread.join(10.0)
        self._thread = None

    def __enter__(self) -> Fleet:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def call(self, fn: Callable[..., Any], *args: Any, timeout_s: float = 30.0) -> Any:
        """Run ``fn(*args)`` on the fleet's loop and return its result."""
        return self.vehicles[0].call(fn, *args, timeout_s=timeout_s)
