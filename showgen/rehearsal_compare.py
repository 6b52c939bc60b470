"""Flown against planned: the figures a rehearsal is judged by (pure; no sockets, no clocks).

Input is telemetry as it arrived (per drone: show-time stamps and show-frame positions)
and the planned trajectories; output is a JSON-ready dict.

- deviation: at each telemetry sample, the distance to the planned position at the same
  show time (the plan linear between its keyframes);
- separation: the flown tracks resampled on a common grid (linear between samples, never
  across a telemetry gap longer than ``gap_s``: a silent drone is not invented), the exact
  closest approach of those piecewise-linear tracks, airborne drones only;
- arrivals: per transition, when each drone first came within ``arrival_tolerance_m`` of its
  planned goal (between the transition's start and the end of the hold that follows).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .model import Trajectories

AIRBORNE_M = 0.5  # below this height a drone is on the ground: the launch grid is what it is
SEPARATION_COVERAGE = 0.9  # separation counts as verified where this share of drones is tracked


def _stretches(grid: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """(from, to) show times of each run of True in ``mask`` over ``grid``, longest first."""
    out = []
    k = 0
    while k < len(mask):
        if mask[k]:
            j = k
            while j + 1 < len(mask) and mask[j + 1]:
                j += 1
            out.append((float(grid[k]), float(grid[j])))
            k = j + 1
        else:
            k += 1
    return sorted(out, key=lambda ab: ab[0] - ab[1])


@dataclass(frozen=True)
class FlownTrack:
    """One drone's telemetry: ``t_s`` (M,) show seconds, ``positions`` (M, 3) show-frame metres."""

    drone_id: int  # 1-based
    t_s: np.ndarray
    positions: np.ndarray
    finished: bool  # landed and disarmed at the end (or mission complete)


def planned_at(plan: Trajectories, drone: int, t_s: np.ndarray) -> np.ndarray:
    """Planned position of drone (0-based) at show times ``t_s``, linear between keyframes."""
    p = plan.positions[drone]
    t = np.clip(t_s, plan.t[0], plan.t[-1])
    return np.stack([np.interp(t, plan.t, p[:, k]) for k in range(3)], axis=1)


def deviation(plan: Trajectories, track: FlownTrack) -> np.ndarray:
    """(M,) metres between each telemetry sample and the plan at the same show time."""
    if len(track.t_s) == 0:
        return np.zeros(0)
    return np.linalg.norm(track.positions - planned_at(plan, track.drone_id - 1, track.t_s), axis=1)


def deviation_by_segment(plan: Trajectories, tracks: list[FlownTrack]) -> list[dict]:
    """The worst deviation within each segment of the show (and after its planned end)."""
    spans = [(seg.name, seg.kind, seg.t_start_s, seg.t_end_s) for seg in plan.segments]
    spans.append(("after the plan", "after", float(plan.t[-1]), np.inf))
    worst = {name: (-1.0, -1, 0.0) for name, *_ in spans}
    for tr in tracks:
        dev = deviation(plan, tr)
        for name, _kind, t0, t1 in spans:
            inside = (tr.t_s >= t0) & (tr.t_s < t1)
            if inside.any():
                k = int(np.argmax(np.where(inside, dev, -1.0)))
                if dev[k] > worst[name][0]:
                    worst[name] = (float(dev[k]), tr.drone_id, float(tr.t_s[k]))
    return [
        {
            "segment": name,
            "kind": kind,
            "max_dev_m": None if worst[name][1] < 0 else worst[name][0],
            "drone": None if worst[name][1] < 0 else worst[name][1],
            "t_s": None if worst[name][1] < 0 else worst[name][2],
        }
        for name, kind, *_ in spans
    ]


def resample(track: FlownTrack, grid: np.ndarray, gap_s: float = 2.0) -> np.ndarray:
    """Track positions on ``grid`` (NaN outside the telemetry's time span or across gaps)."""
    out = np.full((len(grid), 3), np.nan)
    if len(track.t_s) < 2:
        return out
    order = np.argsort(track.t_s)
    t, p = track.t_s[order], track.positions[order]
    inside = (grid >= t[0]) & (grid <= t[-1])
    for k in range(3):
        out[inside, k] = np.interp(grid[inside], t, p[:, k])
    # a telemetry gap longer than gap_s is not bridged: a dead drone must not be invented
    g = grid[inside]
    idx = np.clip(np.searchsorted(t, g, side="right"), 1, len(t) - 1)
    gap = ((t[idx] - t[idx - 1]) > gap_s) & (t[idx - 1] != g) & (t[idx] != g)  # a sample is known
    rows = np.flatnonzero(inside)[gap]
    out[rows] = np.nan
    return out


def flown_on_grid(
    plan: Trajectories, tracks: list[FlownTrack], grid_step_s: float = 0.5, gap_s: float = 2.0
) -> tuple[np.ndarray, np.ndarray]:
    """(grid (K,), flown (N, K, 3)) over the plan's time span; NaN where nothing is known."""
    n = plan.positions.shape[0]
    grid = np.arange(plan.t[0], plan.t[-1] + 1e-9, grid_step_s)
    flown = np.full((n, len(grid), 3), np.nan)
    for tr in tracks:
        flown[tr.drone_id - 1] = resample(tr, grid, gap_s)
    return grid, flown


def nearest_series(flown: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per grid time: the closest airborne pair's distance (NaN if fewer than two are
    airborne and tracked) and the pair (0-based indices, -1 when none)."""
    k_count = flown.shape[1]
    dist = np.full(k_count, np.nan)
    a = np.full(k_count, -1)
    b = np.full(k_count, -1)
    for k in range(k_count):
        p = flown[:, k]
        idx = np.flatnonzero(np.isfinite(p[:, 0]) & (p[:, 2] > AIRBORNE_M))
        if len(idx) < 2:
            continue
        d, j = cKDTree(p[idx]).query(p[idx], k=2)
        m = int(np.argmin(d[:, 1]))
        dist[k], a[k], b[k] = float(d[m, 1]), int(idx[m]), int(idx[j[m, 1]])
    return dist, a, b


def closest_approach(
    grid: np.ndarray, flown: np.ndarray, start: tuple[float, int, int, float] | None = None
) -> tuple[float, int, int, float]:
    """The flown tracks' exact closest approach (linear between grid times), airborne pairs
    only: (distance m, drone a, drone b (0-based), show time s); inf if none.

    ``start``: a known pair distance (e.g. the closest at the grid times); an interval can
    only beat it with a pair whose midpoints are closer than it plus the interval's largest
    relative displacement, which keeps the KD-tree queries small."""
    best = start if start is not None else (np.inf, -1, -1, 0.0)
    for k in range(len(grid) - 1):
        a, b = flown[:, k], flown[:, k + 1]
        idx = np.flatnonzero(np.isfinite(a[:, 0]) & np.isfinite(b[:, 0]))
        if len(idx) < 2:
            continue
        pa, d = a[idx], b[idx] - a[idx]
        step = float(np.linalg.norm(d, axis=1).max())
        radius = best[0] + step if np.isfinite(best[0]) else np.inf
        if not np.isfinite(radius):
            radius = 1e9
        pairs = cKDTree(pa + d / 2).query_pairs(radius, output_type="ndarray")
        if len(pairs) == 0:
            continue
        i, j = pairs[:, 0], pairs[:, 1]
        r0, dr = pa[i] - pa[j], d[i] - d[j]
        dd = np.einsum("ij,ij->i", dr, dr)
        rd = np.einsum("ij,ij->i", r0, dr)
        u = np.zeros_like(dd)
        np.divide(-rd, dd, out=u, where=dd > 0.0)
        np.clip(u, 0.0, 1.0, out=u)
        dist = np.sqrt(np.maximum(np.einsum("ij,ij->i", r0, r0) + u * (2.0 * rd + u * dd), 0.0))
        zi = pa[i, 2] + u * d[i, 2]
        zj = pa[j, 2] + u * d[j, 2]
        dist = np.where((zi > AIRBORNE_M) & (zj > AIRBORNE_M), dist, np.inf)
        m = int(np.argmin(dist))
        if dist[m] < best[0]:
            t = float(grid[k] + u[m] * (grid[k + 1] - grid[k]))
            best = (float(dist[m]), int(idx[i[m]]), int(idx[j[m]]), t)
    return best


def compare(
    plan: Trajectories,
    tracks: list[FlownTrack],
    *,
    arrival_tolerance_m: float,
    grid_step_s: float = 0.5,
    gap_s: float = 2.0,
) -> dict:
    """Per-drone deviation, flown minimum separation, per-display arrival error, unfinished drones."""
    n = plan.positions.shape[0]
    per_drone = []
    for tr in tracks:
        if len(tr.t_s) == 0:
            per_drone.append(
                {
                    "drone": tr.drone_id,
                    "samples": 0,
                    "max_dev_m": None,
                    "rms_dev_m": None,
                    "max_dev_at_s": None,
                    "last_heard_s": None,
                    "finished": tr.finished,
                }
            )
            continue
        dev = deviation(plan, tr)
        per_drone.append(
            {
                "drone": tr.drone_id,
                "samples": int(len(tr.t_s)),
                "max_dev_m": float(dev.max()),
                "rms_dev_m": float(np.sqrt(np.mean(dev * dev))),
                "max_dev_at_s": float(tr.t_s[int(np.argmax(dev))]),
                "last_heard_s": float(tr.t_s.max()),
                "finished": tr.finished,
            }
        )

    grid, flown = flown_on_grid(plan, tracks, grid_step_s, gap_s)
    # flown minimum separation over the whole show, airborne drones only
    dist, nearest_a, nearest_b = nearest_series(flown)
    if np.isfinite(dist).any():
        k = int(np.nanargmin(dist))
        best = (float(dist[k]), int(nearest_a[k]), int(nearest_b[k]), float(grid[k]))
    else:
        best = (float("inf"), -1, -1, 0.0)
    best = closest_approach(grid, flown, best)  # between the grid times too
    # how much of the show the separation figure covers: at each grid time, the drones with
    # a position among those whose telemetry spans that time (a silenced drone's time after
    # its last word is not counted against the coverage; it is reported as unfinished)
    tracked = np.isfinite(flown[:, :, 0])
    spans = np.zeros_like(tracked)
    for tr in tracks:
        if len(tr.t_s):
            spans[tr.drone_id - 1] = (grid >= tr.t_s.min()) & (grid <= tr.t_s.max())
    expected = spans.sum(axis=0)
    covered = tracked.sum(axis=0) >= SEPARATION_COVERAGE * np.maximum(expected, 1)
    covered &= expected > 0
    gaps = _stretches(grid, ~covered)

    arrivals = []
    for seg_i, seg in enumerate(plan.segments):
        if seg.kind != "transition":
            continue
        hold_end = seg.t_end_s
        nxt = plan.segments[seg_i + 1] if seg_i + 1 < len(plan.segments) else None
        if nxt is not None and nxt.kind == "hold":
            hold_end = nxt.t_end_s
        goal = plan.positions[:, seg.k_end]
        window = (grid >= seg.t_start_s) & (grid <= hold_end)
        in_window = np.flatnonzero(window)
        arrived_at = np.full(n, np.nan)
        final_err = np.full(n, np.nan)
        # a miss is only a miss if the drone reported a position after the planned arrival
        # (in the hold): silence there leaves its arrival unverified, not failed
        after = grid[in_window] >= seg.t_end_s - 1e-9
        if not after.any():
            after[-1:] = True
        seen = np.zeros(n, dtype=bool)
        for i in range(n):
            err = np.linalg.norm(flown[i, in_window] - goal[i], axis=1)
            if not np.isfinite(err).any():
                continue
            seen[i] = bool(np.isfinite(err[after]).any())
            within = np.flatnonzero(err <= arrival_tolerance_m)
            if len(within):
                arrived_at[i] = grid[in_window[within[0]]]
            tail = err[-max(1, len(err) // 10) :]
            if np.isfinite(tail).any():
                final_err[i] = float(np.nanmin(tail))
        late = np.isnan(arrived_at)
        arrivals.append(
            {
                "segment": seg.name,
                "planned_arrival_s": float(seg.t_end_s),
                "last_arrival_s": None if late.all() else float(np.nanmax(arrived_at)),
                "arrival_delay_s": None
                if late.all()
                else float(np.nanmax(arrived_at) - seg.t_end_s),
                "drones_not_arrived": [int(i + 1) for i in np.flatnonzero(late)],
                # of those, the ones whose telemetry covered the window: a real miss, not silence
                "drones_not_arrived_tracked": [int(i + 1) for i in np.flatnonzero(late & seen)],
                "drones_unverified": [int(i + 1) for i in np.flatnonzero(late & ~seen)],
                "max_error_m": None
                if not np.isfinite(final_err).any()
                else float(np.nanmax(final_err)),
            }
        )

    devs = [d["max_dev_m"] for d in per_drone if d["max_dev_m"] is not None]
    rms = [d["rms_dev_m"] for d in per_drone if d["rms_dev_m"] is not None]
    return {
        "drones": per_drone,
        "deviation_by_segment": deviation_by_segment(plan, tracks),
        "max_deviation_m": float(max(devs)) if devs else None,
        "rms_deviation_m": float(np.sqrt(np.mean(np.square(rms)))) if rms else None,
        "min_separation_m": None if not np.isfinite(best[0]) else best[0],
        "min_separation_at": None
        if not np.isfinite(best[0])
        else {"drones": [best[1] + 1, best[2] + 1], "t_s": best[3]},
        # the share of the show's grid times where at least SEPARATION_COVERAGE of the drones
        # had a position, and the stretches where they did not (separation unverified there)
        "separation_coverage": float(covered.mean()) if covered.size else 0.0,
        "separation_unverified": [{"from_s": a, "to_s": b} for a, b in gaps[:20]],
        "separation_unverified_s": float(sum(b - a for a, b in gaps)),
        "arrivals": arrivals,
        "unfinished": [tr.drone_id for tr in tracks if not tr.finished],
        "telemetry_samples": int(sum(len(tr.t_s) for tr in tracks)),
    }
