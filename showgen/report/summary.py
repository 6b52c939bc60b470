"""report.json: every figure the memo quotes, and the recommendation that follows from them.

``summarize`` is pure (no I/O): plain data in, a JSON-ready dict out. The memo renders only
from this dict, so a number an organiser reads is a number report.json holds. The verdict's
sentences are ``recommendation``'s; the file is read back by ``report_file``.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pymap3d
from matplotlib.path import Path as PolygonPath
from scipy.spatial import ConvexHull, QhullError

from ..model import (
    EDGE_OPERATORS,
    Choreography,
    DisplayFormation,
    DroneMission,
    ValidationResult,
    Violation,
)
from .recommendation import recommend
from .report_file import REPORT_VERSION

# A drone that loses its position keeps flying for about this long before a failsafe acts;
# the air space asked for reaches that far beyond the show (and never less than the floor).
FAILSAFE_REACTION_S = 2.0
AIRSPACE_MARGIN_FLOOR_M = 10.0
# Land with at least this share of the pack left: the usual reserve for multirotor packs.
BATTERY_RESERVE_PCT = 20.0


# ---------------------------------------------------------------- JSON helpers


def jsonable(obj: Any) -> Any:
    """numpy and tuples to plain JSON types; NaN and infinities to None (allow_nan=False)."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, list | tuple | set | frozenset):
        return [jsonable(v) for v in obj]
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return v if math.isfinite(v) else None
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


def _r(value: float | None, decimals: int = 3) -> float | None:
    """A float rounded for report.json (None stays None, NaN becomes None)."""
    if value is None:
        return None
    v = float(value)
    if not math.isfinite(v):
        return None
    return round(v, decimals)


def config_sha256(raw: Mapping[str, Any]) -> str:
    """A fingerprint of the parsed show.yaml, to tell a report from a stale one."""
    text = json.dumps(jsonable(raw), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# ---------------------------------------------------------------- parts of the summary


def _display_entry(d: DisplayFormation, drone_count: int, hold_s: float | None) -> dict:
    entry: dict[str, Any] = {
        "name": d.formation.name,
        "operator": d.operator,
        "operator_rule": d.operator_rule,
        "edge_pixel_counts": {op: int(d.edge_pixel_counts.get(op, 0)) for op in EDGE_OPERATORS},
        "point_count": int(d.point_count),
        "spare_count": int(drone_count - d.point_count),
        "plane": d.plane,
    }
    if d.altitude_m is not None:
        entry["altitude_m"] = _r(d.altitude_m, 2)
    if d.distance_m is not None:
        entry["distance_m"] = _r(d.distance_m, 2)
    entry.update(
        {
            "extent_m": _r(d.extent_m, 2),
            "viewing_angle_deg": _r(d.viewing_angle_deg, 2),
            "spacing_m": _r(d.spacing_m, 3),
            "min_pairwise_distance_m": _r(d.min_pairwise_distance_m, 3),
            "capacity": int(d.capacity),
            "binding_limit": d.binding_limit,
            "nn_spread": {k: _r(v, 3) for k, v in d.nn_spread.items()},
            "hold_s": _r(hold_s, 1),
        }
    )
    lit = np.asarray(d.formation.lit, dtype=bool)
    pts = np.asarray(d.formation.positions, dtype=float)[lit] if lit.any() else np.zeros((0, 3))
    if len(pts):
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        entry["box_m"] = {
            "east_m": [_r(lo[0], 2), _r(hi[0], 2)],
            "north_m": [_r(lo[1], 2), _r(hi[1], 2)],
            "up_m": [_r(lo[2], 2), _r(hi[2], 2)],
        }
    return entry


def _safety(check: ValidationResult) -> dict:
    a, b, t = check.min_separation_at
    return {
        "min_separation_m": _r(check.min_separation_m, 3),
        "min_separation_at": {"drones": [int(a) + 1, int(b) + 1], "t_s": _r(t, 2)},
        "max_speed_h_ms": _r(check.max_speed_h_ms, 3),
        "max_speed_v_ms": _r(check.max_speed_v_ms, 3),
        "max_accel_ms2": _r(check.max_accel_ms2, 3),
        "max_altitude_m": _r(check.max_altitude_m, 2),
        "violations": [_violation(v) for v in check.violations],
        "violation_count": len(check.violations),
    }


def _violation(v: Violation) -> dict:
    return {
        "kind": v.kind,
        "drones": [int(d) for d in v.drones],
        "t_s": _r(v.t_s, 2),
        "value": _r(v.value, 3),
        "limit": _r(v.limit, 3),
        "message": v.message,
    }


VIOLATIONS_LISTED_MAX = 10  # the memo lists this many of each check's violations


def _margins(safety: Mapping[str, Any], limits: Mapping[str, Any]) -> dict:
    """How far each figure stays inside its limit (positive = inside), absolute and in %."""
    pairs = [
        ("separation_m", safety["min_separation_m"], limits["min_separation_m"], +1),
        ("speed_h_ms", safety["max_speed_h_ms"], limits["max_speed_h_ms"], -1),
        ("speed_v_ms", safety["max_speed_v_ms"], limits["max_speed_v_ms"], -1),
        ("accel_ms2", safety["max_accel_ms2"], limits["max_accel_ms2"], -1),
        ("altitude_m", safety["max_altitude_m"], limits["max_altitude_m"], -1),
    ]
    out: dict[str, Any] = {}
    for key, value, limit, sign in pairs:
        if value is None or limit is None:
            out[key] = None
            out[key.rsplit("_", 1)[0] + "_pct"] = None
            continue
        m = sign * (value - limit)
        out[key] = _r(m, 3)
        out[key.rsplit("_", 1)[0] + "_pct"] = _r(100.0 * m / limit, 1) if limit else None
    return out


def _transition_entry(tr: Any) -> dict:
    return {
        "name": tr.name,
        "from": tr.from_name,
        "to": tr.to_name,
        "planner": tr.planner,
        "objective": tr.objective,
        "assignment_cost": _r(tr.assignment_cost, 3),
        "longest_flight_m": _r(tr.longest_flight_m, 2),
        "t_start_s": _r(tr.t_start_s, 2),
        "duration_s": _r(tr.duration_s, 2),
        "solve_s": _r(tr.solve_s, 4),
        "details": jsonable(tr.details),
    }


def _xy_hull(positions: np.ndarray, chunk: int = 2000) -> np.ndarray:
    """Corners of the convex hull of every keyframe's (east, north): the show's footprint.

    The paths are straight between keyframes, so this hull holds the whole show.
    """
    corners: list[np.ndarray] = []
    n = positions.shape[0]
    for i in range(0, n, chunk):
        xy = positions[i : i + chunk, :, :2].reshape(-1, 2)
        corners.append(_hull_points(xy))
    return _hull_points(np.concatenate(corners))


def _hull_points(xy: np.ndarray) -> np.ndarray:
    if len(xy) < 3:
        return xy
    try:
        return xy[ConvexHull(xy).vertices]
    except QhullError:  # all on a line or a point: the extremes are enough
        return np.unique(xy, axis=0)


def _polygon_margin_m(points_xy: np.ndarray, polygon: Sequence[Sequence[float]]) -> float:
    """Least distance from the points to the polygon's edge; negative when one is outside."""
    poly = np.asarray(polygon, dtype=float)
    a = poly
    b = np.roll(poly, -1, axis=0)
    ab = b - a
    ab2 = np.maximum((ab * ab).sum(axis=1), 1e-12)
    p = points_xy[:, None, :]
    s = np.clip(((p - a) * ab).sum(axis=2) / ab2, 0.0, 1.0)
    closest = a + s[..., None] * ab
    dist = np.sqrt(((p - closest) ** 2).sum(axis=2)).min(axis=1)
    inside = PolygonPath(poly).contains_points(points_xy, radius=1e-9)
    signed = np.where(inside, dist, -dist)
    return float(signed.min()) if len(signed) else math.inf


def _airspace(show: Any, choreo: Choreography) -> dict:
    pos = choreo.trajectories.positions
    lo = pos.min(axis=(0, 1))
    hi = pos.max(axis=(0, 1))
    margin = max(AIRSPACE_MARGIN_FLOOR_M, FAILSAFE_REACTION_S * show.limits.max_speed_h_ms)
    gf = show.limits.geofence
    # the margin, but no further than the geofence and the ceiling: there the autopilot's
    # fence stops a drone (a show that already crosses them keeps its own extent)
    fence = np.asarray(gf.polygon_en_m, dtype=float)
    f_lo, f_hi = fence.min(axis=0), fence.max(axis=0)
    ask_lo = np.array(
        [min(lo[0], max(lo[0] - margin, f_lo[0])), min(lo[1], max(lo[1] - margin, f_lo[1])), 0.0]
    )
    ask_hi = np.array(
        [
            max(hi[0], min(hi[0] + margin, f_hi[0])),
            max(hi[1], min(hi[1] + margin, f_hi[1])),
            max(hi[2], min(hi[2] + margin, show.limits.max_altitude_m)),
        ]
    )
    hull = _xy_hull(pos)
    fence_margin = _polygon_margin_m(hull, gf.polygon_en_m)
    site = show.site
    corners = []
    for e, n in (
        (ask_lo[0], ask_lo[1]),
        (ask_hi[0], ask_lo[1]),
        (ask_hi[0], ask_hi[1]),
        (ask_lo[0], ask_hi[1]),
    ):
        lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, site.lat_deg, site.lon_deg, site.alt_amsl_m)
        corners.append({"lat_deg": round(float(lat), 7), "lon_deg": round(float(lon), 7)})
    size = ask_hi - ask_lo
    return {
        "occupied_m": {
            "east_m": [_r(lo[0], 2), _r(hi[0], 2)],
            "north_m": [_r(lo[1], 2), _r(hi[1], 2)],
            "up_m": [_r(lo[2], 2), _r(hi[2], 2)],
        },
        "margin_m": _r(margin, 2),
        "failsafe_reaction_s": FAILSAFE_REACTION_S,
        "requested_m": {
            "east_m": [_r(ask_lo[0], 2), _r(ask_hi[0], 2)],
            "north_m": [_r(ask_lo[1], 2), _r(ask_hi[1], 2)],
            "up_m": [_r(ask_lo[2], 2), _r(ask_hi[2], 2)],
        },
        "size_m": {"east_m": _r(size[0], 1), "north_m": _r(size[1], 1), "up_m": _r(size[2], 1)},
        "ceiling_amsl_m": _r(site.alt_amsl_m + ask_hi[2], 1),
        "corners_wgs84": corners,
        "geofence": {
            "kind": gf.kind,
            "polygon_en_m": [[float(e), float(n)] for e, n in gf.polygon_en_m],
            "min_altitude_m": gf.min_altitude_m,
            "max_altitude_m": gf.max_altitude_m,
        },
        "geofence_margin_m": _r(fence_margin, 2),
        "ceiling_margin_m": _r(show.limits.max_altitude_m - hi[2], 2),
    }


def _battery(show: Any, duration_s: float) -> dict:
    flight = float(show.report.flight_time_s)
    margin = flight - duration_s
    required = duration_s / (1.0 - BATTERY_RESERVE_PCT / 100.0)
    return {
        "flight_time_s": _r(flight, 1),
        "flight_time_min": _r(flight / 60.0, 1),
        "duration_s": _r(duration_s, 1),
        "margin_s": _r(margin, 1),
        "margin_min": _r(margin / 60.0, 1),
        "margin_pct": _r(100.0 * margin / flight, 1),
        "reserve_pct": BATTERY_RESERVE_PCT,
        "required_flight_time_s": _r(required, 1),
        "required_flight_time_min": _r(required / 60.0, 1),
    }


def wind_series(wind: Mapping[str, Any]) -> dict[str, list[float]]:
    """Per-run figures of the sensitivity dict: closest approach, largest deviation from the
    plan, largest arrival error (over every transition), each a list over the runs."""
    out: dict[str, list[float]] = {}

    def floats(v: Any) -> list[float] | None:
        if isinstance(v, list | tuple) and v and all(isinstance(x, int | float) for x in v):
            return [float(x) for x in v]
        return None

    for key in ("min_separation_m", "max_deviation_m"):
        part = wind.get(key)
        vals = floats(part.get("per_run")) if isinstance(part, Mapping) else None
        if vals:
            out[key] = vals
    arrivals = wind.get("arrival_error_m")
    if isinstance(arrivals, list) and arrivals:
        per = [floats(a.get("per_run_max_m")) for a in arrivals if isinstance(a, Mapping)]
        per = [p for p in per if p]
        if per and len({len(p) for p in per}) == 1:
            out["arrival_error_m"] = [float(x) for x in np.max(np.asarray(per), axis=0)]
    return out


def _wind_figures(wind: Mapping[str, Any], show: Any) -> dict:
    """The few wind figures the memo quotes, from the sensitivity stage's dict."""
    limit = show.limits.min_separation_m
    settings = wind.get("settings") if isinstance(wind.get("settings"), Mapping) else {}
    series = wind_series(wind)
    seps = series.get("min_separation_m")
    runs = settings.get("runs", len(seps) if seps else 0)
    out: dict[str, Any] = {
        "runs": int(runs),
        "max_force_ms2": _r(settings.get("max_force_ms2", show.wind.max_force_ms2), 3),
        "gust_s": _r(settings.get("gust_s", show.wind.gust_s), 2),
        "seed": int(settings.get("seed", show.wind.seed)),
        "limit_m": limit,
        "available": bool(seps),
    }
    for key, name in (
        ("min_separation_m", "min_separation_m"),
        ("max_deviation_m", "max_deviation_m"),
        ("arrival_error_m", "arrival_error_m"),
    ):
        vals = series.get(key)
        if vals:
            arr = np.asarray(vals)
            out[name] = {
                "min": _r(arr.min(), 3),
                "p05": _r(np.percentile(arr, 5), 3),
                "median": _r(np.median(arr), 3),
                "p95": _r(np.percentile(arr, 95), 3),
                "max": _r(arr.max(), 3),
            }
        else:
            out[name] = None
    if seps:
        below = int((np.asarray(seps) < limit).sum())
        out["runs_below_limit"] = below
        out["runs_below_limit_pct"] = _r(100.0 * below / len(seps), 1)
    else:
        out["runs_below_limit"] = None
        out["runs_below_limit_pct"] = None
    worst = wind.get("worst")
    if isinstance(worst, Mapping) and "drone_ids" in worst:
        out["worst"] = {
            "drones": [int(d) for d in worst["drone_ids"]],
            "t_s": _r(worst.get("t_s"), 1),
            "distance_m": _r(worst.get("distance_m"), 3),
        }
    return out


def _mission_figures(missions: Sequence[DroneMission], show: Any) -> dict:
    try:  # the mission stage's own count, where it has one
        from ..mission import mission_stats  # type: ignore[attr-defined]

        stats = dict(mission_stats(missions))
    except (ImportError, AttributeError):
        stats = {}
    counts = [len(m.items) for m in missions]
    if "mission_items_max" not in stats:
        stats["mission_items_max"] = max(counts, default=0)
    if "mission_items_total" not in stats:
        stats["mission_items_total"] = sum(counts)
    if "networks" not in stats:
        nets: dict[int, list[int]] = {}
        for m in missions:
            nets.setdefault(int(m.network), []).append(int(m.sysid))
        stats["networks"] = [
            {"network": k, "drones": len(v), "sysids": [min(v), max(v)]}
            for k, v in sorted(nets.items())
        ]
    return jsonable(stats)


def network_count(networks: Any) -> int:
    """``networks`` as a count, whether the mission stage gave a list or a number."""
    if isinstance(networks, int):
        return networks
    if isinstance(networks, list | tuple):
        return len(networks)
    return 0


def _autopilot(show: Any, spread: Sequence[Any]) -> dict:
    """The model the timing rests on, the parameter sheet it assumes, and every autopilot
    of the spread flying the missions."""
    from ..autopilot.params import to_sheet
    from ..moves import DELAY_RESERVE_S, SPREAD_DEVIATION_M, copter_params
    from ..validate import DISPLAY_LATE_MAX_S

    px4 = show.mission.dialect == "px4"
    return {
        "model": "ArduCopter 4.5 AUTO (Copter-4.5.5 source; the SCurve legs are the same in 4.6)",
        "verified": not px4,
        "note": (
            "PX4 missions are timed on ArduCopter's model: their timing is unverified against "
            "PX4's own controller"
            if px4
            else "every leg flown from rest as SCurve builds it, speeds in force when it is built"
        ),
        "params": to_sheet(copter_params(show)),
        "delay_reserve_s": DELAY_RESERVE_S,
        "display_late_max_s": DISPLAY_LATE_MAX_S,
        "deviation_max_m": SPREAD_DEVIATION_M,
        "spread": [
            {
                "corner": c.corner,
                "min_separation_m": _r(c.min_separation_m, 3),
                "violations": c.violations,
                "delays_missed": c.delays_missed,
                "least_delay_spare_s": _r(c.least_delay_spare_s, 3),
                "display_late_s": _r(c.display_late_s, 3),
                "max_deviation_m": _r(c.max_deviation_m, 3),
            }
            for c in spread
        ],
    }


# ---------------------------------------------------------------- the whole summary


def summarize(
    show: Any,
    displays: Sequence[DisplayFormation],
    choreo: Choreography,
    check_planned: ValidationResult,
    check_flown: ValidationResult,
    missions: Sequence[DroneMission],
    wind: Mapping[str, Any],
    stage_timings: Mapping[str, float],
    spread: Sequence[Any] = (),
) -> dict:
    """report.json as a dict: JSON-ready (no NaN), with a ``version`` and a recommendation.
    ``spread``: the missions flown by every autopilot of the parameter spread
    (``mission.spread_check``)."""
    traj = choreo.trajectories
    n = int(len(choreo.launch_positions))
    duration = float(traj.t[-1]) if len(traj.t) else 0.0
    holds = {d.name: d.hold_s for d in show.displays}
    lim = show.limits
    limits = {
        "min_separation_m": lim.min_separation_m,
        "max_speed_h_ms": lim.max_speed_h_ms,
        "max_speed_v_ms": lim.max_speed_v_ms,
        "max_accel_ms2": lim.max_accel_ms2,
        "max_altitude_m": lim.max_altitude_m,
    }
    planned = _safety(check_planned)
    flown = _safety(check_flown)
    flown["duration_s"] = _r(duration, 2)
    s: dict[str, Any] = {
        "version": REPORT_VERSION,
        "show": show.name,
        "config_sha256": config_sha256(show.raw),
        "start_utc": show.timing.start_utc.strftime("%Y-%m-%dT%H:%M:%SZ"),
        "site": {
            "lat_deg": show.site.lat_deg,
            "lon_deg": show.site.lon_deg,
            "alt_amsl_m": show.site.alt_amsl_m,
            "heading_deg": show.site.heading_deg,
        },
        "firmware": show.mission.dialect,
        "drone_count": n,
        "launch_area_m2": _r(show.launch.area_m2, 1),
        "launch": {
            "rows": show.launch.rows,
            "cols": show.launch.cols,
            "spacing_m": show.launch.spacing_m,
            "takeoff_altitude_m": show.launch.takeoff_altitude_m,
            "takeoff_layers": show.launch.takeoff_layers,
            "landing": show.launch.landing,
        },
        "formation_spacing_m": _r(show.formation_spacing_m, 3),
        "displays": [_display_entry(d, n, holds.get(d.formation.name)) for d in displays],
        **{k: v for k, v in planned.items()},
        "duration_s": _r(duration, 2),
        "duration_min": _r(duration / 60.0, 1),
        "segments": [
            {
                "name": g.name,
                "kind": g.kind,
                "t_start_s": _r(g.t_start_s, 2),
                "t_end_s": _r(g.t_end_s, 2),
            }
            for g in traj.segments
        ],
        "transitions": [_transition_entry(tr) for tr in choreo.transitions],
        "choreography": {
            "objective": show.choreography.objective,
            "planner": show.choreography.planner,
            "sample_s": show.choreography.sample_s,
        },
        "flown": flown,
        "limits": limits,
        "mission_capacity_items": show.mission.capacity_items,
        "violations_listed_max": VIOLATIONS_LISTED_MAX,
        "airspace": _airspace(show, choreo),
        "battery": _battery(show, duration),
        "wind": jsonable(dict(wind)),
        "wind_figures": _wind_figures(wind, show),
        "stage_s": {k: _r(v, 2) for k, v in stage_timings.items()},
    }
    s.update(_mission_figures(missions, show))
    s["network_count"] = network_count(s["networks"])
    s["autopilot"] = _autopilot(show, spread)
    s["margins"] = {"planned": _margins(planned, limits), "flown": _margins(flown, limits)}
    s["recommendation"] = recommend(s)
    return jsonable(s)


# ---------------------------------------------------------------- the rehearsal's tolerances


def rehearsal_settings(show: Any) -> dict[str, Any]:
    """show.yaml's rehearsal tolerances as report.json keeps them (its ``rehearsal`` key), so
    that a rehearsal of the built folder judges by the show's own numbers (``read_report``)."""
    reh = show.rehearsal
    return {
        "max_deviation_m": reh.max_deviation_m,
        "arrival_tolerance_m": reh.arrival_tolerance_m,
        "min_separation_m": reh.min_separation_m
        if reh.min_separation_m is not None
        else show.limits.min_separation_m,
    }
