"""The autopilot model both the mission builder and the reconstruction use.

What a stock multicopter does with a waypoint mission, reduced to what decides timing:

- A leg is a straight line between waypoints. Along it the vehicle's speed is limited by the
  per-axis speeds the mission set with DO_CHANGE_SPEED (horizontal, climb, descent): the
  track speed is the largest whose horizontal part stays within the horizontal speed and
  whose vertical part within the climb or descent speed (ArduPilot's kinematic limit in
  AC_WPNav / SCurve). Its acceleration is limited the same way by the horizontal
  acceleration (``mission.wp_accel_ms2``, WPNAV_ACCEL) and the vertical one
  (``mission.wp_accel_z_ms2``, WPNAV_ACCEL_Z).
- Consecutive legs form a *run*: the vehicle flies through intermediate waypoints and
  stops at the run's end (a waypoint with a hold, a NAV_DELAY, takeoff, land, mission end).
  Within a run it moves towards each leg's speed at that leg's acceleration from the moment
  the leg starts (a DO_CHANGE_SPEED between two waypoints runs when the first is reached),
  and it brakes in time to stop at the run's end.
- Not modelled: jerk limits (S-curves), corner slow-down, wind, position-controller lag.
  The validator's margins and the rehearsal on fake vehicles cover those.

Everything here is along-track 1-D arithmetic on constant-acceleration pieces, in float64.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

#: Components below this fraction of a leg's length count as zero (a vertical leg, a level leg).
AXIS_EPS = 1e-6
#: A corner is taken at a speed whose velocity jump is at most this many seconds of the
#: horizontal acceleration (a stand-in for the autopilot's corner blending; a reversal stops).
CORNER_S = 0.5
#: The slowest horizontal and vertical speeds the builder commands, m/s (ArduPilot's
#: WPNAV_SPEED starts at 20 cm/s, WPNAV_SPEED_UP/DN at 10 cm/s). Slower legs arrive early.
MIN_SPEED_MS = 0.2
MIN_SPEED_Z_MS = 0.1


@dataclass(frozen=True)
class Speeds:
    """The autopilot's speed limits in force: horizontal, climb, descent (m/s)."""

    xy: float
    up: float
    down: float


def axis_parts(d: np.ndarray) -> tuple[float, float]:
    """(horizontal fraction, signed vertical fraction) of a unit direction."""
    h = math.hypot(float(d[0]), float(d[1]))
    return h, float(d[2])


def track_limit(h: float, z: float, xy: float, up: float, down: float) -> float:
    """Largest along-track value whose horizontal part <= xy and vertical part <= up/down."""
    lim = math.inf
    if h > AXIS_EPS:
        lim = min(lim, xy / h)
    if z > AXIS_EPS:
        lim = min(lim, up / z)
    elif z < -AXIS_EPS:
        lim = min(lim, down / -z)
    return lim


@dataclass(frozen=True)
class Piece:
    """Constant acceleration along a straight line: p(τ) = p0 + d·(v0 τ + a τ²/2), τ in [0, dt]."""

    t0: float
    dt: float
    p0: tuple[float, float, float]
    d: tuple[float, float, float]
    v0: float
    a: float


def _piece_time(ds: float, va: float, vb: float) -> float:
    if ds <= 0.0:
        return 0.0
    if va + vb <= 0.0:
        return math.inf
    # Constant acceleration from va to vb over ds takes 2·ds / (va + vb), whatever a is.
    return 2.0 * ds / (va + vb)


def leg_profile(
    u: float, v: float, length: float, accel: float, b_end_sq: float
) -> tuple[list[tuple[float, float, float]], float, float]:
    """One leg of a run: entry speed ``u``, target ``v``, braking curve ending at ``b_end_sq``.

    Returns (pieces as (ds, v_start, v_end), time_s, exit speed). The speed² along the leg is
    min(forward ramp towards v², braking curve b_end² + 2·accel·(L − s)), piecewise linear in s.
    (Called in the speed solver's inner loop: plain float arithmetic, no helpers.)
    """
    big_l = float(length)
    a2 = 2.0 * accel
    u2, v2 = u * u, v * v
    s_f = abs(v2 - u2) / a2 if a2 > 0 else 0.0
    slope_f = a2 if v2 > u2 else -a2
    top = b_end_sq + a2 * big_l  # b² at s = 0; b² falls with slope -a2
    if u2 > top:
        # entered too fast to brake at the limit (a speed cut as the leg starts): the
        # autopilot brakes harder, evenly over the leg, to the speed it must end with
        vb = math.sqrt(b_end_sq) if b_end_sq > 0.0 else 0.0
        if big_l <= 1e-12:
            return [], 0.0, vb
        return [(big_l, u, vb)], 2.0 * big_l / (u + vb), vb
    s_mid = s_f if s_f < big_l else big_l
    pts = [0.0]
    # f² − b² on the ramp [0, s_mid] and on the flat part [s_mid, L]: add a sign change
    g0 = u2 - top
    g1 = (u2 + slope_f * s_mid) - (top - a2 * s_mid)
    if s_mid > 0.0 and g0 * g1 < 0.0:
        pts.append(s_mid * g0 / (g0 - g1))
    if s_mid < big_l:
        if s_mid > 0.0:
            pts.append(s_mid)
        # (also when the leg starts at its speed, s_mid = 0: cruise, then the braking curve)
        h0 = v2 - (top - a2 * s_mid)
        h1 = v2 - b_end_sq
        if h0 * h1 < 0.0:
            pts.append(s_mid + (big_l - s_mid) * h0 / (h0 - h1))
    pts.append(big_l)
    vv = []
    for s in pts:
        f = v2 if s >= s_f else u2 + slope_f * s
        b = top - a2 * s
        m = f if f < b else b
        vv.append(math.sqrt(m) if m > 0.0 else 0.0)
    pieces = []
    total = 0.0
    for k in range(len(pts) - 1):
        ds = pts[k + 1] - pts[k]
        if ds <= 1e-12:
            continue
        va, vb = vv[k], vv[k + 1]
        pieces.append((ds, va, vb))
        total += 2.0 * ds / (va + vb) if va + vb > 0.0 else math.inf
    return pieces, total, vv[-1]


def braking_ends(
    lengths: list[float], accels: list[float], caps_sq: list[float] | None = None
) -> list[float]:
    """Speed² at which each leg of a run may end: low enough to stop at the run's end, and
    within ``caps_sq[j]``, the speed² the next leg allows (a corner into a steeper leg is
    taken at that leg's axis-limited speed)."""
    n = len(lengths)
    out = [0.0] * n
    for j in range(n - 2, -1, -1):
        reach = out[j + 1] + 2.0 * accels[j + 1] * lengths[j + 1]
        out[j] = min(reach, caps_sq[j]) if caps_sq is not None else reach
    return out


def junction_caps(
    dirs: list[np.ndarray], speeds: list[tuple[float, float, float]], corner_dv: float
) -> list[float]:
    """caps_sq for ``braking_ends``: at each corner, the next leg's track-speed limit under
    the speeds commanded for the leg that ends there (``speeds[j]`` = (xy, up, down) in force
    on leg j: the autopilot plans a leg's end with the speeds it flies, a DO_CHANGE_SPEED
    before the next waypoint runs only once it is reached), and a turn limit: the velocity
    may jump by at most ``corner_dv`` m/s (a reversal stops)."""
    caps = []
    for a, b, sp in zip(dirs[:-1], dirs[1:], speeds[:-1], strict=True):
        h, z = axis_parts(b)
        cap = track_limit(h, z, *sp)
        jump = math.hypot(*(b - a))  # 2·sin(θ/2) for unit directions
        if jump > 1e-9:
            cap = min(cap, corner_dv / jump)
        caps.append(cap * cap)
    return [*caps, 0.0]


def leg_time(u: float, v: float, length: float, accel: float, b_end_sq: float) -> float:
    return leg_profile(u, v, length, accel, b_end_sq)[1]


def min_track_speed(h: float, z: float, vertical_pacing: bool = True) -> float:
    """Slowest track speed a leg can be paced at: its horizontal part at MIN_SPEED_MS, or
    (where the autopilot takes a climb/descent speed) its vertical part at MIN_SPEED_Z_MS."""
    best = math.inf
    if h > AXIS_EPS:
        best = MIN_SPEED_MS / h
    if vertical_pacing and abs(z) > AXIS_EPS:
        best = min(best, MIN_SPEED_Z_MS / abs(z))
    return best


@functools.lru_cache(maxsize=1 << 16)  # refinement rebuilds re-solve unchanged legs
def solve_speed(
    u: float,
    target_s: float,
    length: float,
    accel: float,
    b_end_sq: float,
    v_max: float,
    v_min: float = MIN_SPEED_MS,
) -> float:
    """The track speed that makes the leg take ``target_s`` (clipped to [v_min, v_max])."""
    v_lo = min(v_min, v_max)
    if leg_time(u, v_max, length, accel, b_end_sq) >= target_s:
        return v_max  # cannot be on time: as fast as allowed
    if leg_time(u, v_lo, length, accel, b_end_sq) <= target_s:
        return v_lo  # early even at the slowest: arrive early, wait at the run's end
    return float(
        brentq(
            lambda v: leg_time(u, v, length, accel, b_end_sq) - target_s,
            v_lo,
            v_max,
            xtol=1e-10,
            rtol=1e-12,
        )
    )


def pieces_of_leg(
    t0: float,
    p0: np.ndarray,
    d: np.ndarray,
    profile: list[tuple[float, float, float]],
) -> tuple[list[Piece], float]:
    """Timed pieces of one leg starting at time t0 at point p0; returns (pieces, end time)."""
    out = []
    t, s = t0, 0.0
    for ds, va, vb in profile:
        dt = _piece_time(ds, va, vb)
        a = (vb - va) / dt if dt > 0 else 0.0
        pstart = p0 + d * s
        out.append(Piece(t, dt, tuple(pstart), tuple(d), va, a))
        t += dt
        s += ds
    return out, t


def sample_pieces(
    pieces: list[Piece], rest: list[tuple[float, np.ndarray]], t: np.ndarray
) -> np.ndarray:
    """Positions (len(t), 3) from motion pieces and rest points (time from which the vehicle
    stands at a point). Between pieces the vehicle stands at the last point it reached."""
    t = np.asarray(t, dtype=np.float64)
    # Events in time order: every piece, and every rest (a piece with no motion).
    starts = [p.t0 for p in pieces] + [r[0] for r in rest]
    kinds = list(range(len(pieces))) + [-1 - i for i in range(len(rest))]
    order = np.argsort(np.asarray(starts), kind="stable")
    st = np.asarray(starts)[order]
    out = np.empty((len(t), 3))
    idx = np.searchsorted(st, t, side="right") - 1
    if np.any(idx < 0):
        raise ValueError("sample time before the first motion event")
    for j in np.unique(idx):
        m = idx == j
        k = kinds[order[j]]
        if k >= 0:
            p = pieces[k]
            tau = np.clip(t[m] - p.t0, 0.0, p.dt)
            s = p.v0 * tau + 0.5 * p.a * tau * tau
            out[m] = np.asarray(p.p0) + np.outer(s, np.asarray(p.d))
        else:
            out[m] = rest[-1 - k][1]
    return out
