"""``manifest.json`` of a mission set: what the uploader and an operator check against.

Format (version 1)::

    {"version": 1, "show": "uestc-show", "start_utc": "2026-12-31T20:00:00Z",
     "dialect": "ardupilot", "drones_per_network": 250,
     "origin": {"lat_deg": ..., "lon_deg": ..., "alt_amsl_m": ...},
     "networks": [{"network": 0, "sysids": [1, 250]}],
     "drones": [{"id": 1, "network": 0, "sysid": 1,
                 "launch": {"lat_deg": ..., "lon_deg": ..., "alt_amsl_m": ...},
                 "files": {"waypoints": "drone_0001.waypoints", "plan": "drone_0001.plan"},
                 "items": 23,
                 "sha256": {"drone_0001.waypoints": "<hex>", "drone_0001.plan": "<hex>"}}],
     "fence": {"file": "fence.plan", "items": 4, "sha256": "<hex>"} | null,
     "params": {"file": "params.parm", "sha256": "<hex>"},        (optional)
     "digest": "<hex>"}

``digest`` is the SHA-256 of every drone's id, network, sysid, launch slot, file names and
file hashes (and the fence's and parameter sheet's), in a canonical JSON text
(``manifest_digest``): a manifest whose entries were swapped or edited by hand fails
``read_manifest`` before anything is sent.

``networks[].sysids`` is [first, last]. Drone id d flies on network (d-1) // drones_per_network
with sysid (d-1) % drones_per_network + 1.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ShowgenError

MANIFEST_VERSION = 1
MANIFEST_NAME = "manifest.json"
DIALECTS = ("ardupilot", "px4")
MAX_SYSID = 250  # MAVLink sysids are 8 bits; 251..255 stay free for ground stations
_HEX64 = re.compile(r"^[0-9a-f]{64}$")
_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")


@dataclass(frozen=True)
class GeoPoint:
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float


@dataclass(frozen=True)
class NetworkEntry:
    network: int
    first_sysid: int
    last_sysid: int

    @property
    def sysids(self) -> range:
        return range(self.first_sysid, self.last_sysid + 1)


@dataclass(frozen=True)
class DroneEntry:
    id: int  # 1-based drone id, as in drone_0001
    network: int
    sysid: int
    launch: GeoPoint  # the launch slot (ArduPilot: the home item's position)
    files: dict[str, str]  # kind ("waypoints", "plan") -> file name in the folder
    items: int  # mission items on the wire (ArduPilot: home at seq 0 included)
    sha256: dict[str, str]  # file name -> hex digest


@dataclass(frozen=True)
class FenceEntry:
    file: str
    items: int  # fence items on the wire (MAV_MISSION_TYPE_FENCE)
    sha256: str


@dataclass(frozen=True)
class ParamsEntry:
    file: str
    sha256: str


@dataclass(frozen=True)
class Manifest:
    version: int
    show: str
    start_utc: dt.datetime  # tz-aware UTC, whole second: liftoff
    dialect: str  # "ardupilot" | "px4"
    drones_per_network: int
    origin: GeoPoint
    networks: tuple[NetworkEntry, ...]
    drones: tuple[DroneEntry, ...]
    fence: FenceEntry | None
    params: ParamsEntry | None = None

    def drone(self, drone_id: int) -> DroneEntry:
        """The entry of drone ``drone_id`` (1-based); ShowgenError if the set has no such drone."""
        for d in self.drones:
            if d.id == drone_id:
                return d
        raise ShowgenError(
            f"drone {drone_id} is not in mission set {self.show!r} "
            f"(it holds drones 1..{len(self.drones)})"
        )


def network_of(drone_id: int, drones_per_network: int) -> tuple[int, int]:
    """Drone id (1-based) -> (network, sysid)."""
    if drone_id < 1:
        raise ShowgenError(f"drone id {drone_id} must be 1 or more")
    if not 1 <= drones_per_network <= MAX_SYSID:
        raise ShowgenError(
            f"drones_per_network {drones_per_network} must be 1..{MAX_SYSID} "
            "(MAVLink sysids are 8 bits; 251..255 are for ground stations)"
        )
    return (drone_id - 1) // drones_per_network, (drone_id - 1) % drones_per_network + 1


def networks_of(drone_count: int, drones_per_network: int) -> tuple[NetworkEntry, ...]:
    """The networks a fleet of ``drone_count`` drones needs, with their sysid ranges."""
    out = []
    for first in range(1, drone_count + 1, drones_per_network):
        last = min(first + drones_per_network - 1, drone_count)
        net, s0 = network_of(first, drones_per_network)
        out.append(NetworkEntry(net, s0, network_of(last, drones_per_network)[1]))
    return tuple(out)


def format_utc(t: dt.datetime) -> str:
    return t.astimezone(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _geo(p: GeoPoint) -> dict[str, float]:
    return {"lat_deg": p.lat_deg, "lon_deg": p.lon_deg, "alt_amsl_m": p.alt_amsl_m}


def manifest_digest(m: Manifest) -> str:
    """SHA-256 over what ties each drone to its files: id, network, sysid, launch slot, file
    names and hashes, item count; with the show, dialect, fence and parameter sheet."""
    doc = {
        "show": m.show,
        "dialect": m.dialect,
        "start_utc": format_utc(m.start_utc),
        "drones_per_network": m.drones_per_network,
        "drones": [
            [
                d.id,
                d.network,
                d.sysid,
                [d.launch.lat_deg, d.launch.lon_deg, d.launch.alt_amsl_m],
                sorted(d.files.items()),
                sorted(d.sha256.items()),
                d.items,
            ]
            for d in sorted(m.drones, key=lambda e: e.id)
        ],
        "fence": None if m.fence is None else [m.fence.file, m.fence.items, m.fence.sha256],
        "params": None if m.params is None else [m.params.file, m.params.sha256],
    }
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def manifest_to_dict(m: Manifest) -> dict[str, Any]:
    """The JSON object of ``m`` (the format in this module's docstring)."""
    return _with_tail(m, _head_dict(m))


def _with_tail(m: Manifest, d: dict[str, Any]) -> dict[str, Any]:
    if m.params is not None:
        d["params"] = {"file": m.params.file, "sha256": m.params.sha256}
    d["digest"] = manifest_digest(m)
    return d


def _head_dict(m: Manifest) -> dict[str, Any]:
    return {
        "version": m.version,
        "show": m.show,
        "start_utc": format_utc(m.start_utc),
        "dialect": m.dialect,
        "drones_per_network": m.drones_per_network,
        "origin": _geo(m.origin),
        "networks": [
            {"network": n.network, "sysids": [n.first_sysid, n.last_sysid]} for n in m.networks
        ],
        "drones": [
            {
                "id": d.id,
                "network": d.network,
                "sysid": d.sysid,
                "launch": _geo(d.launch),
                "files": dict(d.files),
                "items": d.items,
                "sha256": dict(d.sha256),
            }
            for d in m.drones
        ],
        "fence": None
        if m.fence is None
        else {"file": m.fence.file, "items": m.fence.items, "sha256": m.fence.sha256},
    }


_DRONE_ENTRY = """    {
      "id": %d,
      "network": %d,
      "sysid": %d,
      "launch": {
        "lat_deg": %s,
        "lon_deg": %s,
        "alt_amsl_m": %s
      },
      "files": %s,
      "items": %d,
      "sha256": %s
    }"""
_DRONES_MARK = "@@showgen-drones@@"


def _json_value(v: Any) -> str:
    return json.dumps(v, allow_nan=False)


def format_manifest(m: Manifest) -> str:
    """The text of ``manifest.json``: ``json.dumps(manifest_to_dict(m), indent=2)`` and a
    newline, with the drone entries written from a template (the JSON encoder pretty-prints
    in pure Python, seconds for a large fleet)."""
    d = _with_tail(m, _head_dict(Manifest(**{**m.__dict__, "drones": ()})))
    d["digest"] = manifest_digest(m)
    d["drones"] = [_DRONES_MARK]
    head, tail = (json.dumps(d, indent=2, allow_nan=False) + "\n").split(
        "    " + json.dumps(_DRONES_MARK)
    )
    if not m.drones:
        return head[: -len("[\n")] + "[]" + tail[len("\n  ]") :]

    def block(d: dict[str, str]) -> str:
        if not d:
            return "{}"
        body = ",\n".join(f"        {_json_value(k)}: {_json_value(v)}" for k, v in d.items())
        return "{\n" + body + "\n      }"

    entries = []
    for e in m.drones:
        entries.append(
            _DRONE_ENTRY
            % (
                int(e.id),
                int(e.network),
                int(e.sysid),
                _json_value(e.launch.lat_deg),
                _json_value(e.launch.lon_deg),
                _json_value(e.launch.alt_amsl_m),
                block(dict(e.files)),
                int(e.items),
                block(dict(e.sha256)),
            )
        )
    return head + ",\n".join(entries) + tail


# ---------------------------------------------------------------- reading, with checks


class _Bad(Exception):
    pass


class _DigestMismatch(_Bad):
    """The stated digest is not the entries' (the parsed manifest kept, to say which)."""

    def __init__(self, manifest: Manifest, message: str) -> None:
        super().__init__(message)
        self.manifest = manifest


def _get(obj: Any, key: str, kind: type | tuple[type, ...], where: str) -> Any:
    if not isinstance(obj, dict) or key not in obj:
        raise _Bad(f"{where}: '{key}' is missing")
    v = obj[key]
    ok = isinstance(v, kind) and not (isinstance(v, bool) and bool not in _tuple(kind))
    if not ok:
        raise _Bad(f"{where}.{key}: has the wrong type ({type(v).__name__}: {v!r})")
    return v


def _tuple(kind: type | tuple[type, ...]) -> tuple[type, ...]:
    return kind if isinstance(kind, tuple) else (kind,)


def _num(obj: Any, key: str, where: str) -> float:
    return float(_get(obj, key, (int, float), where))


def _geo_read(obj: Any, where: str) -> GeoPoint:
    p = GeoPoint(
        _num(obj, "lat_deg", where), _num(obj, "lon_deg", where), _num(obj, "alt_amsl_m", where)
    )
    if not (-90.0 <= p.lat_deg <= 90.0 and -180.0 <= p.lon_deg <= 180.0):
        raise _Bad(f"{where}: latitude/longitude out of range ({p.lat_deg}, {p.lon_deg})")
    return p


def _file_name(v: Any, where: str) -> str:
    if not isinstance(v, str) or not _NAME.match(v) or v in (".", ".."):
        raise _Bad(f"{where}: {v!r} is not a plain file name inside the mission folder")
    return v


def _parse(data: Any) -> Manifest:
    """manifest.json's parsed JSON as a ``Manifest``, every field checked: the version, the
    start time (UTC), the dialect, the networks and each drone's network and sysid against
    ``drones_per_network``, ids 1..N, plain file names with a SHA-256 each, the fence and
    parameter sheet entries, and the digest over the drone entries. ``_Bad`` naming the
    field otherwise; ``_DigestMismatch`` (carrying the manifest) when only the digest fails.
    """
    if not isinstance(data, dict):
        raise _Bad("the top level must be a JSON object")
    version = data.get("version")
    if version != MANIFEST_VERSION:
        raise _Bad(
            f"version is {version!r}, this showgen reads manifest version {MANIFEST_VERSION}; "
            "rebuild the mission set with this showgen (showgen build show.yaml)"
        )
    show = _get(data, "show", str, "manifest")
    start_text = _get(data, "start_utc", str, "manifest")
    try:
        start = dt.datetime.fromisoformat(start_text.replace("Z", "+00:00"))
    except ValueError:
        raise _Bad(f"start_utc {start_text!r} is not an ISO 8601 UTC time") from None
    if start.tzinfo is None:
        raise _Bad(f"start_utc {start_text!r} has no time zone; it must end in Z (UTC)")
    start = start.astimezone(dt.UTC)
    dialect = _get(data, "dialect", str, "manifest")
    if dialect not in DIALECTS:
        raise _Bad(f"dialect {dialect!r} must be one of {', '.join(DIALECTS)}")
    per_net = _get(data, "drones_per_network", int, "manifest")
    if not 1 <= per_net <= MAX_SYSID:
        raise _Bad(f"drones_per_network {per_net} must be 1..{MAX_SYSID}")
    origin = _geo_read(_get(data, "origin", dict, "manifest"), "origin")

    networks = []
    for i, n in enumerate(_get(data, "networks", list, "manifest")):
        w = f"networks[{i}]"
        sysids = _get(n, "sysids", list, w)
        if len(sysids) != 2 or not all(
            isinstance(s, int) and not isinstance(s, bool) for s in sysids
        ):
            raise _Bad(f"{w}.sysids must be [first, last], got {sysids!r}")
        if not 1 <= sysids[0] <= sysids[1] <= MAX_SYSID:
            raise _Bad(f"{w}.sysids {sysids!r} must lie in 1..{MAX_SYSID}, first <= last")
        networks.append(NetworkEntry(_get(n, "network", int, w), sysids[0], sysids[1]))

    drones = []
    seen: set[int] = set()
    for i, d in enumerate(_get(data, "drones", list, "manifest")):
        w = f"drones[{i}]"
        did = _get(d, "id", int, w)
        w = f"drone {did} (drones[{i}])"
        if did in seen:
            raise _Bad(f"{w}: id {did} appears twice")
        seen.add(did)
        net, sysid = _get(d, "network", int, w), _get(d, "sysid", int, w)
        if did < 1 or (net, sysid) != network_of(did, per_net):
            raise _Bad(
                f"{w}: network {net}, sysid {sysid} do not follow drones_per_network {per_net} "
                f"(expected network {network_of(max(did, 1), per_net)[0]}, "
                f"sysid {network_of(max(did, 1), per_net)[1]})"
            )
        files_raw = _get(d, "files", dict, w)
        files = {str(k): _file_name(v, f"{w}.files.{k}") for k, v in files_raw.items()}
        for kind in ("waypoints", "plan"):
            if kind not in files:
                raise _Bad(f"{w}.files: '{kind}' is missing")
        sha_raw = _get(d, "sha256", dict, w)
        sha = {}
        for name, digest in sha_raw.items():
            _file_name(name, f"{w}.sha256")
            if not isinstance(digest, str) or not _HEX64.match(digest):
                raise _Bad(f"{w}.sha256.{name}: {digest!r} is not a 64-digit lowercase hex SHA-256")
            sha[name] = digest
        for name in files.values():
            if name not in sha:
                raise _Bad(f"{w}: file {name} has no sha256")
        items = _get(d, "items", int, w)
        if items < 1:
            raise _Bad(f"{w}: items must be at least 1, got {items}")
        drones.append(
            DroneEntry(
                did,
                net,
                sysid,
                _geo_read(_get(d, "launch", dict, w), f"{w}.launch"),
                files,
                items,
                sha,
            )
        )
    drones.sort(key=lambda e: e.id)
    expected_nets = networks_of(len(drones), per_net)
    if [e.id for e in drones] != list(range(1, len(drones) + 1)):
        raise _Bad("drone ids must run 1..N without gaps")
    if tuple(networks) != expected_nets:
        raise _Bad(
            f"networks {[(n.network, n.first_sysid, n.last_sysid) for n in networks]} do not "
            f"match {len(drones)} drones at {per_net} per network"
        )

    fence = None
    f = data.get("fence")
    if f is not None:
        fname = _file_name(_get(f, "file", str, "fence"), "fence.file")
        digest = _get(f, "sha256", str, "fence")
        if not _HEX64.match(digest):
            raise _Bad(f"fence.sha256: {digest!r} is not a 64-digit lowercase hex SHA-256")
        fence = FenceEntry(fname, _get(f, "items", int, "fence"), digest)
    params = None
    pe = data.get("params")
    if pe is not None:
        pname = _file_name(_get(pe, "file", str, "params"), "params.file")
        pdigest = _get(pe, "sha256", str, "params")
        if not _HEX64.match(pdigest):
            raise _Bad(f"params.sha256: {pdigest!r} is not a 64-digit lowercase hex SHA-256")
        params = ParamsEntry(pname, pdigest)
    m = Manifest(
        MANIFEST_VERSION,
        show,
        start,
        dialect,
        per_net,
        origin,
        tuple(networks),
        tuple(drones),
        fence,
        params,
    )
    stated = data.get("digest")
    if not isinstance(stated, str) or not _HEX64.match(stated):
        raise _Bad(
            "no 'digest' over the drone entries (a manifest from an older showgen, or edited): "
            "rebuild the mission set"
        )
    if stated != manifest_digest(m):
        raise _DigestMismatch(
            m,
            "the digest does not match the drone entries (ids, networks, sysids, launch slots, "
            "file hashes): entries were swapped or edited after the build; rebuild or re-copy "
            "the whole mission folder",
        )
    return m


def read_manifest(folder: str | Path) -> Manifest:
    """Read and check ``folder/manifest.json``; ShowgenError names the problem and the fix."""
    path = Path(folder) / MANIFEST_NAME
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ShowgenError(
            f"{path}: no manifest; give a mission folder written by 'showgen build' "
            "(missions/<show>)"
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ShowgenError(f"{path}: cannot be read ({exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ShowgenError(
            f"{path}: not valid JSON (line {exc.lineno}: {exc.msg}); rebuild the mission set"
        ) from None
    try:
        return _parse(data)
    except _DigestMismatch as exc:
        swapped = misplaced_files(Path(folder), exc.manifest)
        named = ""
        if swapped:
            more = f"; and {len(swapped) - 4} more" if len(swapped) > 4 else ""
            named = " (" + "; ".join(swapped[:4]) + more + ")"
        raise ShowgenError(f"{path}: {exc}{named}") from None
    except _Bad as exc:
        raise ShowgenError(f"{path}: {exc}") from None


def misplaced_files(folder: Path, manifest: Manifest) -> list[str]:
    """Each drone entry whose ``.waypoints`` file names another drone (its identity line),
    said as "drone 1 (network 0, sysid 1) is given drone_0002.waypoints, which is drone 2
    (...)'s": why a digest does not match, when entries were swapped."""
    from .wpl import read_identity

    out = []
    for d in manifest.drones:
        name = d.files.get("waypoints")
        if name is None:
            continue
        ident = read_identity(folder / name)
        if ident is None:
            continue
        if (ident.drone_id, ident.network, ident.sysid) != (d.id, d.network, d.sysid):
            out.append(
                f"drone {d.id} (network {d.network}, sysid {d.sysid}) is given {name}, "
                f"which is {ident.describe()}'s"
            )
    return out


def verify_files(folder: str | Path, manifest: Manifest) -> None:
    """Check the SHA-256 of every file the manifest names; ShowgenError names a missing or
    changed file (a tampered or half-copied mission set must not be uploaded)."""
    folder = Path(folder)
    expected: list[tuple[str, str, str]] = []
    for d in manifest.drones:
        for name, digest in d.sha256.items():
            expected.append((name, digest, f"drone {d.id}"))
    if manifest.fence is not None:
        expected.append((manifest.fence.file, manifest.fence.sha256, "the geofence"))
    if manifest.params is not None:
        expected.append((manifest.params.file, manifest.params.sha256, "the parameter sheet"))
    for name, digest, owner in expected:
        path = folder / name
        try:
            if path.exists() and not path.is_file():
                # a FIFO or device would block the read: only regular files are mission files
                raise ShowgenError(
                    f"{path}: not a regular file (listed in the manifest for {owner}); "
                    "rebuild or re-copy the whole mission folder"
                )
            got = sha256_file(path)
        except FileNotFoundError:
            raise ShowgenError(
                f"{path}: missing (listed in the manifest for {owner}); rebuild or re-copy "
                "the whole mission folder"
            ) from None
        except OSError as exc:
            raise ShowgenError(f"{path}: cannot be read ({exc})") from None
        if got != digest:
            raise ShowgenError(
                f"{path}: SHA-256 {got[:12]}... does not match the manifest's {digest[:12]}... "
                f"for {owner}: the file was changed after the build; rebuild or re-copy the "
                "whole mission folder"
            )
