"""Time-parameterisation of paths under the show's speed and acceleration limits.

Every move of the show is flown on one *shared* progress curve: all drones of a move start
together, end together, and are at the same fraction of their path at every instant. For
straight lines that is what the CAPT guarantee needs (DESIGN.md, "Why the spacing is √2 × the
separation"); for APF paths the progress variable is the planner's iteration index, so drones
are where the planner put them relative to each other when it computed the repulsion.

The curve is a trapezoid in the progress variable (accelerate, cruise, decelerate) whose rate
and acceleration are the largest that keep every drone within ``max_speed_h_ms``,
``max_speed_v_ms`` and ``max_accel_ms2`` (3-D acceleration); its duration is then rounded up
to a whole number of keyframe intervals by lowering the cruise rate, so keyframes fall on the
move's ends. The slowest drone sets the duration.

Pure functions, numpy only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from .config import Limits
from .errors import ShowgenError

#: Limits are met with this relative margin, so sampled keyframes never read above a limit
#: through floating-point noise.
LIMIT_MARGIN = 1e-6

#: APF paths are smoothed along the iteration index with a Gaussian of this many iterations
#: (the perturbation kicks make corners a real autopilot cannot fly at speed).
APF_SMOOTH_ITERATIONS = 2.0


@dataclass(frozen=True)
class Profile:
    """A trapezoidal velocity profile of a progress variable s from 0 to ``length``.

    ``rate`` is the cruise rate (units of s per second), ``accel`` the ramp acceleration
    (units per second²), ``duration_s`` the whole move. ``length`` 0 is a move that stands
    still for ``duration_s``.
    """

    length: float
    duration_s: float
    rate: float
    accel: float

    @property
    def ramp_s(self) -> float:
        return self.rate / self.accel if self.accel > 0 else 0.0

    def at(self, t_s: np.ndarray | float) -> np.ndarray:
        """s(t) for local times 0..duration_s (clipped outside)."""
        t = np.clip(np.asarray(t_s, dtype=np.float64), 0.0, self.duration_s)
        if self.length <= 0.0:
            return np.zeros_like(t)
        a, v, tr, big_t = self.accel, self.rate, self.ramp_s, self.duration_s
        s = np.where(
            t < tr,
            0.5 * a * t * t,
            np.where(
                t <= big_t - tr,
                0.5 * a * tr * tr + v * (t - tr),
                self.length - 0.5 * a * (big_t - t) ** 2,
            ),
        )
        return np.clip(s, 0.0, self.length)

    def fraction(self, t_s: np.ndarray | float) -> np.ndarray:
        """s(t) / length in 0..1 (1 for a move that stands still)."""
        if self.length <= 0.0:
            return np.ones_like(np.asarray(t_s, dtype=np.float64))
        return self.at(t_s) / self.length


def trapezoid_duration(length: float, rate_max: float, accel_max: float) -> float:
    """Shortest rest-to-rest time over ``length`` with rate and acceleration bounds."""
    if length <= 0.0:
        return 0.0
    if rate_max * rate_max / accel_max >= length:  # never reaches cruise: a triangle
        return 2.0 * math.sqrt(length / accel_max)
    return length / rate_max + rate_max / accel_max


def fit_profile(length: float, rate_max: float, accel_max: float, quantum_s: float) -> Profile:
    """The fastest trapezoid within the bounds, its duration rounded up to ``quantum_s``.

    The rounding keeps the acceleration and lowers the cruise rate, so the bounds still hold.
    A move is never shorter than one quantum.
    """
    if not (rate_max > 0 and accel_max > 0 and quantum_s > 0):
        raise ShowgenError(
            f"cannot time a move with rate {rate_max}, acceleration {accel_max} and "
            f"keyframe step {quantum_s}; limits and choreography.sample_s must be positive"
        )
    t_min = trapezoid_duration(length, rate_max, accel_max)
    n = max(1, math.ceil(t_min / quantum_s - 1e-9))
    duration = n * quantum_s
    if length <= 0.0:
        return Profile(0.0, duration, 0.0, accel_max)
    a = accel_max
    disc = max(a * a * duration * duration - 4.0 * a * length, 0.0)
    rate = (a * duration - math.sqrt(disc)) / 2.0
    return Profile(float(length), float(duration), float(min(rate, rate_max)), float(a))


def keyframe_times(duration_s: float, sample_s: float) -> np.ndarray:
    """Local keyframe times 0..duration_s inclusive, evenly spaced at most ``sample_s`` apart."""
    if duration_s <= 0.0:
        return np.zeros(1)
    n = max(1, math.ceil(duration_s / sample_s - 1e-9))
    return np.linspace(0.0, duration_s, n + 1)


# ---------------------------------------------------------------- straight lines


def straight_rate_bounds(
    start: np.ndarray, goal: np.ndarray, limits: Limits
) -> tuple[float, float, dict[str, float]]:
    """Largest ds/dt and d²s/dt² of the shared curve s ∈ [0, 1] for straight lines start→goal."""
    d = np.asarray(goal, dtype=np.float64) - np.asarray(start, dtype=np.float64)
    h = float(np.sqrt((d[:, :2] ** 2).sum(axis=1)).max(initial=0.0))
    v = float(np.abs(d[:, 2]).max(initial=0.0))
    full = float(np.sqrt((d**2).sum(axis=1)).max(initial=0.0))
    k = 1.0 - LIMIT_MARGIN
    rate = math.inf
    if h > 0:
        rate = min(rate, k * limits.max_speed_h_ms / h)
    if v > 0:
        rate = min(rate, k * limits.max_speed_v_ms / v)
    accel = k * limits.max_accel_ms2 / full if full > 0 else math.inf
    # the autopilot's own per-axis ramps (WPNAV_ACCEL, WPNAV_ACCEL_Z) bound the plan too, so
    # that a stock mission can fly the shared curve
    if limits.plan_accel_h_ms2 is not None and h > 0:
        accel = min(accel, k * limits.plan_accel_h_ms2 / h)
    if limits.plan_accel_v_ms2 is not None and v > 0:
        accel = min(accel, k * limits.plan_accel_v_ms2 / v)
    facts = {"longest_h_m": h, "longest_v_m": v, "longest_m": full}
    return rate, accel, facts


def straight_profile(
    start: np.ndarray, goal: np.ndarray, limits: Limits, quantum_s: float
) -> Profile:
    """The shared timing curve s(t), 0→1, for synchronized straight lines start→goal (drone order)."""
    rate, accel, facts = straight_rate_bounds(start, goal, limits)
    if facts["longest_m"] <= 0.0:
        return fit_profile(0.0, 1.0, 1.0, quantum_s)
    return fit_profile(1.0, rate, accel, quantum_s)


def sample_straight(start: np.ndarray, goal: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Positions (N, len(s), 3) at progress values s ∈ [0, 1] on the lines start→goal."""
    start = np.asarray(start, dtype=np.float64)
    delta = np.asarray(goal, dtype=np.float64) - start
    s = np.asarray(s, dtype=np.float64)
    return start[:, None, :] + s[None, :, None] * delta[:, None, :]


# ---------------------------------------------------------------- APF paths


def smooth_paths(paths: np.ndarray, sigma_iterations: float = APF_SMOOTH_ITERATIONS) -> np.ndarray:
    """Gaussian smoothing along the iteration axis that keeps both ends exactly.

    Each path is extended by point reflection about its end points before filtering, so a
    straight stretch stays straight and the first and last positions do not move.
    """
    paths = np.asarray(paths, dtype=np.float64)
    m = paths.shape[1]
    if sigma_iterations <= 0 or m < 3:
        return paths.copy()
    w = min(int(math.ceil(4 * sigma_iterations)), m - 1)
    head = 2.0 * paths[:, :1] - paths[:, w:0:-1]
    tail = 2.0 * paths[:, -1:] - paths[:, -2 : -w - 2 : -1]
    ext = np.concatenate([head, paths, tail], axis=1)
    out = gaussian_filter1d(ext, sigma_iterations, axis=1, mode="nearest", truncate=4.0)
    out = out[:, w : w + m]
    out[:, 0] = paths[:, 0]
    out[:, -1] = paths[:, -1]
    return out


def sample_paths(paths: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Positions (N, len(m), 3) at fractional iteration indices m ∈ [0, M-1], linear between."""
    paths = np.asarray(paths)
    last = paths.shape[1] - 1
    m = np.clip(np.asarray(m, dtype=np.float64), 0.0, last)
    lo = np.minimum(np.floor(m).astype(np.int64), max(last - 1, 0))
    w = (m - lo)[None, :, None]
    if last == 0:
        return np.repeat(paths[:, :1], len(m), axis=1)
    return paths[:, lo] * (1.0 - w) + paths[:, lo + 1] * w


def keyframe_extremes(positions: np.ndarray, t: np.ndarray, *, at_rest: bool = True) -> dict:
    """Largest horizontal speed, vertical speed and 3-D acceleration read from keyframes.

    Speeds are chord speeds between keyframes; acceleration is the second divided difference
    (2·f[t0, t1, t2]), the same quantities the validator reads. ``at_rest`` adds a standstill
    before the first and after the last keyframe (a move between holds).
    """
    t = np.asarray(t, dtype=np.float64)
    dt = np.diff(t)
    out = {"speed_h_ms": 0.0, "speed_v_ms": 0.0, "accel_ms2": 0.0}
    if len(t) < 2:
        return out
    n = positions.shape[0]
    chunk = max(1, 2_000_000 // max(len(t), 1))
    for i0 in range(0, n, chunk):
        p = np.asarray(positions[i0 : i0 + chunk], dtype=np.float64)
        v = np.diff(p, axis=1) / dt[None, :, None]
        out["speed_h_ms"] = max(out["speed_h_ms"], float(np.hypot(v[..., 0], v[..., 1]).max()))
        out["speed_v_ms"] = max(out["speed_v_ms"], float(np.abs(v[..., 2]).max()))
        if at_rest:
            zero = np.zeros((p.shape[0], 1, 3))
            v = np.concatenate([zero, v, zero], axis=1)
            dts = np.concatenate([[dt[0]], dt, [dt[-1]]])
        else:
            dts = dt
        if v.shape[1] >= 2:
            acc = np.diff(v, axis=1) / (0.5 * (dts[:-1] + dts[1:]))[None, :, None]
            out["accel_ms2"] = max(out["accel_ms2"], float(np.sqrt((acc**2).sum(axis=2)).max()))
    return out


@dataclass(frozen=True)
class ApfTiming:
    """An APF move in time: the (smoothed) paths, the shared clock and its keyframes.

    ``clock`` "iteration": progress is the planner's iteration index 0..M-1 (drones are
    where the planner had them relative to each other); "arc": progress is the fraction
    0..1 of each drone's own path length (every drone at the same fraction of its path, the
    synchronization that makes straight lines safe, kept along curved paths).
    """

    paths: np.ndarray  # (N, M, 3) smoothed, both ends exact
    clock: str
    profile: Profile  # progress: iteration index 0..M-1, or arc fraction 0..1
    t: np.ndarray  # local keyframe times 0..duration
    positions: np.ndarray  # (N, len(t), 3)
    slowdowns: int  # how many times the clock was slowed to meet the keyframe limits
    details: dict  # JSON-ready facts
    arc_fractions: np.ndarray | None = None  # (N, M) for the "arc" clock

    def sample(self, t_s: np.ndarray) -> np.ndarray:
        """Positions (N, len(t_s), 3) at local times."""
        return _sample_clock(self.paths, self.clock, self.profile.at(t_s), self.arc_fractions)

    def fraction(self, t_s: np.ndarray) -> np.ndarray:
        """Progress 0..1 of the move at local times (for colour blending)."""
        return self.profile.fraction(t_s)


def _arc_fractions(paths: np.ndarray) -> np.ndarray:
    """(N, M) fraction of each drone's path length reached at each iteration (0 if it stays)."""
    seg = np.sqrt(np.einsum("ijk,ijk->ij", np.diff(paths, axis=1), np.diff(paths, axis=1)))
    cum = np.concatenate([np.zeros((len(paths), 1)), np.cumsum(seg, axis=1)], axis=1)
    total = cum[:, -1:]
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(total > 0, cum / np.where(total > 0, total, 1.0), 0.0)
    return np.clip(frac, 0.0, 1.0)


def sample_arc(paths: np.ndarray, frac: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """Positions (N, len(sigma), 3): each drone at fraction sigma of its own path length."""
    n, m = frac.shape
    sigma = np.clip(np.asarray(sigma, dtype=np.float64), 0.0, 1.0)
    if m < 2:
        return np.repeat(paths[:, :1], len(sigma), axis=1)
    # one searchsorted over all drones: row i is offset by 2i, so the rows stay sorted
    offs = 2.0 * np.arange(n)[:, None]
    flat = (frac + offs).ravel()
    idx = np.searchsorted(flat, (sigma[None, :] + offs).ravel(), side="right") - 1
    rows = np.repeat(np.arange(n), len(sigma))
    local = np.clip(idx - rows * m, 0, m - 2).reshape(n, len(sigma))
    r = np.arange(n)[:, None]
    u0, u1 = frac[r, local], frac[r, local + 1]
    span = u1 - u0
    w = np.zeros_like(span)
    np.divide(sigma[None, :] - u0, span, out=w, where=span > 0)
    w = np.clip(w, 0.0, 1.0)[..., None]
    return paths[r, local] * (1.0 - w) + paths[r, local + 1] * w


def _sample_clock(
    paths: np.ndarray, clock: str, progress: np.ndarray, frac: np.ndarray | None
) -> np.ndarray:
    if clock == "arc":
        return sample_arc(paths, frac if frac is not None else _arc_fractions(paths), progress)
    return sample_paths(paths, progress)


APF_CLOCKS = ("iteration", "arc")


def time_apf_paths(
    paths: np.ndarray,
    limits: Limits,
    sample_s: float,
    *,
    clock: str = "iteration",
    sigma_iterations: float = APF_SMOOTH_ITERATIONS,
    max_slowdowns: int = 40,
) -> ApfTiming:
    """Time APF paths on one shared clock, all drones starting and ending together.

    The clock's rate is bounded by the fastest horizontal and vertical motion it asks of any
    drone, its acceleration by the longest 3-D motion; then the keyframes are read the way
    the validator reads them and the clock is slowed until corners of the paths stay within
    ``max_accel_ms2`` too. ``clock``: "iteration" or "arc" (see ApfTiming).
    """
    if clock not in APF_CLOCKS:
        raise ShowgenError(f"unknown APF clock {clock!r}; one of {', '.join(APF_CLOCKS)}")
    sm = smooth_paths(paths, sigma_iterations)
    steps = np.diff(sm, axis=1)
    sh = np.hypot(steps[..., 0], steps[..., 1])
    sv = np.abs(steps[..., 2])
    s3 = np.sqrt(sh * sh + sv * sv)
    del steps
    frac = None
    if clock == "iteration":
        length = float(sm.shape[1] - 1)
        h, v, full = (
            float(sh.max(initial=0.0)),
            float(sv.max(initial=0.0)),
            float(s3.max(initial=0.0)),
        )
    else:
        frac = _arc_fractions(sm)
        total = s3.sum(axis=1)  # (N,) path lengths
        with np.errstate(invalid="ignore", divide="ignore"):
            h_share = np.where(s3 > 0, sh / np.where(s3 > 0, s3, 1.0), 0.0).max(axis=1, initial=0.0)
            v_share = np.where(s3 > 0, sv / np.where(s3 > 0, s3, 1.0), 0.0).max(axis=1, initial=0.0)
        length = 1.0
        h = float((total * h_share).max(initial=0.0))
        v = float((total * v_share).max(initial=0.0))
        full = float(total.max(initial=0.0))
    del sh, sv, s3
    k = 1.0 - LIMIT_MARGIN
    base = {"smooth_iterations": sigma_iterations, "clock": clock}
    if length <= 0 or full <= 0:
        prof = fit_profile(0.0, 1.0, 1.0, sample_s)
        t = keyframe_times(prof.duration_s, sample_s)
        pos = np.repeat(sm[:, :1], len(t), axis=1)
        return ApfTiming(sm, clock, prof, t, pos, 0, base, frac)
    rate = math.inf
    if h > 0:
        rate = min(rate, k * limits.max_speed_h_ms / h)
    if v > 0:
        rate = min(rate, k * limits.max_speed_v_ms / v)
    accel = k * limits.max_accel_ms2 / full
    slowdowns = 0
    while True:
        prof = fit_profile(length, rate, accel, sample_s)
        t = keyframe_times(prof.duration_s, sample_s)
        pos = _sample_clock(sm, clock, prof.at(t), frac)
        ext = keyframe_extremes(pos, t)
        ratio = max(
            ext["accel_ms2"] / limits.max_accel_ms2,
            ext["speed_h_ms"] / limits.max_speed_h_ms,
            ext["speed_v_ms"] / limits.max_speed_v_ms,
        )
        if ratio <= k or slowdowns >= max_slowdowns:
            break
        # Corner accelerations scale with the rate (not its square): slow by the full ratio.
        slow = max(ratio / k, 1.02)
        rate /= slow
        accel /= slow * slow
        slowdowns += 1
    details = {
        **base,
        "clock_rate_per_s": prof.rate,
        "clock_accel_per_s2": prof.accel,
        "slowdowns": slowdowns,
        "keyframe_max_accel_ms2": ext["accel_ms2"],
        "limits_met": bool(ratio <= k),
    }
    return ApfTiming(sm, clock, prof, t, pos, slowdowns, details, frac)
