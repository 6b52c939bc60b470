"""Separation in continuous time: the exact closest approach of every near pair.

Trajectories are piecewise linear between keyframes; for every keyframe interval the pairs
come from a KD-tree (scipy cKDTree) on the interval's midpoints, searched within the
reporting radius plus the largest displacement of the interval (no pair outside it can come
closer), never all pairs.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ..model import Trajectories, Violation
from .ground import Ground

#: Separation is reported exactly for pairs closer than this multiple of the limit.
REPORT_RADIUS_FACTOR = 2.0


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
    ground = Ground(traj) if exempt_ground else None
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


def search_radius(traj: Trajectories, limit_m: float) -> float:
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


def check_separation(
    traj: Trajectories, limit_m: float, *, parallel_min_values: int
) -> tuple[float, tuple[int, int, float], list[Violation]]:
    """The show's closest approach (m), where it is (i, j 0-based, t s), and one violation
    per pair that comes closer than ``limit_m``, closest first.

    From ``parallel_min_values`` drone-keyframes the scan is shared between the cores."""
    n = traj.positions.shape[0]
    radius = search_radius(traj, limit_m)
    best, (breach_i, breach_j, breach_t, breach_d) = scan_separation(
        traj, radius, limit_m, parallel_min_values
    )
    tries = 0
    while best is None and n >= 2 and tries < 4:  # nobody within the radius: widen it
        radius *= 4.0
        tries += 1
        best, (breach_i, breach_j, breach_t, breach_d) = scan_separation(
            traj, radius, limit_m, parallel_min_values
        )
    if best is not None:
        min_sep, at = best[0], (best[1], best[2], best[3])
    else:
        min_sep, at = math.inf, (0, 0, 0.0)
    violations = []
    # one violation per pair that breaks the limit (its worst breach), closest first
    for r in np.argsort(breach_d, kind="stable"):
        a_id, b_id = int(breach_i[r]) + 1, int(breach_j[r]) + 1
        violations.append(
            Violation(
                "separation",
                (a_id, b_id),
                float(breach_t[r]),
                float(breach_d[r]),
                limit_m,
                f"drones {a_id} and {b_id} come {breach_d[r]:.2f} m apart at "
                f"t = {breach_t[r]:.2f} s (limit {limit_m:g} m)",
            )
        )
    return min_sep, at, violations


def scan_separation(
    traj: Trajectories, radius_m: float, limit_m: float, parallel_min_values: int
) -> tuple[tuple[float, int, int, float] | None, tuple[np.ndarray, ...]]:
    """The closest approach below ``radius_m`` (d, i, j, t) and every pair's worst breach of
    ``limit_m`` (i, j, t, d arrays, one row per pair), in memory bounded by the breaches.

    From ``parallel_min_values`` drone-keyframes, the keyframe intervals are split between
    the cores (``showgen.parallel``): the earliest closest approach and each pair's earliest
    worst breach win, as in one pass.
    """
    from ..parallel import fork_map, split, workers

    n, k_count = traj.positions.shape[0], traj.positions.shape[1]
    parts = workers() if n * k_count >= parallel_min_values and k_count > 2 else 1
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
    """scan_separation over keyframe intervals k0..k1-1."""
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
    keep = worst_per_key(i.astype(np.int64) * n + j, ds, larger_is_worse=False)
    return i[keep], j[keep], ts[keep], ds[keep]


def worst_per_key(keys: np.ndarray, values: np.ndarray, larger_is_worse: bool) -> np.ndarray:
    """Indices of the worst value for each distinct key."""
    if len(keys) == 0:
        return np.zeros(0, dtype=np.int64)
    v = -values if larger_is_worse else values
    order = np.lexsort((v, keys))
    first = np.ones(len(order), dtype=bool)
    first[1:] = keys[order][1:] != keys[order][:-1]
    return order[first]
