"""The flight envelope per drone: speeds, acceleration, ceiling, minimum altitude, geofence.

Speeds are the chords between keyframes (horizontal and vertical), the 3-D acceleration the
second divided difference at each keyframe; the geofence is checked at keyframes, plus the
crossing of polygon edges between keyframes when the polygon is not convex.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from matplotlib.path import Path as PolygonPath

from ..config import Limits
from ..model import Trajectories, Violation
from .ground import Ground
from .separation import worst_per_key

#: Numerical noise allowed on kinematic limits: relative and absolute.
REL_TOL = 1e-6
ABS_TOL = 1e-9
#: Per chunk of drones, about this many keyframe values are processed at once.
CHUNK_VALUES = 3_000_000


def _chunk_rows(k: int) -> int:
    return max(1, CHUNK_VALUES // max(3 * k, 1))


def _over(value: float | np.ndarray, limit: float) -> np.ndarray | bool:
    return value > limit * (1.0 + REL_TOL) + ABS_TOL


def _polygon_is_convex(poly: np.ndarray) -> bool:
    e = np.roll(poly, -1, axis=0) - poly
    cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    return bool((cross >= -1e-12).all() or (cross <= 1e-12).all())


def _distance_to_boundary(xy: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance (m) of each point to the polygon's boundary."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    ab = b - a  # (E, 2)
    ap = xy[:, None, :] - a[None, :, :]  # (P, E, 2)
    den = np.maximum((ab * ab).sum(axis=1), 1e-300)
    u = np.clip((ap * ab[None]).sum(axis=2) / den[None], 0.0, 1.0)
    c = ap - u[..., None] * ab[None]
    return np.sqrt((c * c).sum(axis=2)).min(axis=1)


def _segments_cross_edges(a: np.ndarray, b: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """(P,) bool: segment a→b properly crosses some polygon edge."""
    c = poly[None, :, :]
    e = np.roll(poly, -1, axis=0)[None, :, :]
    a = a[:, None, :]
    b = b[:, None, :]

    def orient(p, q, r):
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (
            r[..., 0] - p[..., 0]
        )

    o1, o2 = orient(a, b, c), orient(a, b, e)
    o3, o4 = orient(c, e, a), orient(c, e, b)
    return ((o1 * o2 < 0) & (o3 * o4 < 0)).any(axis=1)


@dataclass(frozen=True)
class Envelope:
    """What the envelope check found: the violations (one per drone and kind, at its worst)
    and the show's largest speeds (m/s), acceleration (m/s²) and altitude (m)."""

    violations: tuple[Violation, ...]
    max_speed_h_ms: float
    max_speed_v_ms: float
    max_accel_ms2: float
    max_altitude_m: float


def check_envelope(traj: Trajectories, limits: Limits, *, at_rest: bool) -> Envelope:
    """Speeds, acceleration, ceiling, minimum altitude and geofence of every drone.

    Keyframe times that do not increase are a "time" violation (the speeds are then taken
    over 1 ns). The drones are processed in chunks of about CHUNK_VALUES keyframe values;
    drones in their own slot column during takeoff and landing (``Ground``) are exempt from
    the minimum altitude. ``at_rest``: the drones stand still before the first and after the
    last keyframe, which the acceleration at the ends then counts.
    """
    positions = traj.positions
    t = np.asarray(traj.t, dtype=np.float64)
    n, k_count = positions.shape[0], positions.shape[1]
    violations: list[Violation] = []
    ground = Ground(traj)

    # --- kinematics and altitude, chunked over drones
    dt = np.diff(t)
    if (dt <= 0).any():
        k = int(np.argmax(dt <= 0))
        violations.append(
            Violation(
                "time",
                (),
                float(t[k]),
                float(dt[k]),
                0.0,
                f"keyframe times do not increase at t = {t[k]:.2f} s (index {k})",
            )
        )
        dt = np.maximum(dt, 1e-9)
    worst = {
        "speed_h": (0.0, -1, 0.0),
        "speed_v": (0.0, -1, 0.0),
        "accel": (0.0, -1, 0.0),
        "ceiling": (-math.inf, -1, 0.0),
    }
    per_drone: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {
        k: [] for k in ("speed_h", "speed_v", "accel", "ceiling", "altitude", "geofence")
    }
    fence = limits.geofence
    poly = np.asarray(fence.polygon_en_m, dtype=np.float64)
    poly_path = PolygonPath(poly)
    convex = _polygon_is_convex(poly)
    ceiling = min(limits.max_altitude_m, fence.max_altitude_m)
    chunk = _chunk_rows(k_count)
    for first in range(0, n, chunk):
        rows = slice(first, min(first + chunk, n))
        ids = np.arange(rows.start, rows.stop)
        part = np.asarray(positions[rows], dtype=np.float64)
        z = part[..., 2]
        if k_count >= 2:
            v = np.diff(part, axis=1) / dt[None, :, None]
            speed_h = np.hypot(v[..., 0], v[..., 1])
            speed_v = np.abs(v[..., 2])
            for kind, arr, lim in (
                ("speed_h", speed_h, limits.max_speed_h_ms),
                ("speed_v", speed_v, limits.max_speed_v_ms),
            ):
                _track(worst, per_drone, kind, arr, lim, ids, t[:-1])
            if at_rest:
                zero = np.zeros((part.shape[0], 1, 3))
                v_ends = np.concatenate([zero, v, zero], axis=1)
                dt_ends = np.concatenate([[dt[0]], dt, [dt[-1]]])
                t_accel = t
            else:
                v_ends, dt_ends, t_accel = v, dt, t[1:-1]
            del v
            if v_ends.shape[1] >= 2:
                acc = np.diff(v_ends, axis=1) / (0.5 * (dt_ends[:-1] + dt_ends[1:]))[None, :, None]
                accel_norm = np.sqrt(np.einsum("ijk,ijk->ij", acc, acc))
                _track(worst, per_drone, "accel", accel_norm, limits.max_accel_ms2, ids, t_accel)
            del v_ends
        _track(worst, per_drone, "ceiling", z, ceiling, ids, t)
        # minimum altitude, except drones in their own slot column during takeoff/landing
        low = z < fence.min_altitude_m - 1e-9
        if low.any():
            low &= ~ground.key_mask(0, k_count, rows)
            r, c = np.nonzero(low)
            if len(r):
                per_drone["altitude"].append((ids[r], z[r, c], t[c]))
        # geofence: keyframes inside the polygon (boundary within 1 mm counts as inside)
        xy = part[..., :2].reshape(-1, 2)
        inside = poly_path.contains_points(xy)
        if not inside.all():
            out_idx = np.nonzero(~inside)[0]
            dist = _distance_to_boundary(xy[out_idx], poly)
            bad = dist > 1e-3
            out_idx, dist = out_idx[bad], dist[bad]
            if len(out_idx):
                r, c = np.divmod(out_idx, k_count)
                per_drone["geofence"].append((ids[r], dist, t[c]))
        if not convex and k_count >= 2:
            seg_from = part[:, :-1, :2].reshape(-1, 2)
            seg_to = part[:, 1:, :2].reshape(-1, 2)
            cross = _segments_cross_edges(seg_from, seg_to, poly)
            if cross.any():
                idx = np.nonzero(cross)[0]
                r, c = np.divmod(idx, k_count - 1)
                per_drone["geofence"].append((ids[r], np.zeros(len(idx)), t[c]))
        del part

    max_h, max_v, max_a = worst["speed_h"][0], worst["speed_v"][0], worst["accel"][0]
    max_z = worst["ceiling"][0] if n else 0.0
    words = {
        "speed_h": ("flies", "m/s horizontally", limits.max_speed_h_ms),
        "speed_v": ("flies", "m/s vertically", limits.max_speed_v_ms),
        "accel": ("accelerates at", "m/s²", limits.max_accel_ms2),
        "ceiling": ("climbs to", "m, above the ceiling", ceiling),
    }
    for kind, (verb, unit, lim) in words.items():
        for drone, value, when in _worst_rows(per_drone[kind], larger_is_worse=True):
            violations.append(
                Violation(
                    kind,
                    (drone + 1,),
                    when,
                    value,
                    lim,
                    f"drone {drone + 1} {verb} {value:.2f} {unit} at t = {when:.2f} s "
                    f"(limit {lim:g})",
                )
            )
    for drone, value, when in _worst_rows(per_drone["altitude"], larger_is_worse=False):
        violations.append(
            Violation(
                "altitude",
                (drone + 1,),
                when,
                value,
                fence.min_altitude_m,
                f"drone {drone + 1} is at {value:.2f} m at t = {when:.2f} s, below the "
                f"minimum altitude {fence.min_altitude_m:g} m",
            )
        )
    for drone, value, when in _worst_rows(per_drone["geofence"], larger_is_worse=True):
        what = f"{value:.2f} m outside" if value > 0 else "across an edge of"
        violations.append(
            Violation(
                "geofence",
                (drone + 1,),
                when,
                value,
                0.0,
                f"drone {drone + 1} is {what} the geofence at t = {when:.2f} s",
            )
        )
    return Envelope(
        violations=tuple(violations),
        max_speed_h_ms=float(max_h),
        max_speed_v_ms=float(max_v),
        max_accel_ms2=float(max_a),
        max_altitude_m=float(max_z),
    )


def _track(
    worst: dict,
    per_drone: dict,
    kind: str,
    arr: np.ndarray,
    limit: float,
    ids: np.ndarray,
    times: np.ndarray,
) -> None:
    """Keep the running maximum of ``arr`` (rows = drones) and each drone's worst excess."""
    if arr.size == 0:
        return
    flat = int(np.argmax(arr))
    r, c = divmod(flat, arr.shape[1])
    if arr[r, c] > worst[kind][0]:
        worst[kind] = (float(arr[r, c]), int(ids[r]), float(times[c]))
    row_max = arr.max(axis=1)
    over = _over(row_max, limit)
    if np.any(over):
        rr = np.nonzero(over)[0]
        cc = arr[rr].argmax(axis=1)
        per_drone[kind].append((ids[rr], row_max[rr], times[cc]))


def _worst_rows(parts: list, larger_is_worse: bool) -> list[tuple[int, float, float]]:
    if not parts:
        return []
    drones = np.concatenate([p[0] for p in parts])
    values = np.concatenate([p[1] for p in parts])
    times = np.concatenate([p[2] for p in parts])
    rows = worst_per_key(drones, values, larger_is_worse)
    return [(int(drones[r]), float(values[r]), float(times[r])) for r in rows]
