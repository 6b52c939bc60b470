"""The validator: continuous-time separation, kinematic limits, altitude and geofence."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from showgen.config import Geofence, Limits
from showgen.model import Segment, Trajectories
from showgen.validate import describe, separation_pairs, summary_text, validate

LIMITS = Limits(
    min_separation_m=1.5,
    max_speed_h_ms=10.0,
    max_speed_v_ms=2.0,
    max_accel_ms2=4.0,
    max_altitude_m=150.0,
    geofence=Geofence(
        kind="box",
        polygon_en_m=((-200.0, -200.0), (200.0, -200.0), (200.0, 200.0), (-200.0, 200.0)),
        min_altitude_m=0.0,
        max_altitude_m=150.0,
    ),
)


def traj(t: np.ndarray, positions: np.ndarray, segments=None) -> Trajectories:
    positions = np.asarray(positions, dtype=np.float64)
    n, k = positions.shape[:2]
    segs = segments or (Segment("all", "transition", float(t[0]), float(t[-1]), 0, k - 1),)
    return Trajectories(
        t=np.asarray(t, dtype=np.float64),
        positions=positions,
        colors=np.zeros((n, k, 3), dtype=np.uint8),
        segments=tuple(segs),
    )


def crossing(z_offset: float, spectators: int = 20) -> Trajectories:
    """Drone 1 flies east, drone 2 north, both 2 m/s, over the same point at t = 5 s.

    Keyframes every 2 s, so the closest approach falls mid-interval (t = 4..6), where no
    keyframe sees it: at t = 4 and 6 they are 2.87 m apart.
    """
    t = np.arange(0.0, 10.1, 2.0)
    a = np.stack([2 * t - 10, np.zeros_like(t), np.full_like(t, 20.0)], axis=1)
    b = np.stack([np.zeros_like(t), 2 * t - 10, np.full_like(t, 20.0 + z_offset)], axis=1)
    rng = np.random.default_rng(1)
    # far-away spectators hovering on a 5 m grid, to give the KD-tree something to prune
    grid = np.stack(np.meshgrid(np.arange(spectators) * 5.0, [60.0], [30.0]), -1).reshape(-1, 3)
    spec = np.repeat(grid[:, None, :], len(t), axis=1) + rng.normal(0, 0.01, (len(grid), 1, 3))
    return traj(t, np.concatenate([a[None], b[None], spec], axis=0))


def test_planted_near_collision_is_found_mid_segment() -> None:
    tr = crossing(0.5)
    key_d = np.sqrt(((tr.positions[0] - tr.positions[1]) ** 2).sum(axis=1))
    assert key_d.min() > 2.8  # invisible at the keyframes
    res = validate(tr, LIMITS)
    assert not res.ok
    sep = [v for v in res.violations if v.kind == "separation"]
    assert len(sep) == 1
    v = sep[0]
    assert v.drones == (1, 2)
    assert v.t_s == pytest.approx(5.0, abs=1e-9)
    assert v.value == pytest.approx(0.5, abs=1e-9)
    assert res.min_separation_m == pytest.approx(0.5, abs=1e-9)
    assert res.min_separation_at[:2] == (0, 1)  # 0-based indices, like every array
    line = describe(res)
    assert "drones 1 and 2" in line and "0.50 m" in line and "t = 5.00 s" in line
    assert "UNSAFE" in summary_text(res, LIMITS)


def test_safe_crossing_reports_nothing() -> None:
    res = validate(crossing(3.0), LIMITS)
    assert res.ok, describe(res)
    assert res.min_separation_m == pytest.approx(3.0, abs=1e-9)
    assert describe(res).startswith("safe")
    assert "SAFE" in summary_text(res, LIMITS)


def brute_force_min(positions: np.ndarray) -> np.ndarray:
    """(N, N) exact minimum distance of every pair over every linear interval: O(N²) per interval."""
    n, k = positions.shape[:2]
    best = np.full((n, n), np.inf)
    for s in range(k - 1):
        a, b = positions[:, s], positions[:, s + 1]
        r0 = a[:, None] - a[None]
        dr = (b - a)[:, None] - (b - a)[None]
        # |r0 + u dr|² = A u² + B u + C on u in [0, 1]: check both ends and the vertex
        qa = (dr * dr).sum(-1)
        qb = 2 * (r0 * dr).sum(-1)
        qc = (r0 * r0).sum(-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            vertex = np.clip(np.where(qa > 0, -qb / (2 * qa), 0.0), 0, 1)
        cand = [qc, qa + qb + qc, qa * vertex**2 + qb * vertex + qc]
        best = np.minimum(best, np.sqrt(np.maximum(np.min(cand, axis=0), 0)))
    best[np.arange(n), np.arange(n)] = np.inf
    return best


@pytest.mark.parametrize("seed", range(6))
def test_kdtree_separation_equals_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, k = 40, 7
    start = rng.uniform(0, 12, (n, 3))
    steps = rng.normal(0, 1.5, (n, k - 1, 3)) * rng.uniform(0, 2, (n, 1, 1))
    pos = np.concatenate([start[:, None], start[:, None] + np.cumsum(steps, axis=1)], axis=1)
    t = np.cumsum(np.r_[0.0, rng.uniform(0.2, 1.0, k - 1)])
    radius = 3.0
    i, j, _, d = separation_pairs(traj(t, pos), radius)
    got = np.full((n, n), np.inf)
    np.minimum.at(got, (i, j), d)
    ref = brute_force_min(pos)
    ref = np.triu(ref, 1) + np.tril(np.full((n, n), np.inf))
    ref[ref >= radius] = np.inf
    assert np.isfinite(ref).sum() > 10  # the case has close pairs
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(ref))
    np.testing.assert_allclose(got[np.isfinite(ref)], ref[np.isfinite(ref)], atol=1e-9)
    res = validate(
        traj(t, pos),
        dataclasses.replace(LIMITS, max_speed_h_ms=1e3, max_speed_v_ms=1e3, max_accel_ms2=1e4),
    )
    assert res.min_separation_m == pytest.approx(np.min(ref), abs=1e-9)


def one_drone(points: list[tuple[float, float, float]], dt: float = 1.0) -> Trajectories:
    p = np.asarray(points, dtype=np.float64)[None]
    return traj(np.arange(p.shape[1]) * dt, p)


def kinds(res) -> dict[str, object]:
    return {v.kind: v for v in res.violations}


def test_speed_violations_name_drone_time_and_value() -> None:
    # horizontal: 12 m/s during the second interval (t = 1..2)
    tr = one_drone([(0, 0, 20), (5, 0, 20), (17, 0, 20), (22, 0, 20), (22, 0, 20)])
    v = kinds(validate(tr, dataclasses.replace(LIMITS, max_accel_ms2=100.0)))
    assert set(v) == {"speed_h"}
    assert v["speed_h"].drones == (1,)
    assert v["speed_h"].value == pytest.approx(12.0)
    assert v["speed_h"].t_s == pytest.approx(1.0)
    # vertical: 3 m/s
    tr = one_drone([(0, 0, 20), (0, 0, 21), (0, 0, 24), (0, 0, 25), (0, 0, 25)])
    v = kinds(validate(tr, LIMITS))
    assert set(v) == {"speed_v"}
    assert v["speed_v"].value == pytest.approx(3.0)


def test_acceleration_violation_and_rest_at_both_ends() -> None:
    # 8 m/s reached in one 1 s interval from rest: 8 m/s² at t = 0
    tr = one_drone([(0, 0, 20), (8, 0, 20), (16, 0, 20), (24, 0, 20), (24, 0, 20)])
    res = validate(tr, LIMITS)
    v = kinds(res)
    assert set(v) == {"accel"}
    assert v["accel"].value == pytest.approx(8.0)
    assert res.max_accel_ms2 == pytest.approx(8.0)
    # within limits with a gentle ramp: 2, 4, 4, 2 m/s
    tr = one_drone([(0, 0, 20), (2, 0, 20), (6, 0, 20), (10, 0, 20), (12, 0, 20), (12, 0, 20)])
    assert validate(tr, LIMITS).ok


def test_ceiling_min_altitude_and_geofence() -> None:
    tr = one_drone([(0, 0, 140), (0, 0, 141), (0, 0, 142)], dt=1.0)
    res = validate(tr, dataclasses.replace(LIMITS, max_altitude_m=141.5))
    v = kinds(res)
    assert set(v) == {"ceiling"} and v["ceiling"].value == pytest.approx(142.0)
    # outside the 400 m box by 5 m
    tr = one_drone([(195, 0, 20), (200, 0, 20), (205, 0, 20), (205, 0, 20)], dt=2.0)
    v = kinds(validate(tr, LIMITS))
    assert set(v) == {"geofence"} and v["geofence"].value == pytest.approx(5.0)
    assert v["geofence"].t_s == pytest.approx(4.0)
    # below the minimum altitude in the air (not in a takeoff column)
    low = dataclasses.replace(
        LIMITS, geofence=dataclasses.replace(LIMITS.geofence, min_altitude_m=10.0)
    )
    tr = one_drone([(0, 0, 8), (1, 0, 8), (2, 0, 8), (2, 0, 8)], dt=2.0)
    v = kinds(validate(tr, low))
    assert set(v) == {"altitude"} and v["altitude"].value == pytest.approx(8.0)


def test_non_convex_geofence_catches_a_cut_corner() -> None:
    # an L-shaped fence: the drone flies between two inside points across the missing corner
    poly = ((0.0, 0.0), (100.0, 0.0), (100.0, 40.0), (40.0, 40.0), (40.0, 100.0), (0.0, 100.0))
    lim = dataclasses.replace(
        LIMITS, geofence=dataclasses.replace(LIMITS.geofence, kind="polygon", polygon_en_m=poly)
    )
    tr = one_drone([(90, 30, 20), (90, 30, 20), (30, 90, 20), (30, 90, 20)], dt=20.0)
    v = kinds(validate(tr, dataclasses.replace(lim, max_speed_h_ms=50.0)))
    assert set(v) == {"geofence"}
    tr = one_drone([(90, 30, 20), (90, 30, 20), (30, 30, 20), (30, 90, 20), (30, 90, 20)], dt=20)
    assert validate(tr, lim).ok


def test_ground_slots_are_exempt_from_min_altitude_and_separation() -> None:
    """Drones climbing out of a 1 m launch grid (closer than 1.5 m) in their own columns."""
    n, k = 4, 11
    xy = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], dtype=np.float64)
    z = np.linspace(0.0, 5.0, k)
    pos = np.zeros((n, k, 3))
    pos[:, :, :2] = xy[:, None, :]
    pos[:, :, 2] = z[None, :]
    t = np.arange(k) * 1.0
    low = dataclasses.replace(
        LIMITS, geofence=dataclasses.replace(LIMITS.geofence, min_altitude_m=3.0)
    )
    res = validate(traj(t, pos, [Segment("takeoff", "takeoff", 0.0, 10.0, 0, k - 1)]), low)
    assert res.ok, describe(res)
    # the same motion called a transition is not exempt
    res = validate(traj(t, pos), low)
    assert {v.kind for v in res.violations} == {"separation", "altitude"}


def test_closest_approach_time_off_centre_matches_fine_sampling() -> None:
    """Drone 2 lags by 0.5 s: closest at t = 5.25 s, sqrt(0.75) m, inside keyframes 4..6."""
    t = np.arange(0.0, 10.1, 2.0)
    a = np.stack([2 * t - 10, np.zeros_like(t), np.full_like(t, 20.0)], axis=1)
    b = np.stack([np.zeros_like(t), 2 * t - 11, np.full_like(t, 20.5)], axis=1)
    res = validate(traj(t, np.stack([a, b])), LIMITS)
    fine = np.linspace(0, 10, 200_001)
    pa = np.stack([2 * fine - 10, 0 * fine, 20 + 0 * fine], 1)
    pb = np.stack([0 * fine, 2 * fine - 11, 20.5 + 0 * fine], 1)
    d = np.linalg.norm(pa - pb, axis=1)
    (v,) = [v for v in res.violations if v.kind == "separation"]
    assert v.value == pytest.approx(d.min(), abs=1e-6)
    assert v.value == pytest.approx(np.sqrt(0.75), abs=1e-9)
    assert v.t_s == pytest.approx(fine[d.argmin()], abs=1e-4)
    assert v.t_s == pytest.approx(5.25, abs=1e-9)
