"""Safety checks on timed trajectories, independent of how they were made.

Trajectories are piecewise linear between keyframes (that is what the missions encode and
what the autopilot is asked to fly), so every check is exact on that model:

- separation in continuous time: for every keyframe interval, the exact closest approach of
  each pair of linear segments; candidate pairs come from a KD-tree (scipy cKDTree) on the
  interval's midpoints, searched within the reporting radius plus the largest displacement
  of the interval (no pair outside it can come closer), never all pairs;
- horizontal and vertical chord speed between keyframes, and 3-D acceleration as the second
  divided difference at each keyframe (the show starts and ends at rest);
- ceiling, minimum altitude and the geofence polygon (keyframes, plus the crossing of polygon
  edges between keyframes when the polygon is not convex).

Drones standing on or climbing straight out of their own launch/landing slot (z ≈ 0 at the
start of a takeoff segment or the end of a landing segment, horizontally in that slot's
column) are exempt from the minimum altitude, and a pair of such drones from the separation
check: they are at least the launch grid spacing apart and cannot close in.

Violations name 1-based drone ids (as in files and messages), the time and the value; one
violation per drone (or pair) and kind, at its worst. ``min_separation_at`` holds 0-based
drone indices, like every array.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.path import Path as PolygonPath
from scipy.spatial import cKDTree

from .config import Limits
from .model import Segment, Trajectories, ValidationResult, Violation

#: A drone this close to z = 0 is on the ground.
GROUND_Z_M = 0.05
#: A drone this close horizontally to its slot is in the slot's column.
COLUMN_TOL_M = 0.01
#: Numerical noise allowed on kinematic limits: relative and absolute.
REL_TOL = 1e-6
ABS_TOL = 1e-9
#: Separation is reported exactly for pairs closer than this multiple of the limit.
REPORT_RADIUS_FACTOR = 2.0
#: Per chunk of drones, about this many keyframe values are processed at once.
CHUNK_VALUES = 3_000_000


def _chunk_rows(k: int) -> int:
    return max(1, CHUNK_VALUES // max(3 * k, 1))


def _over(value: float | np.ndarray, limit: float) -> np.ndarray | bool:
    return value > limit * (1.0 + REL_TOL) + ABS_TOL


# ---------------------------------------------------------------- ground exemption


class _Ground:
    """Which drones are in their own launch/landing column, per takeoff/landing segment."""

    def __init__(self, traj: Trajectories) -> None:
        self.p = traj.positions
        k_count = len(traj.t)
        self.seg_of_key = np.full(k_count, -1, dtype=np.int64)
        self.segs: list[tuple[Segment, np.ndarray, np.ndarray]] = []
        for seg in traj.segments:
            if seg.kind not in ("takeoff", "landing"):
                continue
            k_ref = seg.k_start if seg.kind == "takeoff" else seg.k_end
            if not (0 <= seg.k_start <= seg.k_end < k_count):
                continue
            ref = np.asarray(self.p[:, k_ref], dtype=np.float64)
            grounded = np.abs(ref[:, 2]) <= GROUND_Z_M
            self.segs.append((seg, grounded, ref[:, :2]))
        # interval k (keyframes k, k+1) -> index into self.segs, or -1
        self.seg_of_interval = np.full(max(k_count - 1, 0), -1, dtype=np.int64)
        for idx, (seg, _, _) in enumerate(self.segs):
            self.seg_of_interval[seg.k_start : seg.k_end] = idx
            self.seg_of_key[seg.k_start : seg.k_end + 1] = idx

    def in_column(self, idx: int, k: int, rows: slice | np.ndarray = slice(None)) -> np.ndarray:
        _, grounded, xy = self.segs[idx]
        d = np.asarray(self.p[rows, k, :2], dtype=np.float64) - xy[rows]
        return grounded[rows] & ((d**2).sum(axis=-1) <= COLUMN_TOL_M**2)

    def interval_mask(self, k: int) -> np.ndarray | None:
        """(N,) bool: drones exempt over interval k, or None when no drone is."""
        if len(self.seg_of_interval) == 0:
            return None
        idx = int(self.seg_of_interval[k])
        if idx < 0:
            return None
        m = self.in_column(idx, k) & self.in_column(idx, k + 1)
        return m if m.any() else None

    def key_mask(self, k0: int, k1: int, rows: slice) -> np.ndarray:
        """(rows, k1-k0) bool: keyframes where a drone is exempt from the minimum altitude."""
        n = len(range(*rows.indices(self.p.shape[0])))
        out = np.zeros((n, k1 - k0), dtype=bool)
        for idx, (seg, _, _) in enumerate(self.segs):
            lo, hi = max(seg.k_start, k0), min(seg.k_end, k1 - 1)
            for k in range(lo, hi + 1):
                out[:, k - k0] |= self.in_column(idx, k, rows)
        return out


# ---------------------------------------------------------------- separation


def _closest_approach(
    a: np.ndarray, d: np.ndarray, i: np.ndarray, j: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact minimum distance and its interval fraction u for pairs moving linearly a + u·d."""
    # one coordinate at a time: gathers of contiguous columns and flat arithmetic (about
    # twice as fast as (M, 3) temporaries and einsum for the millions of pairs of a big show)
    ac = a.T if a.flags.f_contiguous else np.ascontiguousarray(a.T)
    dc = d.T if d.flags.f_contiguous else np.ascontiguousarray(d.T)
    dd = np.zeros(len(i))
    rd = np.zeros(len(i))
    r00 = np.zeros(len(i))
    for c in range(3):
        r0 = ac[c][i] - ac[c][j]
        dr = dc[c][i] - dc[c][j]
        dd += dr * dr
        rd += r0 * dr
        r00 += r0 * r0
    u = np.zeros_like(dd)
    np.divide(-rd, dd, out=u, where=dd > 0.0)
    np.clip(u, 0.0, 1.0, out=u)
    # |r0 + u dr|² = |r0|² + 2u r0·dr + u²|dr|², never below 0 through rounding
    d2 = r00 + u * (2.0 * rd + u * dd)
    return np.sqrt(np.maximum(d2, 0.0)), u


_EMPTY = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0))


def _interval_pairs(
    traj: Trajectories,
    radius_m: float,
    exempt_ground: bool = True,
    intervals: tuple[int, int] | None = None,
):
    """Per keyframe interval: (i, j, t_s, distance_m) of the pairs closer than ``radius_m``.

    Exact closest approach for linear motion between keyframes; candidates from a KD-tree
    on the interval's midpoints within radius + the interval's largest displacement.
    ``intervals``: only intervals k0..k1-1 (default all).
    """
    p = traj.positions
    t = np.asarray(traj.t, dtype=np.float64)
    n, k_count = p.shape[0], p.shape[1]
    if n < 2:
        return
    if k_count == 1:
        a = np.asarray(p[:, 0], dtype=np.float64)
        pairs = cKDTree(a).query_pairs(radius_m, output_type="ndarray")
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            dist, _ = _closest_approach(a, np.zeros_like(a), i, j)
            keep = dist < radius_m
            yield i[keep], j[keep], np.full(int(keep.sum()), t[0]), dist[keep]
        return
    ground = _Ground(traj) if exempt_ground else None
    seg_of_interval = ground.seg_of_interval if ground is not None else None
    k_lo, k_hi = intervals if intervals is not None else (0, k_count - 1)
    for k in range(k_lo, k_hi):
        a = np.asarray(p[:, k], dtype=np.float64)
        d = np.asarray(p[:, k + 1], dtype=np.float64) - a
        step2 = np.einsum("ij,ij->i", d, d)
        same_seg = seg_of_interval is None or k == 0 or seg_of_interval[k] == seg_of_interval[k - 1]
        # A standstill repeats the previous interval's end state, already checked at u = 1.
        if k > 0 and same_seg and not step2.any():
            continue
        reach = float(np.sqrt(step2.max()))
        mid = a + 0.5 * d
        # sliding-midpoint tree: builds several times faster, same exact pairs
        tree = cKDTree(mid, balanced_tree=False, compact_nodes=False)
        pairs = tree.query_pairs(radius_m + reach, output_type="ndarray")
        del tree, mid
        if len(pairs) == 0:
            continue
        i, j = pairs[:, 0], pairs[:, 1]
        if ground is not None:
            ex = ground.interval_mask(k)
            if ex is not None:
                keep = ~(ex[i] & ex[j])
                i, j = i[keep], j[keep]
        dist, u = _closest_approach(a, d, i, j)
        keep = dist < radius_m
        if keep.any():
            yield i[keep], j[keep], t[k] + u[keep] * (t[k + 1] - t[k]), dist[keep]


def separation_pairs(
    traj: Trajectories, radius_m: float, *, exempt_ground: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every pair's closest approach below ``radius_m``, one row per pair and keyframe interval.

    Returns (i, j, t_s, distance_m) with 0-based drone indices i < j. Exact for piecewise
    linear motion; candidates come from a KD-tree per interval, never all pairs.
    """
    parts = list(_interval_pairs(traj, radius_m, exempt_ground))
    if not parts:
        return _EMPTY
    i, j, ts, ds = (np.concatenate([q[c] for q in parts]) for c in range(4))
    return i.astype(np.int64), j.astype(np.int64), ts, ds


def _search_radius(traj: Trajectories, limit_m: float) -> float:
    """How far pairs are searched for the closest approach: up to REPORT_RADIUS_FACTOR x the
    limit, but no farther than the closest pair of a hold (drones standing still, never
    exempt): the show's closest approach is at most that, so a smaller radius still finds it
    exactly, and every breach of the limit. Fewer candidate pairs in every interval."""
    cap = REPORT_RADIUS_FACTOR * limit_m
    p = traj.positions
    if p.shape[0] < 2:
        return cap
    best = math.inf
    for seg in traj.segments:
        if seg.kind != "hold" or not 0 <= seg.k_start <= seg.k_end < p.shape[1]:
            continue
        k = (seg.k_start + seg.k_end) // 2
        pts = np.asarray(p[:, k], dtype=np.float64)
        tree = cKDTree(pts, balanced_tree=False, compact_nodes=False)
        d, _ = tree.query(pts, k=2, distance_upper_bound=min(best, cap) * 1.01 + 1e-9)
        near = d[:, 1][np.isfinite(d[:, 1])]
        if len(near):
            best = min(best, float(near.min()))
    if not math.isfinite(best):
        return cap
    return float(min(cap, max(limit_m, best * (1.0 + 1e-9) + 1e-9)))


#: From this many drone-keyframes the separation scan is shared between forked workers.
PARALLEL_MIN_VALUES = 500_000


def _scan_separation(
    traj: Trajectories, radius_m: float, limit_m: float
) -> tuple[tuple[float, int, int, float] | None, tuple[np.ndarray, ...]]:
    """The closest approach below ``radius_m`` (d, i, j, t) and every pair's worst breach of
    ``limit_m`` (i, j, t, d arrays, one row per pair), in memory bounded by the breaches.

    A large show's keyframe intervals are split between the cores (``showgen.parallel``):
    the earliest closest approach and each pair's earliest worst breach win, as in one pass.
    """
    from .parallel import fork_map, split, workers

    n, k_count = traj.positions.shape[0], traj.positions.shape[1]
    parts = workers() if n * k_count >= PARALLEL_MIN_VALUES and k_count > 2 else 1
    ranges = split(k_count - 1, parts) if k_count > 1 else [(0, 0)]
    results = fork_map(_scan_part, (traj, radius_m, limit_m), ranges)
    best: tuple[float, int, int, float] | None = None
    acc: list[tuple[np.ndarray, ...]] = []
    for b, breaches in results:
        if b is not None and (best is None or b[0] < best[0]):
            best = b
        if len(breaches[0]):
            acc.append(breaches)
    return best, (_compact(acc, n) if acc else _EMPTY)


def _scan_part(
    payload: tuple[Trajectories, float, float], intervals: tuple[int, int]
) -> tuple[tuple[float, int, int, float] | None, tuple[np.ndarray, ...]]:
    """_scan_separation over keyframe intervals k0..k1-1."""
    traj, radius_m, limit_m = payload
    n = traj.positions.shape[0]
    best: tuple[float, int, int, float] | None = None
    acc: list[tuple[np.ndarray, ...]] = []
    rows = 0
    for i, j, ts, ds in _interval_pairs(traj, radius_m, intervals=intervals):
        w = int(np.argmin(ds))
        if best is None or ds[w] < best[0]:
            best = (float(ds[w]), int(i[w]), int(j[w]), float(ts[w]))
        bad = ds < limit_m - 1e-9
        if bad.any():
            acc.append((i[bad], j[bad], ts[bad], ds[bad]))
            rows += int(bad.sum())
            if rows > 1_000_000:  # compact: keep each pair's worst so far
                acc = [_compact(acc, n)]
                rows = len(acc[0][0])
    return best, (_compact(acc, n) if acc else _EMPTY)


def _compact(parts: list[tuple[np.ndarray, ...]], n: int) -> tuple[np.ndarray, ...]:
    i, j, ts, ds = (np.concatenate([q[c] for q in parts]) for c in range(4))
    keep = _worst_per_key(i.astype(np.int64) * n + j, ds, larger_is_worse=False)
    return i[keep], j[keep], ts[keep], ds[keep]


def _worst_per_key(keys: np.ndarray, values: np.ndarray, larger_is_worse: bool) -> np.ndarray:
    """Indices of the worst value for each distinct key."""
    if len(keys) == 0:
        return np.zeros(0, dtype=np.int64)
    v = -values if larger_is_worse else values
    order = np.lexsort((v, keys))
    first = np.ones(len(order), dtype=bool)
    first[1:] = keys[order][1:] != keys[order][:-1]
    return order[first]


# ---------------------------------------------------------------- geofence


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


# ---------------------------------------------------------------- the validator


def validate(traj: Trajectories, limits: Limits, *, at_rest: bool = True) -> ValidationResult:
    """Check separation, speeds, acceleration, ceiling, minimum altitude and geofence.

    ``at_rest``: the drones stand still before the first and after the last keyframe (true
    of a whole show, and of a single move between holds).
    """
    p = traj.positions
    t = np.asarray(traj.t, dtype=np.float64)
    n, k_count = p.shape[0], p.shape[1]
    violations: list[Violation] = []
    ground = _Ground(traj)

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
    gf = limits.geofence
    poly = np.asarray(gf.polygon_en_m, dtype=np.float64)
    poly_path = PolygonPath(poly)
    convex = _polygon_is_convex(poly)
    ceiling = min(limits.max_altitude_m, gf.max_altitude_m)
    chunk = _chunk_rows(k_count)
    for i0 in range(0, n, chunk):
        rows = slice(i0, min(i0 + chunk, n))
        ids = np.arange(rows.start, rows.stop)
        q = np.asarray(p[rows], dtype=np.float64)
        z = q[..., 2]
        if k_count >= 2:
            v = np.diff(q, axis=1) / dt[None, :, None]
            vh = np.hypot(v[..., 0], v[..., 1])
            vv = np.abs(v[..., 2])
            for kind, arr, lim in (
                ("speed_h", vh, limits.max_speed_h_ms),
                ("speed_v", vv, limits.max_speed_v_ms),
            ):
                _track(worst, per_drone, kind, arr, lim, ids, t[:-1])
            if at_rest:
                zero = np.zeros((q.shape[0], 1, 3))
                vx = np.concatenate([zero, v, zero], axis=1)
                dts = np.concatenate([[dt[0]], dt, [dt[-1]]])
                tk = t
            else:
                vx, dts, tk = v, dt, t[1:-1]
            del v
            if vx.shape[1] >= 2:
                acc = np.diff(vx, axis=1) / (0.5 * (dts[:-1] + dts[1:]))[None, :, None]
                am = np.sqrt(np.einsum("ijk,ijk->ij", acc, acc))
                _track(worst, per_drone, "accel", am, limits.max_accel_ms2, ids, tk)
            del vx
        _track(worst, per_drone, "ceiling", z, ceiling, ids, t)
        # minimum altitude, except drones in their own slot column during takeoff/landing
        low = z < gf.min_altitude_m - 1e-9
        if low.any():
            low &= ~ground.key_mask(0, k_count, rows)
            r, c = np.nonzero(low)
            if len(r):
                per_drone["altitude"].append((ids[r], z[r, c], t[c]))
        # geofence: keyframes inside the polygon (boundary within 1 mm counts as inside)
        xy = q[..., :2].reshape(-1, 2)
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
            a = q[:, :-1, :2].reshape(-1, 2)
            b = q[:, 1:, :2].reshape(-1, 2)
            cross = _segments_cross_edges(a, b, poly)
            if cross.any():
                idx = np.nonzero(cross)[0]
                r, c = np.divmod(idx, k_count - 1)
                per_drone["geofence"].append((ids[r], np.zeros(len(idx)), t[c]))
        del q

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
                gf.min_altitude_m,
                f"drone {drone + 1} is at {value:.2f} m at t = {when:.2f} s, below the "
                f"minimum altitude {gf.min_altitude_m:g} m",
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

    # --- separation in continuous time
    lim = limits.min_separation_m
    radius = _search_radius(traj, lim)
    best, (bi, bj, bt, bd) = _scan_separation(traj, radius, lim)
    tries = 0
    while best is None and n >= 2 and tries < 4:  # nobody within the radius: widen it
        radius *= 4.0
        tries += 1
        best, (bi, bj, bt, bd) = _scan_separation(traj, radius, lim)
    if best is not None:
        min_sep, at = best[0], (best[1], best[2], best[3])
    else:
        min_sep, at = math.inf, (0, 0, 0.0)
    for r in np.argsort(bd, kind="stable"):
        a_id, b_id = int(bi[r]) + 1, int(bj[r]) + 1
        violations.append(
            Violation(
                "separation",
                (a_id, b_id),
                float(bt[r]),
                float(bd[r]),
                lim,
                f"drones {a_id} and {b_id} come {bd[r]:.2f} m apart at "
                f"t = {bt[r]:.2f} s (limit {lim:g} m)",
            )
        )
    violations.sort(key=_severity)
    return ValidationResult(
        min_separation_m=min_sep,
        min_separation_at=at,
        max_speed_h_ms=float(max_h),
        max_speed_v_ms=float(max_v),
        max_accel_ms2=float(max_a),
        max_altitude_m=float(max_z),
        violations=tuple(violations),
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
    rows = _worst_per_key(drones, values, larger_is_worse)
    return [(int(drones[r]), float(values[r]), float(times[r])) for r in rows]


_KIND_ORDER = {"separation": 0, "geofence": 1, "ceiling": 2, "altitude": 3, "time": 4}


def _severity(v: Violation) -> tuple[int, float]:
    """Separation first (closest pair first), then the rest by how far over the limit."""
    if v.kind == "separation":
        return (0, v.value)
    ratio = v.value / v.limit if v.limit else v.value
    if v.kind == "altitude":
        ratio = -v.value
    return (_KIND_ORDER.get(v.kind, 5), -ratio)


def describe(result: ValidationResult) -> str:
    """One line: the worst violation (drones, time, value) and how many more; or that it is safe."""
    if result.ok:
        a, b, t = result.min_separation_at
        if math.isfinite(result.min_separation_m):
            return (
                f"safe: closest approach {result.min_separation_m:.2f} m "
                f"(drones {a + 1} and {b + 1} at t = {t:.2f} s)"
            )
        return "safe: no two drones come near each other"
    worst = result.violations[0]
    more = len(result.violations) - 1
    tail = f", and {more} more violation{'s' if more != 1 else ''}" if more else ""
    return f"unsafe: {worst.message}{tail}"


def summary_text(result: ValidationResult, limits: Limits) -> str:
    """A short multi-line summary for ``showgen validate``."""
    a, b, t = result.min_separation_at
    sep = (
        f"{result.min_separation_m:.2f} m (drones {a + 1} and {b + 1} at t = {t:.2f} s)"
        if math.isfinite(result.min_separation_m)
        else "no pair within reach"
    )
    lines = [
        f"min separation  {sep}; limit {limits.min_separation_m:g} m",
        f"max speed       {result.max_speed_h_ms:.2f} m/s horizontal (limit "
        f"{limits.max_speed_h_ms:g}), {result.max_speed_v_ms:.2f} m/s vertical (limit "
        f"{limits.max_speed_v_ms:g})",
        f"max accel       {result.max_accel_ms2:.2f} m/s² (limit {limits.max_accel_ms2:g})",
        f"max altitude    {result.max_altitude_m:.2f} m (ceiling {limits.max_altitude_m:g} m)",
    ]
    if result.ok:
        lines.append("result          SAFE: no violations")
    else:
        kinds: dict[str, int] = {}
        for v in result.violations:
            kinds[v.kind] = kinds.get(v.kind, 0) + 1
        counts = ", ".join(f"{c} {k}" for k, c in kinds.items())
        lines.append(f"result          UNSAFE: {len(result.violations)} violations ({counts})")
        for v in result.violations[:5]:
            lines.append(f"  - {v.message}")
        if len(result.violations) > 5:
            lines.append(f"  ... and {len(result.violations) - 5} more")
    return "\n".join(lines)


# ---------------------------------------------------------------- the parameter spread

#: A display may be reached at most this late by any autopilot of the spread (s).
DISPLAY_LATE_MAX_S = 0.5


def spread_failures(show: Any, spread: Sequence[Any]) -> list[str]:
    """One line per corner of the parameter spread that breaks the show: separation under
    the limit, an absolute NAV_DELAY reached late (it would wait a day), a display reached
    more than DISPLAY_LATE_MAX_S late."""
    out = []
    limit = show.limits.min_separation_m
    for c in spread:
        why = []
        if c.min_separation_m < limit:
            a, b, t = c.min_separation_at
            why.append(
                f"drones {a + 1} and {b + 1} come {c.min_separation_m:.2f} m apart at "
                f"t = {t:.1f} s (limit {limit:g} m)"
            )
        if c.delays_missed:
            why.append(f"{c.delays_missed} absolute NAV_DELAYs reached after their second")
        if c.display_late_s > DISPLAY_LATE_MAX_S:
            why.append(f"a display reached {c.display_late_s:.2f} s late")
        if why:
            out.append(f"autopilot {c.corner}: " + "; ".join(why))
    return out
