"""Timing: shared curves under the speed and acceleration limits, on keyframes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from showgen import timing
from showgen.config import Geofence, Limits
from showgen.model import Segment, Trajectories
from showgen.validate import validate

LIMITS = Limits(
    min_separation_m=1.5,
    max_speed_h_ms=10.0,
    max_speed_v_ms=2.0,
    max_accel_ms2=4.0,
    max_altitude_m=1000.0,
    geofence=Geofence("box", ((-1e4, -1e4), (1e4, -1e4), (1e4, 1e4), (-1e4, 1e4)), 0.0, 1000.0),
)


@pytest.mark.parametrize(
    ("length", "rate", "accel", "quantum"),
    [(1.0, 0.1, 0.05, 0.5), (1.0, 10.0, 0.5, 0.5), (300.0, 4.0, 1.0, 0.25), (1e-3, 1.0, 1.0, 0.5)],
)
def test_profile_meets_bounds_and_lands_on_the_quantum(length, rate, accel, quantum) -> None:
    prof = timing.fit_profile(length, rate, accel, quantum)
    n = prof.duration_s / quantum
    assert n == pytest.approx(round(n)) and n >= 1
    assert prof.duration_s >= timing.trapezoid_duration(length, rate, accel) - 1e-12
    assert prof.duration_s < timing.trapezoid_duration(length, rate, accel) + quantum + 1e-9
    t = np.linspace(0.0, prof.duration_s, 20001)
    s = prof.at(t)
    assert s[0] == 0.0 and s[-1] == pytest.approx(length, rel=1e-12)
    assert (np.diff(s) >= -1e-15).all()
    v = np.diff(s) / np.diff(t)
    assert v.max() <= rate * (1 + 1e-6)
    a = np.diff(v) / np.diff(t)[1:]
    assert np.abs(a).max() <= accel * (1 + 1e-3)


def test_trapezoid_duration_both_shapes() -> None:
    # triangle: never reaches 10 units/s over 1 unit at 1 unit/s²
    assert timing.trapezoid_duration(1.0, 10.0, 1.0) == pytest.approx(2.0)
    # trapezoid: 100 m at 10 m/s, 4 m/s²: 10 s cruise-equivalent + 2.5 s ramps
    assert timing.trapezoid_duration(100.0, 10.0, 4.0) == pytest.approx(12.5)


def random_move(seed: int, n: int = 60) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    start = rng.uniform(-50, 50, (n, 3)) + [0, 0, 60]
    goal = start + rng.normal(0, 1, (n, 3)) * rng.uniform(0, 80, (n, 1))
    return start, goal


def as_traj(t: np.ndarray, pos: np.ndarray) -> Trajectories:
    return Trajectories(
        t=t,
        positions=pos,
        colors=np.zeros((*pos.shape[:2], 3), np.uint8),
        segments=(Segment("m", "transition", 0.0, float(t[-1]), 0, len(t) - 1),),
    )


@pytest.mark.parametrize("seed", range(5))
def test_straight_timing_never_exceeds_limits_and_is_synchronized(seed: int) -> None:
    start, goal = random_move(seed)
    prof = timing.straight_profile(start, goal, LIMITS, 0.5)
    t = timing.keyframe_times(prof.duration_s, 0.5)
    pos = timing.sample_straight(start, goal, prof.fraction(t))
    np.testing.assert_array_equal(pos[:, 0], start)  # all leave together
    np.testing.assert_allclose(pos[:, -1], goal, atol=1e-9)  # all arrive together
    # every drone at the same fraction of its own line at every keyframe
    dist = np.linalg.norm(goal - start, axis=1)
    frac = np.linalg.norm(pos - start[:, None], axis=2) / dist[:, None]
    np.testing.assert_allclose(frac, frac[:1].repeat(len(frac), 0), atol=1e-9)
    ext = timing.keyframe_extremes(pos, t)
    assert ext["speed_h_ms"] <= LIMITS.max_speed_h_ms
    assert ext["speed_v_ms"] <= LIMITS.max_speed_v_ms
    assert ext["accel_ms2"] <= LIMITS.max_accel_ms2
    res = validate(as_traj(t, pos), LIMITS)
    assert not [v for v in res.violations if v.kind in ("speed_h", "speed_v", "accel")]
    # the slowest drone sets the duration: some limit is met (to the rounding) by someone
    _, _, facts = timing.straight_rate_bounds(start, goal, LIMITS)
    fine = timing.straight_profile(start, goal, LIMITS, 1e-4)
    tight = max(
        fine.rate * facts["longest_h_m"] / LIMITS.max_speed_h_ms,
        fine.rate * facts["longest_v_m"] / LIMITS.max_speed_v_ms,
        fine.accel * facts["longest_m"] / LIMITS.max_accel_ms2,
    )
    assert tight == pytest.approx(1.0, abs=1e-3)


def test_a_move_that_stands_still_lasts_one_keyframe_step() -> None:
    p = np.zeros((3, 3))
    prof = timing.straight_profile(p, p, LIMITS, 0.5)
    assert prof.duration_s == 0.5
    assert (timing.sample_straight(p, p, prof.fraction(np.array([0.0, 0.5]))) == 0).all()


def jittery_paths(seed: int, n: int = 12, m: int = 400) -> np.ndarray:
    """APF-like paths: 0.5 m steps towards a goal with random kicks."""
    rng = np.random.default_rng(seed)
    start = rng.uniform(-20, 20, (n, 3)) + [0, 0, 10]
    goal = start + rng.uniform(-60, 60, (n, 3)) + [0, 0, 60]
    paths = np.empty((n, m, 3))
    q = start.copy()
    for k in range(m):
        paths[:, k] = q
        d = goal - q
        dist = np.linalg.norm(d, axis=1, keepdims=True)
        step = np.minimum(0.5, dist) * d / np.maximum(dist, 1e-12)
        q = q + step + rng.normal(0, 0.1, q.shape) * (dist > 1.0)
    paths[:, -1] = goal
    return paths


@pytest.mark.parametrize("seed", range(3))
def test_apf_timing_meets_limits_on_keyframes_and_ends_exactly(seed: int) -> None:
    paths = jittery_paths(seed)
    tm = timing.time_apf_paths(paths, LIMITS, 0.5)
    np.testing.assert_array_equal(tm.positions[:, 0], paths[:, 0])
    np.testing.assert_allclose(tm.positions[:, -1], paths[:, -1], atol=1e-9)
    ext = timing.keyframe_extremes(tm.positions, tm.t)
    assert ext["speed_h_ms"] <= LIMITS.max_speed_h_ms
    assert ext["speed_v_ms"] <= LIMITS.max_speed_v_ms
    assert ext["accel_ms2"] <= LIMITS.max_accel_ms2
    assert tm.t[-1] == pytest.approx(tm.profile.duration_s)
    assert (tm.profile.duration_s / 0.5) == pytest.approx(round(tm.profile.duration_s / 0.5))
    # one shared clock: every drone is at the same iteration index at every keyframe
    m = tm.profile.at(tm.t)
    np.testing.assert_allclose(timing.sample_paths(tm.paths, m), tm.positions)


def test_smoothing_keeps_ends_and_straight_lines() -> None:
    line = np.linspace([0.0, 0, 0], [10.0, 5, 3], 50)[None]
    np.testing.assert_allclose(timing.smooth_paths(line), line, atol=1e-12)
    paths = jittery_paths(7)
    sm = timing.smooth_paths(paths)
    np.testing.assert_array_equal(sm[:, 0], paths[:, 0])
    np.testing.assert_array_equal(sm[:, -1], paths[:, -1])

    # smoothing removes corner: the largest turn between steps gets smaller
    def turn(p: np.ndarray) -> float:
        return float(np.linalg.norm(np.diff(p, 2, axis=1), axis=2).max())

    assert turn(sm) < turn(paths)


def test_keyframe_times_even_and_inclusive() -> None:
    t = timing.keyframe_times(3.2, 0.5)
    assert t[0] == 0.0 and t[-1] == pytest.approx(3.2)
    assert np.diff(t).max() <= 0.5 + 1e-12
    assert len(t) == math.ceil(3.2 / 0.5) + 1


def test_arc_clock_puts_every_drone_at_the_same_fraction_of_its_path() -> None:
    paths = jittery_paths(3)
    tm = timing.time_apf_paths(paths, LIMITS, 0.5, clock="arc")
    assert tm.clock == "arc"
    np.testing.assert_array_equal(tm.positions[:, 0], paths[:, 0])
    np.testing.assert_allclose(tm.positions[:, -1], paths[:, -1], atol=1e-9)
    ext = timing.keyframe_extremes(tm.positions, tm.t)
    assert ext["accel_ms2"] <= LIMITS.max_accel_ms2
    assert ext["speed_h_ms"] <= LIMITS.max_speed_h_ms
    # a drone's path length travelled so far, over its whole length, is the clock's fraction
    sm = tm.paths
    total = np.linalg.norm(np.diff(sm, axis=1), axis=2).sum(axis=1)
    k = len(tm.t) // 3
    sigma = tm.profile.at(tm.t[k])
    dense = timing.sample_arc(sm, timing._arc_fractions(sm), np.linspace(0, sigma, 4000))
    travelled = np.linalg.norm(np.diff(dense, axis=1), axis=2).sum(axis=1)
    np.testing.assert_allclose(travelled / total, sigma, atol=2e-3)
    with pytest.raises(Exception, match="clock"):
        timing.time_apf_paths(paths, LIMITS, 0.5, clock="wall")
