"""Wind sensitivity (the source model, section 5): replay the show under bounded random wind.

Each drone flies its planned trajectory ``p(t)`` and is pushed off it by wind; its position
is ``x = p + e``. The autopilot flies the plan's own motion (feed-forward) and corrects the
error e with a critically damped position loop of bandwidth ``wind.track_omega_rad_s``::

    e'' = u + w,   u = -omega^2 e - 2 omega e',   |u| <= max_accel_ms2 - |a_plan(t)|

so the correction only gets the acceleration the plan leaves free (a bounded controller:
during the plan's own ramps little is left and the wind wins). The wind ``w`` is each
drone's own gust (the worst case for separation: neighbours pushed apart independently),
mixed with a gust all drones share by ``wind.common_fraction`` (0: own gusts only, 1: one
wind for everyone): Ornstein-Uhlenbeck processes per axis with correlation time
``wind.gust_s`` and unit RMS, scaled by ``wind.max_force_ms2`` and clipped to it, so
``|w| <= max_force_ms2`` always.
Drones on the ground (planned height under 0.1 m) sit still and feel no wind.

Runs are seeded from ``wind.seed`` (run r has its own stream, the same whatever the number
of runs) and vectorised over runs and drones. Separation is evaluated at every keyframe of
the plan, exactly: with the plan's closest pair at distance d and no drone further than D
from its plan, only pairs planned within d + 4 D can be a run's closest, and a KD-tree finds
them. With no wind the replay is the plan, to the last bit.

Pure: numpy and scipy, no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .config import Show
from .errors import ShowgenError
from .model import Choreography, Trajectories
from .parallel import Job

SENSITIVITY_VERSION = 1
DAMPING = 1.0  # critically damped position loop
_GROUND_M = 0.1  # planned height under which a drone is on the ground
_MAX_SUBSTEP_S = 0.25


def _percentiles(values: np.ndarray) -> dict[str, float]:
    v = np.asarray(values, dtype=np.float64)
    p5, p50, p95 = np.percentile(v, [5.0, 50.0, 95.0])
    return {
        "min": float(v.min()),
        "p5": float(p5),
        "p50": float(p50),
        "p95": float(p95),
        "max": float(v.max()),
    }


def _keyframe_accel(positions: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(N, K) |acceleration| the plan asks at each keyframe (second divided difference, at
    rest before the first and after the last keyframe: the validator's reading)."""
    dts = np.diff(t)
    n = positions.shape[0]
    out = np.empty((n, len(t)))
    span = 0.5 * (np.concatenate([[dts[0]], dts]) + np.concatenate([dts, [dts[-1]]]))
    chunk = max(1, 2_000_000 // max(len(t), 1))
    for i0 in range(0, n, chunk):
        p = positions[i0 : i0 + chunk]
        v = np.diff(p, axis=1) / dts[None, :, None]
        zero = np.zeros((p.shape[0], 1, 3))
        v = np.concatenate([zero, v, zero], axis=1)
        out[i0 : i0 + chunk] = np.linalg.norm(np.diff(v, axis=1), axis=2) / span[None, :]
    return out


@dataclass(frozen=True)
class WindReplay:
    """What the wind did, run by run and drone by drone (plain arrays, metres, seconds).

    ``min_separation_m`` (R,) closest pair per run; ``min_at`` per run (drone a, drone b,
    t) 0-based; ``max_deviation_m`` (R, N) largest distance from the plan per run and
    drone; ``arrival_m`` transition name -> (t, (R, N) distance from the slot at its end);
    ``touchdown_m`` (R, N) distance off the plan when the plan touches the ground (NaN if
    the drone never lands); ``plan_min_separation_m`` / ``plan_min_at`` the plan's own, at
    the same keyframes; ``settings`` what ran.
    """

    min_separation_m: np.ndarray
    min_at: tuple[tuple[int, int, float], ...]
    max_deviation_m: np.ndarray
    arrival_m: dict[str, tuple[float, np.ndarray]]
    touchdown_m: np.ndarray
    plan_min_separation_m: float
    plan_min_at: tuple[int, int, float]
    settings: dict


def replay_wind(show: Show, traj: Trajectories, runs: int | None = None) -> WindReplay:
    """Replay ``traj`` ``runs`` times (default ``show.wind.runs``) under bounded random wind."""
    wind = show.wind
    runs = wind.runs if runs is None else int(runs)
    if runs < 1:
        raise ShowgenError(f"wind runs must be at least 1, got {runs}; pass --runs 1 or more")
    t = np.asarray(traj.t, dtype=np.float64)
    pos = np.asarray(traj.positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[1] != len(t) or pos.shape[2] != 3:
        raise ShowgenError(
            f"trajectories do not match their time line: positions {pos.shape}, t {t.shape}; "
            "rebuild the choreography"
        )
    n_drones, n_keys = pos.shape[:2]
    if n_keys < 2 or not np.all(np.diff(t) > 0.0):
        raise ShowgenError("trajectory times must increase over at least two keyframes")

    a_max = show.limits.max_accel_ms2
    omega = wind.track_omega_rad_s
    f_max = wind.max_force_ms2
    dt_target = min(_MAX_SUBSTEP_S, 0.4 / omega)
    a_plan = _keyframe_accel(pos, t)
    authority = np.maximum(a_max - a_plan, 0.0)  # (N, K)

    # Run r draws its drones' gusts from stream (seed, r, 0) and the wind they share from
    # (seed, r, 1): the same whatever the number of runs.
    streams = [
        np.random.default_rng(np.random.SeedSequence(wind.seed, spawn_key=(r, 0)))
        for r in range(runs)
    ]
    common_streams = [
        np.random.default_rng(np.random.SeedSequence(wind.seed, spawn_key=(r, 1)))
        for r in range(runs)
    ]
    mix = wind.common_fraction
    mix_norm = 1.0 / math.hypot(mix, 1.0 - mix)  # keeps the mixed gust at unit RMS
    sigma = 1.0 / math.sqrt(3.0)  # per axis: unit RMS magnitude before the clip
    # Component-major (3, runs, N): norms are sums over contiguous planes.
    gust = np.stack([r.standard_normal((3, n_drones)) for r in streams], axis=1) * sigma
    shared = (
        np.stack([r.standard_normal((3, 1)) for r in common_streams], axis=1) * sigma
        if mix > 0.0
        else None
    )
    err = np.zeros((3, runs, n_drones))
    err_v = np.zeros((3, runs, n_drones))

    ends = {s.k_end: s.name for s in traj.segments if s.kind == "transition" and s.k_end < n_keys}
    arrivals: dict[str, tuple[float, np.ndarray]] = {}
    run_min = np.full(runs, np.inf)
    run_min_at = [(-1, -1, 0.0)] * runs
    drone_dev = np.zeros((runs, n_drones))
    plan_min, plan_min_at = math.inf, (-1, -1, 0.0)
    touchdown = np.full((runs, n_drones), np.nan)
    was_airborne = pos[:, 0, 2] > _GROUND_M
    substeps = 0

    def norm3(v: np.ndarray) -> np.ndarray:
        return np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])

    def check(k: int) -> None:
        nonlocal plan_min, plan_min_at
        dev = norm3(err)  # (runs, N)
        np.maximum(drone_dev, dev, out=drone_dev)
        if k in ends:
            arrivals[ends[k]] = (float(t[k]), dev.copy())
        if n_drones < 2:
            return
        p = pos[:, k]
        tree = cKDTree(p)
        dd, ii = tree.query(p, k=2)
        a = int(dd[:, 1].argmin())
        pm = float(dd[a, 1])
        if pm < plan_min:
            plan_min, plan_min_at = pm, (min(a, int(ii[a, 1])), max(a, int(ii[a, 1])), float(t[k]))
        radius = pm + 4.0 * float(dev.max())
        pairs = tree.query_pairs(radius * (1.0 + 1e-12) + 1e-12, output_type="ndarray")
        if len(pairs) == 0:
            return
        i, j = pairs[:, 0], pairs[:, 1]
        rel = (p[i] - p[j]).T[:, None, :] + (err[:, :, i] - err[:, :, j])  # (3, runs, pairs)
        d = norm3(rel)
        best = d.argmin(axis=1)
        vals = d[np.arange(runs), best]
        for r in np.flatnonzero(vals < run_min):
            run_min[r] = vals[r]
            run_min_at[r] = (int(i[best[r]]), int(j[best[r]]), float(t[k]))

    w2 = omega * omega
    c1 = 2.0 * DAMPING * omega
    for k in range(n_keys - 1):
        check(k)
        h_key = t[k + 1] - t[k]
        # The gust moves on at keyframe steps (gust_s >> keyframe spacing) and is held
        # between them; the position loop runs on finer substeps.
        phi = math.exp(-h_key / wind.gust_s)
        noise = np.stack([r.standard_normal((3, n_drones)) for r in streams], axis=1)
        gust = phi * gust + (math.sqrt(1.0 - phi * phi) * sigma) * noise
        if shared is not None:
            fresh = np.stack([r.standard_normal((3, 1)) for r in common_streams], axis=1)
            shared = phi * shared + (math.sqrt(1.0 - phi * phi) * sigma) * fresh
            felt = (mix * shared + (1.0 - mix) * gust) * mix_norm
        else:
            felt = gust
        w = felt * (f_max / np.maximum(norm3(felt), 1.0))
        n_sub = max(1, math.ceil(h_key / dt_target - 1e-9))
        h = h_key / n_sub
        z0, z1 = pos[:, k, 2], pos[:, k + 1, 2]
        for s in range(n_sub):
            frac = (s + 0.5) / n_sub
            auth = authority[:, k] if frac < 0.5 else authority[:, k + 1]
            airborne = (z0 + frac * (z1 - z0)) > _GROUND_M
            u = -w2 * err - c1 * err_v
            u_norm = norm3(u)
            over = u_norm > auth
            if over.any():
                u *= np.where(over, auth / np.maximum(u_norm, 1e-300), 1.0)
            acc = u + w
            if not airborne.all():
                acc *= airborne
            err_v += acc * h
            err += err_v * h
            landed = was_airborne & ~airborne
            if landed.any():
                touchdown[:, landed] = norm3(err[:, :, landed])
            if not airborne.all():  # on the ground: sitting on the pad
                err[:, :, ~airborne] = 0.0
                err_v[:, :, ~airborne] = 0.0
            was_airborne = airborne
            substeps += 1
    check(n_keys - 1)

    return WindReplay(
        min_separation_m=run_min,
        min_at=tuple(run_min_at),
        max_deviation_m=drone_dev,
        arrival_m=arrivals,
        touchdown_m=touchdown,
        plan_min_separation_m=plan_min,
        plan_min_at=plan_min_at,
        settings={
            "runs": runs,
            "max_force_ms2": f_max,
            "gust_s": wind.gust_s,
            "seed": wind.seed,
            "common_fraction": mix,
            "track_omega_rad_s": omega,
            "damping": DAMPING,
            "max_accel_ms2": a_max,
            "substep_s_max": dt_target,
            "substeps": substeps,
            "checks": n_keys,
            "check_spacing_s": float(np.median(np.diff(t))),
        },
    )


def wind_job(show: Show, choreo: Choreography, runs: int | None = None) -> Job:
    """``wind_sensitivity`` as one piece of work for the workers (``parallel.run_jobs``), to
    run beside another stage's."""
    return Job(_wind_piece, (show, choreo, runs), [None], lambda results: results[0])


def _wind_piece(payload: tuple[Show, Choreography, int | None], _: None) -> dict:
    show, choreo, runs = payload
    return wind_sensitivity(show, choreo, runs)


def wind_sensitivity(show: Show, choreo: Choreography, runs: int | None = None) -> dict:
    """Replay ``choreo.trajectories`` ``runs`` times (default ``show.wind.runs``) under
    bounded random wind; return a JSON-ready dict: min separation per run and its
    distribution, max deviation, arrival error per transition, the settings used."""
    rep = replay_wind(show, choreo.trajectories, runs)
    n_drones = rep.max_deviation_m.shape[1]
    limit = show.limits.min_separation_m
    has_pairs = n_drones >= 2 and bool(np.isfinite(rep.min_separation_m).all())
    worst_run = int(rep.min_separation_m.argmin()) if has_pairs else 0
    wi, wj, wt = rep.min_at[worst_run]
    pi, pj, pt = rep.plan_min_at
    td = rep.touchdown_m[~np.isnan(rep.touchdown_m)]
    run_dev = rep.max_deviation_m.max(axis=1)
    drone_dev = rep.max_deviation_m.max(axis=0)
    worst_drones = np.argsort(-drone_dev, kind="stable")[:5]
    arrivals = []
    for name, (t_s, dev) in rep.arrival_m.items():
        arrivals.append(
            {
                "transition": name,
                "t_s": t_s,
                "max_m": float(dev.max()),
                "mean_m": float(dev.mean()),
                "p95_m": float(np.percentile(dev, 95.0)),
                "per_run_max_m": [float(x) for x in dev.max(axis=1)],
            }
        )
    traj = choreo.trajectories
    return {
        "version": SENSITIVITY_VERSION,
        "model": (
            "x = plan + e; e'' = u + w; u = -omega^2 e - 2 omega e' clipped to "
            "max_accel - |plan accel|; w: per-drone and shared Ornstein-Uhlenbeck gusts per "
            "axis (correlation gust_s, unit RMS) mixed by common_fraction, x max_force, "
            "clipped to max_force; separation exact at every keyframe"
        ),
        "settings": rep.settings,
        "drones": n_drones,
        "duration_s": float(traj.t[-1] - traj.t[0]),
        "limit_min_separation_m": limit,
        "plan_min_separation_m": rep.plan_min_separation_m if has_pairs else None,
        "plan_min_at": {"drone_ids": [pi + 1, pj + 1], "t_s": pt} if has_pairs else None,
        "min_separation_m": (
            {
                **_percentiles(rep.min_separation_m),
                "per_run": [float(x) for x in rep.min_separation_m],
            }
            if has_pairs
            else None
        ),
        "worst": {
            "run": worst_run,
            "drone_ids": [wi + 1, wj + 1],
            "t_s": wt,
            "distance_m": float(rep.min_separation_m[worst_run]),
        }
        if has_pairs
        else None,
        "runs_below_limit": int((rep.min_separation_m < limit).sum()) if has_pairs else 0,
        "max_deviation_m": {
            **_percentiles(run_dev),
            "per_run": [float(x) for x in run_dev],
            "worst_drone_ids": [int(d) + 1 for d in worst_drones],
        },
        "arrival_error_m": arrivals,
        "touchdown_error_m": {"max_m": float(td.max()), "mean_m": float(td.mean())}
        if td.size
        else None,
    }


def summary_text(result: dict) -> str:
    """A few lines for ``showgen validate --wind``."""
    s = result["settings"]
    lines = [
        f"wind: {s['runs']} runs, |w| <= {s['max_force_ms2']:g} m/s^2 per drone (gusts "
        f"{s['gust_s']:g} s, {100 * s.get('common_fraction', 0.0):.0f}% shared, seed "
        f"{s['seed']}), position loop {s['track_omega_rad_s']:g} rad/s, "
        f"|a| <= {s['max_accel_ms2']:g} m/s^2"
    ]
    ms = result.get("min_separation_m")
    if ms is not None:
        lines.append(
            f"  min separation: plan {result['plan_min_separation_m']:.2f} m; with wind "
            f"min {ms['min']:.2f} / p5 {ms['p5']:.2f} / median {ms['p50']:.2f} / "
            f"p95 {ms['p95']:.2f} m; {result['runs_below_limit']} of {s['runs']} runs below "
            f"the {result['limit_min_separation_m']:g} m limit"
        )
        w = result["worst"]
        lines.append(
            f"  worst: run {w['run']}, drones {w['drone_ids'][0]} and {w['drone_ids'][1]} "
            f"{w['distance_m']:.2f} m apart at t = {w['t_s']:.1f} s"
        )
    md = result["max_deviation_m"]
    lines.append(f"  max deviation from plan: {md['max']:.2f} m (median run {md['p50']:.2f} m)")
    for a in result["arrival_error_m"]:
        lines.append(
            f"  arrival {a['transition']} (t = {a['t_s']:.0f} s): max {a['max_m']:.2f} m, "
            f"mean {a['mean_m']:.2f} m, p95 {a['p95_m']:.2f} m"
        )
    td = result.get("touchdown_error_m")
    if td:
        lines.append(f"  touchdown off the pad: max {td['max_m']:.2f} m, mean {td['mean_m']:.2f} m")
    return "\n".join(lines)
