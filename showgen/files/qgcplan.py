"""QGroundControl ``.plan`` files (JSON): the same mission as the ``.waypoints`` file.

Layout as QGC writes it: ``{"fileType": "Plan", "version": 1, "groundStation": ...,
"mission": {"version": 2, "firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed",
"plannedHomePosition": [lat, lon, alt_amsl], "items": [SimpleItem ...]},
"geoFence": {"version": 2, "polygons": [...], "circles": [...]},
"rallyPoints": {"version": 2, "points": []}}``.

On ArduPilot the home item (seq 0) is not an item of the plan: it is
``plannedHomePosition``, which QGC (and MAVSDK's import) put back at seq 0 on upload.
NaN parameters are written as ``null`` (as QGC does). Lat/lon are ``x / 1e7`` as JSON
doubles, which round back to the same int32.

A drone's plan names its drone in a top-level key QGroundControl ignores (its
``PlanMasterController`` validates only the keys it knows)::

    "showgen": {"drone": 17, "network": 0, "sysid": 17, "version": 1}
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ShowgenError
from ..model import MissionItem
from .manifest import GeoPoint
from .mavcmd import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    MAV_AUTOPILOT_PX4,
    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    MAV_MISSION_TYPE_FENCE,
    MAV_TYPE_QUADROTOR,
)
from .wpl import MissionIdentity

PLAN_VERSION = 1
PLAN_MISSION_VERSION = 2
PLAN_GEOFENCE_VERSION = 2
PLAN_RALLY_VERSION = 2
PLAN_IDENTITY_KEY = "showgen"
PLAN_IDENTITY_VERSION = 1
GROUND_STATION = "showgen"
FIRMWARE_TYPE = {"ardupilot": MAV_AUTOPILOT_ARDUPILOTMEGA, "px4": MAV_AUTOPILOT_PX4}
#: Frames whose altitude is above home (QGC's AltitudeMode 1; the others' is AMSL, 2).
RELATIVE_FRAMES = frozenset({MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
#: Frames whose x/y are latitude/longitude (degrees × 1e7 on the wire).
GLOBAL_FRAMES = RELATIVE_FRAMES | {
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT,
    MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}


@dataclass(frozen=True)
class FencePolygon:
    inclusion: bool
    vertices: tuple[tuple[float, float], ...]  # (lat_deg, lon_deg)


@dataclass(frozen=True)
class FenceCircle:
    inclusion: bool
    center: tuple[float, float]  # (lat_deg, lon_deg)
    radius_m: float


@dataclass(frozen=True)
class QgcPlan:
    """A read ``.plan``: its items as the wire carries them (ArduPilot: home at seq 0)."""

    dialect: str
    vehicle_type: int
    cruise_speed_ms: float
    hover_speed_ms: float
    planned_home: GeoPoint
    items: tuple[MissionItem, ...]
    fence_polygons: tuple[FencePolygon, ...]
    fence_circles: tuple[FenceCircle, ...]
    identity: MissionIdentity | None = None  # the drone the plan was written for


def _jf(v: float) -> float | None:
    f = float(np.float32(v))
    return None if math.isnan(f) else f


def home_item(home: GeoPoint) -> MissionItem:
    """ArduPilot's seq 0: home at the launch slot, frame GLOBAL, altitude AMSL."""
    return MissionItem(
        seq=0,
        frame=MAV_FRAME_GLOBAL,
        command=MAV_CMD_NAV_WAYPOINT,
        current=1,
        autocontinue=1,
        param1=0.0,
        param2=0.0,
        param3=0.0,
        param4=0.0,
        x=int(round(home.lat_deg * 1e7)),
        y=int(round(home.lon_deg * 1e7)),
        z=float(np.float32(home.alt_amsl_m)),
    )


def _simple_item(it: MissionItem, jump_id: int) -> dict[str, Any]:
    glob = it.frame in GLOBAL_FRAMES
    x = it.x / 1e7 if glob else float(it.x)
    y = it.y / 1e7 if glob else float(it.y)
    d: dict[str, Any] = {}
    if glob:
        d["AMSLAltAboveTerrain"] = None
        d["Altitude"] = _jf(it.z)
        d["AltitudeMode"] = 1 if it.frame in RELATIVE_FRAMES else 2
    d.update(
        {
            "autoContinue": bool(it.autocontinue),
            "command": int(it.command),
            "doJumpId": jump_id,
            "frame": int(it.frame),
            "params": [
                _jf(it.param1),
                _jf(it.param2),
                _jf(it.param3),
                _jf(it.param4),
                x,
                y,
                _jf(it.z),
            ],
            "type": "SimpleItem",
        }
    )
    return d


def plan_to_dict(
    items: tuple[MissionItem, ...],
    *,
    dialect: str,
    home: GeoPoint,
    cruise_speed_ms: float,
    hover_speed_ms: float,
    fence_polygons: tuple[FencePolygon, ...] = (),
    fence_circles: tuple[FenceCircle, ...] = (),
    identity: MissionIdentity | None = None,
) -> dict[str, Any]:
    """The QGC plan JSON object of one drone's mission (``items`` as on the wire), naming
    its drone under ``"showgen"`` if ``identity`` is given."""
    if dialect not in FIRMWARE_TYPE:
        raise ShowgenError(f"dialect {dialect!r} must be one of {', '.join(FIRMWARE_TYPE)}")
    body = list(items)
    if dialect == "ardupilot" and body:
        if body[0].seq != 0 or body[0].frame != MAV_FRAME_GLOBAL:
            raise ShowgenError("an ArduPilot mission must start with its home item at seq 0")
        planned = [body[0].x / 1e7, body[0].y / 1e7, _jf(body[0].z)]
        body = body[1:]
    else:
        planned = [home.lat_deg, home.lon_deg, _jf(home.alt_amsl_m)]
    plan = {
        "fileType": "Plan",
        "geoFence": {
            "circles": [
                {
                    "circle": {"center": [c.center[0], c.center[1]], "radius": c.radius_m},
                    "inclusion": c.inclusion,
                    "version": 1,
                }
                for c in fence_circles
            ],
            "polygons": [
                {"inclusion": p.inclusion, "polygon": [[a, b] for a, b in p.vertices], "version": 1}
                for p in fence_polygons
            ],
            "version": PLAN_GEOFENCE_VERSION,
        },
        "groundStation": GROUND_STATION,
        "mission": {
            "cruiseSpeed": float(cruise_speed_ms),
            "firmwareType": FIRMWARE_TYPE[dialect],
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": float(hover_speed_ms),
            "items": [_simple_item(it, i + 1) for i, it in enumerate(body)],
            "plannedHomePosition": planned,
            "vehicleType": MAV_TYPE_QUADROTOR,
            "version": PLAN_MISSION_VERSION,
        },
        "rallyPoints": {"points": [], "version": PLAN_RALLY_VERSION},
        "version": PLAN_VERSION,
    }
    if identity is not None:
        plan[PLAN_IDENTITY_KEY] = _identity_dict(identity)
    return plan


def _identity_dict(identity: MissionIdentity) -> dict[str, int]:
    return {
        "drone": identity.drone_id,
        "network": identity.network,
        "sysid": identity.sysid,
        "version": PLAN_IDENTITY_VERSION,
    }


def _parse_identity(raw: Any) -> MissionIdentity:
    where = PLAN_IDENTITY_KEY
    _version(raw, PLAN_IDENTITY_VERSION, where)
    vals = []
    for key in ("drone", "network", "sysid"):
        v = _need(raw, key, where)
        if type(v) is not int or v < 0:
            raise _Bad(f"{where}.{key} is {v!r}, not a whole number")
        vals.append(v)
    return MissionIdentity(*vals)


def format_plan(plan: dict[str, Any]) -> str:
    return json.dumps(plan, indent=4, sort_keys=True, allow_nan=False) + "\n"


# ---------------------------------------------------------------- reading


class _Bad(Exception):
    pass


def _need(obj: Any, key: str, where: str) -> Any:
    if not isinstance(obj, dict) or key not in obj:
        raise _Bad(f"{where}: '{key}' is missing")
    return obj[key]


def _version(obj: Any, want: int, where: str) -> None:
    v = _need(obj, "version", where)
    if v != want:
        raise _Bad(f"{where}.version is {v!r}, this showgen reads version {want}")


def _pf(v: Any, where: str) -> float:
    if v is None:
        return float("nan")
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise _Bad(f"{where}: {v!r} is not a number")
    return float(np.float32(v))


def _item(d: Any, seq: int, where: str) -> MissionItem:
    if _need(d, "type", where) != "SimpleItem":
        raise _Bad(f"{where}: type {d['type']!r} not supported (only SimpleItem)")
    params = _need(d, "params", where)
    if not isinstance(params, list) or len(params) != 7:
        raise _Bad(f"{where}: params must be a list of 7 values")
    frame = _need(d, "frame", where)
    command = _need(d, "command", where)
    if not all(isinstance(v, int) and not isinstance(v, bool) for v in (frame, command)):
        raise _Bad(f"{where}: frame and command must be whole numbers")
    for k in (4, 5):
        if params[k] is not None and (
            isinstance(params[k], bool) or not isinstance(params[k], int | float)
        ):
            raise _Bad(f"{where}: params[{k}] {params[k]!r} is not a number")
    if frame in GLOBAL_FRAMES:
        x = int(round(float(params[4] or 0.0) * 1e7))
        y = int(round(float(params[5] or 0.0) * 1e7))
    else:
        x, y = int(params[4] or 0), int(params[5] or 0)
    return MissionItem(
        seq=seq,
        frame=frame,
        command=command,
        current=1 if seq == 0 else 0,
        autocontinue=1 if _need(d, "autoContinue", where) else 0,
        param1=_pf(params[0], where),
        param2=_pf(params[1], where),
        param3=_pf(params[2], where),
        param4=_pf(params[3], where),
        x=x,
        y=y,
        z=_pf(params[6], where),
    )


def parse_plan(data: Any) -> QgcPlan:
    """A QGC plan JSON object -> QgcPlan; raises ShowgenError-free ``_Bad`` via read_plan."""
    if not isinstance(data, dict) or data.get("fileType") != "Plan":
        raise _Bad("fileType must be 'Plan' (a QGroundControl plan)")
    _version(data, PLAN_VERSION, "plan")
    mission = _need(data, "mission", "plan")
    _version(mission, PLAN_MISSION_VERSION, "mission")
    fw = _need(mission, "firmwareType", "mission")
    dialects = {v: k for k, v in FIRMWARE_TYPE.items()}
    if fw not in dialects:
        raise _Bad(f"mission.firmwareType {fw!r} is neither ArduPilot (3) nor PX4 (12)")
    dialect = dialects[fw]
    home_raw = _need(mission, "plannedHomePosition", "mission")
    if not isinstance(home_raw, list) or len(home_raw) != 3:
        raise _Bad("mission.plannedHomePosition must be [lat, lon, alt]")
    home = GeoPoint(float(home_raw[0]), float(home_raw[1]), _pf(home_raw[2], "plannedHome"))
    raw_items = _need(mission, "items", "mission")
    if not isinstance(raw_items, list):
        raise _Bad("mission.items must be a list")
    items: list[MissionItem] = []
    if dialect == "ardupilot" and raw_items:
        items.append(home_item(home))
    for i, d in enumerate(raw_items):
        items.append(_item(d, len(items), f"mission.items[{i}]"))
    fence = _need(data, "geoFence", "plan")
    _version(fence, PLAN_GEOFENCE_VERSION, "geoFence")
    polygons = tuple(
        FencePolygon(
            bool(p.get("inclusion", True)),
            tuple((float(a), float(b)) for a, b in _need(p, "polygon", "geoFence.polygons")),
        )
        for p in fence.get("polygons", [])
    )
    circles = tuple(
        FenceCircle(
            bool(c.get("inclusion", True)),
            (float(c["circle"]["center"][0]), float(c["circle"]["center"][1])),
            float(c["circle"]["radius"]),
        )
        for c in fence.get("circles", [])
    )
    _version(_need(data, "rallyPoints", "plan"), PLAN_RALLY_VERSION, "rallyPoints")
    raw_identity = data.get(PLAN_IDENTITY_KEY)
    identity = None if raw_identity is None else _parse_identity(raw_identity)
    return QgcPlan(
        dialect=dialect,
        vehicle_type=int(mission.get("vehicleType", MAV_TYPE_QUADROTOR)),
        cruise_speed_ms=float(mission.get("cruiseSpeed", 0.0)),
        hover_speed_ms=float(mission.get("hoverSpeed", 0.0)),
        planned_home=home,
        items=tuple(items),
        fence_polygons=polygons,
        fence_circles=circles,
        identity=identity,
    )


def read_plan(path: str | Path) -> QgcPlan:
    """Read a ``.plan`` file; ShowgenError names the file and what is wrong."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ShowgenError(f"{path}: cannot be read ({exc})") from None
    except json.JSONDecodeError as exc:
        raise ShowgenError(f"{path}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    try:
        return parse_plan(data)
    except (_Bad, KeyError, TypeError, ValueError) as exc:
        raise ShowgenError(f"{path}: {exc}; rebuild the mission set") from None


def fence_items(
    polygons: tuple[FencePolygon, ...], circles: tuple[FenceCircle, ...] = ()
) -> tuple[MissionItem, ...]:
    """The geofence as MAV_MISSION_TYPE_FENCE items (what the uploader sends), the way
    QGC and MAVSDK translate a plan's geoFence: polygon vertices carry the vertex count in
    param1, circles their radius. Altitude limits are not items: set FENCE_ALT_MAX."""
    out: list[MissionItem] = []

    def add(command: int, p1: float, lat: float, lon: float) -> None:
        out.append(
            MissionItem(
                seq=len(out),
                frame=MAV_FRAME_GLOBAL,
                command=command,
                current=0,
                autocontinue=1,
                param1=float(np.float32(p1)),
                param2=0.0,
                param3=0.0,
                param4=0.0,
                x=int(round(lat * 1e7)),
                y=int(round(lon * 1e7)),
                z=0.0,
                mission_type=MAV_MISSION_TYPE_FENCE,
            )
        )

    for p in polygons:
        cmd = (
            MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
            if p.inclusion
            else MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        )
        for lat, lon in p.vertices:
            add(cmd, len(p.vertices), lat, lon)
    for c in circles:
        cmd = (
            MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
            if c.inclusion
            else MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
        )
        add(cmd, c.radius_m, c.center[0], c.center[1])
    return tuple(out)


# ---------------------------------------------------------------- many plans at once

_IND = " " * 4
_ITEM_HEAD_GLOBAL = (
    _IND * 3
    + "{\n"
    + _IND * 4
    + '"AMSLAltAboveTerrain": null,\n'
    + _IND * 4
    + '"Altitude": %s,\n'
    + _IND * 4
    + '"AltitudeMode": %s,\n'
)
_ITEM_BODY = (
    _IND * 4
    + '"autoContinue": %s,\n'
    + _IND * 4
    + '"command": %s,\n'
    + _IND * 4
    + '"doJumpId": %s,\n'
    + _IND * 4
    + '"frame": %s,\n'
    + _IND * 4
    + '"params": [\n'
    + ",\n".join([_IND * 5 + "%s"] * 7)
    + "\n"
    + _IND * 4
    + "],\n"
    + _IND * 4
    + '"type": "SimpleItem"\n'
    + _IND * 3
    + "}"
)
_ITEM_GLOBAL = _ITEM_HEAD_GLOBAL + _ITEM_BODY
_ITEM_LOCAL = _IND * 3 + "{\n" + _ITEM_BODY
_ITEMS_MARK = "@@showgen-items@@"
_HOME_MARK = "@@showgen-home@@"
_IDENTITY_MARK = "@@showgen-identity@@"
_IDENTITY_TEXT = (
    "{\n"
    + _IND * 2
    + '"drone": %d,\n'
    + _IND * 2
    + '"network": %d,\n'
    + _IND * 2
    + '"sysid": %d,\n'
    + _IND * 2
    + f'"version": {PLAN_IDENTITY_VERSION}\n'
    + _IND
    + "}"
)


def _json_num(v: float | None) -> str:
    if v is None:
        return "null"
    if not math.isfinite(v):
        raise ValueError("Out of range float values are not JSON compliant: " + repr(v))
    return float.__repr__(v)  # as json does, numpy floats included


def format_plans(
    missions: list[tuple[MissionItem, ...]],
    homes: list[GeoPoint],
    *,
    dialect: str,
    cruise_speed_ms: float,
    hover_speed_ms: float,
    fence_polygons: tuple[FencePolygon, ...] = (),
    fence_circles: tuple[FenceCircle, ...] = (),
    identities: list[MissionIdentity] | None = None,
) -> list[str]:
    """``format_plan(plan_to_dict(items, ...))`` of many missions at once (the same text)."""
    from .wpl import ItemTexts

    texts = ItemTexts.of(missions)
    return format_plans_of(
        texts,
        homes,
        dialect=dialect,
        cruise_speed_ms=cruise_speed_ms,
        hover_speed_ms=hover_speed_ms,
        fence_polygons=fence_polygons,
        fence_circles=fence_circles,
        identities=identities,
    )


def format_plans_of(
    texts: Any,
    homes: list[GeoPoint],
    *,
    dialect: str,
    cruise_speed_ms: float,
    hover_speed_ms: float,
    fence_polygons: tuple[FencePolygon, ...] = (),
    fence_circles: tuple[FenceCircle, ...] = (),
    identities: list[MissionIdentity] | None = None,
) -> list[str]:
    """The plans of the missions ``texts`` holds (``wpl.ItemTexts``): the text
    ``json.dumps(indent=4, sort_keys=True)`` writes, from a template per item, since Python's
    JSON encoder pretty-prints in pure Python (tens of microseconds a value)."""
    skeleton = plan_to_dict(
        (),
        dialect=dialect,
        home=GeoPoint(0.0, 0.0, 0.0),
        cruise_speed_ms=cruise_speed_ms,
        hover_speed_ms=hover_speed_ms,
        fence_polygons=fence_polygons,
        fence_circles=fence_circles,
    )
    skeleton["mission"]["items"] = [_ITEMS_MARK]
    skeleton["mission"]["plannedHomePosition"] = [_HOME_MARK]
    if identities is not None:
        skeleton[PLAN_IDENTITY_KEY] = _IDENTITY_MARK
    text = format_plan(skeleton)
    items_at = _IND * 3 + json.dumps(_ITEMS_MARK)
    home_at = _IND * 3 + json.dumps(_HOME_MARK)
    closing = "\n" + _IND * 2 + "]"
    pre_items, rest = text.split(items_at)
    pre_home, post = rest.split(home_at)
    posts = [post] * len(homes)
    if identities is not None:
        post_a, post_b = post.split(json.dumps(_IDENTITY_MARK))
        posts = [
            post_a + _IDENTITY_TEXT % (i.drone_id, i.network, i.sysid) + post_b for i in identities
        ]
    from .wpl import _texts

    t = texts
    js = t.json_floats()  # p1..p4, z as JSON numbers (null for NaN)
    frame, x, y, z_raw = t.frame, t.x, t.y, t.z
    m_rows = len(frame)
    start = np.asarray(t.start, dtype=np.int64)
    # the body of each mission (ArduPilot: its home item is plannedHomePosition instead)
    body0 = start[:-1].copy()
    has_home = np.zeros(len(homes), dtype=bool)
    if dialect == "ardupilot":
        has_home = start[1:] > start[:-1]
        hr = body0[has_home]
        seq = np.asarray(t.seq, dtype=np.int64)
        fr_a = np.asarray(frame, dtype=np.int64)
        if len(hr) and ((seq[hr] != 0) | (fr_a[hr] != MAV_FRAME_GLOBAL)).any():
            raise ShowgenError("an ArduPilot mission must start with its home item at seq 0")
        body0[has_home] += 1
    # every item's text, column by column, then one template fill per item (in C)
    fr_np = np.asarray(frame, dtype=np.int64)
    glob = np.isin(fr_np, tuple(GLOBAL_FRAMES))
    mission_of = np.repeat(np.arange(len(homes)), np.diff(start))
    jump = (np.arange(m_rows) - body0[mission_of] + 1).tolist()
    xs = np.where(glob, np.asarray(x, dtype=np.int64) / 1e7, np.asarray(x, dtype=np.float64))
    ys = np.where(glob, np.asarray(y, dtype=np.int64) / 1e7, np.asarray(y, dtype=np.float64))
    xs_t = _texts(xs.tolist())
    ys_t = _texts(ys.tolist())
    auto = ["true" if a else "false" for a in t.autocontinue]
    cmd_t = _texts(list(map(int, t.command)))
    fr_t = _texts(fr_np.tolist())
    jump_t = _texts(jump)
    mode_t = np.where(np.isin(fr_np, (3, 6)), "1", "2").tolist()
    texts_g = zip(
        js[4],
        mode_t,
        auto,
        cmd_t,
        jump_t,
        fr_t,
        js[0],
        js[1],
        js[2],
        js[3],
        xs_t,
        ys_t,
        js[4],
        strict=True,
    )
    texts_l = zip(
        auto, cmd_t, jump_t, fr_t, js[0], js[1], js[2], js[3], xs_t, ys_t, js[4], strict=True
    )
    g_list = glob.tolist()
    parts = [
        _ITEM_GLOBAL % tg if gl else _ITEM_LOCAL % tl
        for gl, tg, tl in zip(g_list, texts_g, texts_l, strict=True)
    ]
    out = []
    for d, home in enumerate(homes):
        a, b = int(body0[d]), int(start[d + 1])
        if has_home[d]:
            h = a - 1
            planned = [x[h] / 1e7, y[h] / 1e7, _jf(z_raw[h])]
        else:
            planned = [home.lat_deg, home.lon_deg, _jf(home.alt_amsl_m)]
        home_text = ",\n".join(_IND * 3 + _json_num(v) for v in planned)
        if b > a:
            doc = pre_items + ",\n".join(parts[a:b]) + pre_home + home_text + posts[d]
        else:  # an empty list is "[]" on the key's line
            doc = pre_items[:-1] + "]" + pre_home[len(closing) :] + home_text + posts[d]
        out.append(doc)
    return out
