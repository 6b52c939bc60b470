"""S-curve legs against figures worked out by hand from ArduPilot's formulas.

Defaults (ArduCopter 4.5): WPNAV_JERK Jm = 1 m/s^3, ATC_INPUT_TC 0.15 s, WPNAV_ACCEL
Am = 2.5 m/s^2. ``calc_scurve_jerk_and_snap``: snap Sm = 0.5 * Jm*pi/(2*0.15) = 5.23599 m/s^4,
so the jerk rise time ``tj = Jm*pi/(2*Sm) = 0.3 s``. ``calculate_path`` works on half the
leg; ``c = tj + A/Jm`` is the time of each half of the acceleration S-curve (rise to A and
back), the S-curve lasts ``2c`` and reaches ``dV = A*tj + A^2/Jm``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from showgen.autopilot import scurve as sc

SNAP = 0.5 * math.pi / (2 * 0.15)  # 5.235988 m/s^4
JERK = 1.0
ACCEL = 2.5


def _dense(legs: sc.SCurveLegs, n: int = 20001):
    t = np.linspace(0.0, float(legs.duration_s.max()) + 0.5, n)
    return t, legs.sample(np.broadcast_to(t, (legs.duration_s.size, n)))


def test_five_metre_leg_at_one_ms_lasts_7_32_s_not_the_trapezoids_5_4():
    """5 m at 1 m/s. Half-leg: At = min(2.5, 1/0.6, ...) = 1.667 >= Jm*tj = 0.3, and
    Vm = 1 < Am*tj + Am^2/Jm = 7, so solution 5 with the speed bound:
    A = (sqrt(tj^2 + 4*Vm/Jm) - tj)/2 = (sqrt(4.09) - 0.3)/2 = 0.861187 m/s^2,
    c = 0.3 + 0.861187 = 1.161187 s; the S-curve lasts 2c = 2.322375 s and covers
    Vm*2c/2 = 1.161187 m; cruise (5 - 2*1.161187)/1 = 2.677625 s.
    Total 2*2.322375 + 2.677625 = 7.322375 s. Trapezoid: 5/1 + 1/2.5 = 5.4 s."""
    legs = sc.build_legs(5.0, 1.0, ACCEL, JERK, SNAP)
    assert legs.valid[0]
    assert legs.duration_s[0] == pytest.approx(7.322375, abs=2e-6)
    assert legs.peak_speed_ms[0] == pytest.approx(1.0, abs=1e-9)
    assert legs.accel_end_s[0] == pytest.approx(2.322375, abs=2e-6)
    assert legs.end_pos_m[0, sc.SEG_ACCEL_END] == pytest.approx(1.161187, abs=2e-6)
    assert legs.end_accel_mss[0, 3] == pytest.approx(0.861187, abs=2e-6)  # top of the S
    trapezoid = 5.0 / 1.0 + 1.0 / ACCEL
    assert legs.duration_s[0] - trapezoid == pytest.approx(1.922375, abs=2e-6)


def test_long_leg_reaches_cruise_and_full_acceleration():
    """100 m at 10 m/s: Vm = 10 >= 7 and L/2 = 50 is long, so solution 7: t2 = Am/Jm - tj =
    2.2 s, t4 = (10 - 7)/2.5 = 1.2 s; S-curve 4*0.3 + 2*2.2 + 1.2 = 6.8 s covering 34 m;
    cruise (100 - 68)/10 = 3.2 s; total 16.8 s (= L/V + V/A + tj + A/Jm)."""
    legs = sc.build_legs(100.0, 10.0, ACCEL, JERK, SNAP)
    assert legs.duration_s[0] == pytest.approx(16.8, abs=1e-9)
    assert legs.accel_end_s[0] == pytest.approx(6.8, abs=1e-9)
    assert legs.end_accel_mss[0, sc.SEG_ACCEL_MAX] == pytest.approx(2.5, abs=1e-12)
    assert legs.end_time_s[0, sc.SEG_ACCEL_MAX] - legs.end_time_s[0, 3] == pytest.approx(
        1.2, abs=1e-9
    )
    t, s = _dense(legs)
    assert s.vel_ms.max() == pytest.approx(10.0, abs=1e-9)
    assert np.abs(s.accel_mss).max() == pytest.approx(2.5, abs=1e-9)
    assert np.abs(s.jerk_msss).max() == pytest.approx(1.0, abs=1e-6)


def test_leg_too_short_for_the_accel_limit():
    """2 m at 10 m/s: the half-leg (1 m) binds (solution 5, length bound). With V0 = 0 the
    distance of the S-curve is c*(A*c) = Jm*c^2*(c - tj), so c^2*(c - 0.3) = 1:
    c = 1.110659 (1.110659^2 * 0.810659 = 1.00000). A = 0.810659 m/s^2 < 2.5, peak speed
    A*tj + A^2 = 0.243198 + 0.657168 = 0.900366 m/s, no cruise, duration 4c = 4.442637 s."""
    legs = sc.build_legs(2.0, 10.0, ACCEL, JERK, SNAP)
    assert legs.duration_s[0] == pytest.approx(4.442637, abs=2e-6)
    assert legs.peak_speed_ms[0] == pytest.approx(0.900366, abs=2e-6)
    assert legs.end_accel_mss[0, 3] == pytest.approx(0.810659, abs=2e-6)
    assert legs.end_time_s[0, sc.SEG_CONST] == pytest.approx(legs.accel_end_s[0], abs=1e-12)


def test_leg_too_short_for_the_full_jerk():
    """1 cm at 1 m/s: At = min(2.5, 1/0.6, 0.005/0.36) = 0.0139 < Jm*tj = 0.3: solution 0,
    tj = min(0.3, (L*pi/(8*Sm))^(1/4), (Vm*pi/(4*Sm))^(1/3), sqrt(Am*pi/(2*Sm))) with
    L = 0.005: (0.005*pi/41.888)^(1/4) = 0.139158 s (the others 0.531, 0.866).
    Jm = 2*Sm*tj/pi = 0.463860 m/s^3 < 1, peak speed 2*Jm*tj^2 = 0.017965 m/s,
    duration 8*tj = 1.113263 s, whatever the speed limit above that."""
    legs = sc.build_legs(0.01, [1.0, 5.0], ACCEL, JERK, SNAP)
    assert legs.duration_s == pytest.approx([1.113263, 1.113263], abs=2e-6)
    assert legs.jerk_ref_msss[:, 1] == pytest.approx(0.463860, abs=2e-6)
    assert legs.peak_speed_ms == pytest.approx(0.017965, abs=2e-6)
    t, s = _dense(legs)
    assert s.pos_m[:, -1] == pytest.approx(0.01, abs=1e-12)


@pytest.mark.parametrize("length", [0.01, 0.5, 5.0, 20.0, 100.0])
def test_profile_symmetric_continuous_monotone(length):
    """Rest to rest: v(t) = v(T - t); position rises from 0 to L without a step back;
    velocity is the derivative of position and acceleration that of velocity; limits hold."""
    legs = sc.build_legs(length, 5.0, ACCEL, JERK, SNAP)
    T = float(legs.duration_s[0])
    t = np.linspace(0.0, T, 40001)
    s = legs.sample(t[None, :])
    sr = legs.sample((T - t)[None, :])
    np.testing.assert_allclose(s.vel_ms, sr.vel_ms, atol=1e-9)
    np.testing.assert_allclose(s.pos_m + sr.pos_m, length, atol=1e-9)
    assert s.pos_m[0, 0] == 0.0 and s.pos_m[0, -1] == pytest.approx(length, abs=1e-9)
    assert np.diff(s.pos_m[0]).min() >= -1e-12
    dt = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(s.pos_m[0], dt)[1:-1], s.vel_ms[0, 1:-1], atol=1e-6)
    np.testing.assert_allclose(np.gradient(s.vel_ms[0], dt)[1:-1], s.accel_mss[0, 1:-1], atol=1e-5)
    assert s.vel_ms.min() >= -1e-12 and s.vel_ms.max() <= 5.0 + 1e-12
    assert np.abs(s.accel_mss).max() <= ACCEL + 1e-12
    assert np.abs(s.jerk_msss).max() <= JERK + 1e-9


def test_sample_vectorised_matches_scalar_twin_and_time_clipping():
    legs = sc.build_tracks(
        [[0, 0, 0], [0, 0, 0], [1, 1, 1]],
        [[30, 0, 0], [3, 4, 5], [1, 1, 1]],
        5.0,
        2.5,
        1.5,
        ACCEL,
        1.0,
        JERK,
        SNAP,
    )
    assert list(legs.valid) == [True, True, False]  # zero-length leg: ArduPilot's empty path
    assert legs.duration_s[2] == 0.0
    t = np.linspace(-1.0, 20.0, 211)
    s = legs.sample(np.broadcast_to(t, (3, t.size)))
    for i, (o, d) in enumerate([([0, 0, 0], [30, 0, 0]), ([0, 0, 0], [3, 4, 5])]):
        one = sc.SCurve.calculate_track(o, d, 5.0, 2.5, 1.5, ACCEL, 1.0, SNAP, JERK)
        ref = np.array([one.javp_at(x) for x in t])
        np.testing.assert_allclose(s.pos_m[i], ref[:, 3], atol=1e-12)
        np.testing.assert_allclose(s.vel_ms[i], ref[:, 2], atol=1e-12)
    assert np.all(s.pos_m[:, t < 0] == 0.0)
    assert s.pos_m[0, -1] == pytest.approx(30.0) and s.pos_m[1, -1] == pytest.approx(math.sqrt(50))
    assert np.all(s.pos_m[2] == 0.0)
    # chunked evaluation (rows processed a few at a time) gives the same numbers
    small = legs.sample(np.broadcast_to(t, (3, t.size)), chunk_elems=300)
    np.testing.assert_array_equal(small.pos_m, s.pos_m)
    np.testing.assert_array_equal(small.accel_mss, s.accel_mss)
    # (M,) times: one per leg
    one_each = legs.sample(np.array([1.0, 2.0, 3.0]))
    assert one_each.pos_m.shape == (3,)
    assert one_each.pos_m[0] == pytest.approx(s.pos_m[0, 20])


def test_kinematic_limit_on_a_climbing_diagonal():
    """control.cpp kinematic_limit. (3,4,5): |xy| = 5, slope 1 > 2.5/10, so the climb binds:
    2.5/(5/sqrt(50)) = 2.5*sqrt(2) = 3.535534; descending the same slope 1.5*sqrt(2) =
    2.121320; (10,0,1): slope 0.1 < 0.25, the horizontal binds: 10/(10/sqrt(101)) =
    sqrt(101) = 10.049876; straight up/down: 2.5 / 1.5; level: 10. Accelerations on (3,4,5)
    with WPNAV_ACCEL 2.5, WPNAV_ACCEL_Z 1: 1*sqrt(2) = 1.414214."""
    dirs = np.array(
        [[3, 4, 5], [3, 4, -5], [10, 0, 1], [0, 0, 7], [0, 0, -7], [1, 2, 0], [0, 0, 0]], float
    )
    got = sc.kinematic_limit(dirs, 10.0, 2.5, 1.5)
    want = [2.5 * math.sqrt(2), 1.5 * math.sqrt(2), math.sqrt(101), 2.5, 1.5, 10.0, 0.0]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    speed, accel = sc.track_limits(dirs[0], 10.0, 2.5, 1.5, 2.5, 1.0)
    assert accel == pytest.approx(math.sqrt(2))
    legs = sc.build_tracks([0, 0, 0], [3, 4, 5], 10.0, 2.5, 1.5, 2.5, 1.0, JERK, SNAP)
    assert legs.speed_ms[0] == pytest.approx(2.5 * math.sqrt(2))
    np.testing.assert_allclose(legs.unit[0], np.array([3, 4, 5]) / math.sqrt(50))


def test_leg_duration_is_monotone_in_speed_and_the_tableless_one_agrees():
    """Durations never rise with the speed (the moves' bisection relies on it), and
    ``track_durations`` (calculate_path alone: the acceleration S-curve's T7 and V7, cruise
    max(0, L/V7 - T7)) is the built table's end time to 1e-14 on 20,000 random 3-D legs,
    short ones too short for their speed, acceleration or jerk included, and 0 where the
    leg is not built (zero length, a zero speed)."""
    lengths = np.array([0.05, 1.0, 5.0, 20.0, 100.0])
    v = np.linspace(0.2, 15.0, 300)
    d = sc.leg_duration(lengths[:, None], v[None, :], ACCEL, JERK, SNAP)
    assert d.shape == (5, 300)
    assert np.all(np.diff(d, axis=1) <= 1e-12)
    rng = np.random.default_rng(5)
    m = 20_000
    a = rng.uniform(-50, 50, (m, 3))
    b = a + rng.normal(0.0, 1.0, (m, 3)) * rng.choice([0.02, 0.5, 5.0, 60.0], (m, 1))
    b[:5] = a[:5]  # zero length
    xy, up, dn = rng.uniform(0.1, 12, m), rng.uniform(0.1, 5, m), rng.uniform(0.1, 3, m)
    xy[5:10] = 0.0
    args = (a, b, xy, up, dn, 2.5, 1.0, rng.uniform(0.3, 20, m), rng.uniform(1, 50, m))
    table = sc.build_tracks(*args).duration_s
    fast = sc.track_durations(*args)
    assert np.all(fast[:10] == 0.0) and np.all(table[:10] == 0.0)
    np.testing.assert_allclose(fast, table, rtol=1e-14, atol=0.0)


def test_calculate_path_rejects_and_saturates_like_ardupilot():
    pt = sc.calculate_path(SNAP, JERK, 2.0, ACCEL, 1.0, 10.0)  # V0 >= Vm: nothing to do
    assert float(pt.tj_s) == 0.0 and float(pt.jerk_msss) == 0.0
    pt = sc.calculate_path(SNAP, JERK, 0.0, ACCEL, 1.0, 0.0)  # L not positive
    assert float(pt.t4_s) == 0.0 and float(pt.tj_s) == 0.0
    bad = sc.build_legs([5.0, 5.0], [0.0, 1.0], [ACCEL, 0.0], JERK, SNAP)
    assert not bad.valid.any() and np.all(bad.duration_s == 0.0)


# ---- set_speed_max ---------------------------------------------------------------------------


def _fly(leg: sc.SCurve, t_change: float | None, speed: float, dt: float = 0.0025):
    leg = leg.copy()
    vel = []
    pos = []
    changed = t_change is None
    for _ in range(200000):
        if leg.finished():
            break
        if not changed and leg.time >= t_change - 1e-12:
            leg.set_speed_max(speed, 2.5, 1.5)
            changed = True
        p, v, _ = leg.move_from(dt)
        pos.append(p[0])
        vel.append(v[0])
    return leg, np.array(pos), np.array(vel)


def _leg(length=100.0, speed=5.0, jerk=JERK, snap=SNAP):
    return sc.SCurve.calculate_track(
        [0, 0, 0], [length, 0, 0], speed, 2.5, 1.5, ACCEL, 1.0, snap, jerk
    )


def test_set_speed_max_at_time_zero_rebuilds_the_leg():
    """t = 0: the leg is rebuilt: 100 m at 8 m/s (solution 7): 100/8 + 8/2.5 + 0.3 + 2.5 = 18.5 s."""
    leg = _leg()
    leg.set_speed_max(8.0, 2.5, 1.5)
    assert leg.time_end() == pytest.approx(18.5, abs=1e-9)
    assert leg.vel_max == 8.0


def test_set_speed_max_decrease_in_cruise():
    """100 m at 5 m/s: A = (sqrt(0.09 + 20) - 0.3)/2 = 2.091093, c = 2.391093, S-curve
    2c = 4.782187 s over 11.955467 m. At t = 10 (cruise) slow to 2: position 11.955467 +
    5*(10 - 4.782187) = 38.044533; remaining cruise 88.044533 - 38.044533 = 50 m;
    jerk_time = min(1, 0.3) = 0.3, 12*0.3 = 3.6 < 50/5, so the change 5 -> 2 is planned
    (calculate_path from 2 to 5 over 25 m, solution 5: A = (sqrt(0.09 + 12) - 0.3)/2 =
    1.588536, c = 1.888536): 3.777072 s over 3.5*3.777072 = 13.219751 m. Braking from 2 m/s
    over the rest (A = (sqrt(0.09 + 8) - 0.3)/2 = 1.272146, c = 1.572146): 3.144292 s over
    3.144292 m. Cruise at 2: (100 - 38.044533 - 13.219751 - 3.144292)/2 = 22.795712 s.
    End: 10 + 3.777072 + 22.795712 + 3.144292 = 39.717076 s."""
    leg = _leg()
    assert leg.time_end() == pytest.approx(2 * 4.782187 + (100 - 2 * 11.955467) / 5, abs=1e-5)
    leg.time = 10.0
    leg.set_speed_max(2.0, 2.5, 1.5)
    assert leg.time_end() == pytest.approx(39.717076, abs=1e-5)
    assert float(leg.tab.V[sc.SEG_SPEED_CHANGE_END]) == pytest.approx(2.0, abs=1e-9)
    assert float(leg.tab.P[sc.SEG_DECEL_END]) == pytest.approx(100.0, abs=1e-9)
    # continuity: the state at t = 10 is unchanged
    _, a, v, p = leg.javp_at(10.0)
    assert (p, v, a) == pytest.approx((38.044533, 5.0, 0.0), abs=1e-5)


def test_set_speed_max_increase_in_cruise():
    """Same leg, at t = 10 speed up to 8: 50/(12*0.3) = 13.9 > 5, Vm = min(8, 13.9) = 8;
    5 -> 8 over 25 m: 3.777072 s over 6.5*3.777072 = 24.550968 m. Braking from 8
    (solution 7: t2 = 2.2, t4 = (8 - 7)/2.5 = 0.4): 6.0 s over 24 m. Cruise at 8:
    (100 - 38.044533 - 24.550968 - 24)/8 = 1.675562 s. End 10 + 3.777072 + 1.675562 + 6 =
    21.452634 s."""
    leg = _leg()
    leg.time = 10.0
    leg.set_speed_max(8.0, 2.5, 1.5)
    assert leg.time_end() == pytest.approx(21.452634, abs=1e-5)
    assert float(leg.tab.V[sc.SEG_SPEED_CHANGE_END]) == pytest.approx(8.0, abs=1e-9)


def test_set_speed_max_during_acceleration_cannot_cut_a_jerk_limited_rise():
    """Default jerk, 5 m/s: 5 < 7 so there is no constant-acceleration segment 4 to cut.
    A slow-down to 2 at t = 1 (mid S-curve) waits for the S-curve to reach 5 m/s, then
    plans 5 -> 2 from its end (4.782187 s): 3.777072 s / 13.219751 m, brake 3.144292 s /
    3.144292 m; cruise (100 - 11.955467 - 13.219751 - 3.144292)/2 = 35.840245 s.
    End 4.782187 + 3.777072 + 35.840245 + 3.144292 = 47.543796 s."""
    leg, pos, vel = _fly(_leg(), 1.0, 2.0)
    assert vel.max() == pytest.approx(5.0, abs=1e-9)
    assert leg.time_end() == pytest.approx(47.543796, abs=1e-5)
    assert pos[-1] == pytest.approx(100.0, abs=1e-9)
    assert np.diff(pos).min() >= -1e-12


def test_set_speed_max_during_constant_acceleration_cuts_it_short():
    """WPNAV_JERK 20 (snap 0.5*20*pi/0.3 = 104.7198, tj 0.3): 100 m at 10 m/s has
    Am/Jm = 0.125 < tj, so solution 2 from rest: tj = min(0.3, 0.5533, 0.4217,
    sqrt(2.5*pi/209.44) = 0.193649) = 0.193649 s, A = 2.5, t4 = (10 - 2*2.5*0.193649)/2.5 =
    3.612702 s, segment 4 from 2tj = 0.387298 to 4.0 s. Slowing to 5 at t = 1:
    Vmin = 10 - 2.5*(4.0 - 1.0) = 2.5 < 5, so the S-curve is re-planned to 5 m/s from rest:
    like a 5 m/s leg, L/V + V/A + 2tj = 20 + 2 + 0.387298 = 22.387298 s. At t = 3.5:
    Vmin = 10 - 2.5*0.5 = 8.75: the rise tops out at 8.75 m/s, then slows to 5."""
    snap = 0.5 * 20 * math.pi / 0.3
    base = _leg(speed=10.0, jerk=20.0, snap=snap)
    assert float(base.tab.T[sc.SEG_ACCEL_MAX]) == pytest.approx(4.0, abs=1e-6)
    assert float(base.tab.T[3]) == pytest.approx(0.387298, abs=1e-6)
    leg, pos, vel = _fly(base, 1.0, 5.0, dt=0.001)
    assert leg.time_end() == pytest.approx(22.387298, abs=1e-5)
    assert vel.max() == pytest.approx(5.0, abs=1e-9)
    leg, pos, vel = _fly(base, 3.5, 5.0, dt=0.001)
    assert vel.max() == pytest.approx(8.75, abs=1e-6)
    assert float(leg.tab.V[sc.SEG_SPEED_CHANGE_END]) == pytest.approx(5.0, abs=1e-9)
    assert pos[-1] == pytest.approx(100.0, abs=1e-9)


def test_set_speed_max_no_effect_once_braking_or_without_cruise():
    """Once deceleration has begun (t >= end of segment 15) only vel_max changes; a leg
    with no cruise (20 m at 5 m/s peaks at 4.43 m/s) has no room for a speed change."""
    leg = _leg()
    end = leg.time_end()
    leg.time = float(leg.tab.T[sc.SEG_CONST]) + 0.1
    leg.set_speed_max(2.0, 2.5, 1.5)
    assert leg.time_end() == end and leg.vel_max == 2.0
    short = _leg(length=20.0)
    assert float(short.tab.V[sc.SEG_ACCEL_END]) == pytest.approx(4.426307, abs=1e-5)
    end = short.time_end()
    short.time = 1.0
    short.set_speed_max(2.0, 2.5, 1.5)
    assert short.time_end() == pytest.approx(end, abs=1e-12)


def test_set_speed_max_speed_change_needs_twelve_jerk_times_of_cruise():
    """4.5's jerk_time = min(powf(x, 1/3), tj) is min(1 s, tj) (integer 1/3 == 0). With
    ATC_ACCEL_R_MAX 10 deg/s/s the snap is 0.5*g*radians(10) = 0.855792 m/s^4 and
    tj = pi/(2*0.855792) = 1.835489 s, so jerk_time = 1 s: a slow-down from 5 m/s needs
    more than 12 s of remaining cruise (60 m), not 12*1.835 = 22 s (110 m)."""
    snap = 0.5 * 9.80665 * math.radians(10.0)
    leg = _leg(length=300.0, snap=snap)
    v7 = float(leg.tab.V[sc.SEG_ACCEL_END])
    assert v7 == pytest.approx(5.0)
    p7, p15 = float(leg.tab.P[sc.SEG_ACCEL_END]), float(leg.tab.P[sc.SEG_CONST])
    t7 = float(leg.tab.T[sc.SEG_ACCEL_END])
    # place the change so that 80 m of cruise remain: 12 s < 16 s < 22 s
    t = t7 + (p15 - p7 - 80.0) / 5.0
    leg.time = t
    leg.set_speed_max(2.0, 2.5, 1.5)
    assert float(leg.tab.V[sc.SEG_SPEED_CHANGE_END]) == pytest.approx(2.0, abs=1e-9)
    # with only 50 m (10 s) left the change does not fit and the leg keeps 5 m/s
    leg2 = _leg(length=300.0, snap=snap)
    leg2.time = t7 + (p15 - p7 - 50.0) / 5.0
    leg2.set_speed_max(2.0, 2.5, 1.5)
    assert float(leg2.tab.V[sc.SEG_SPEED_CHANGE_END]) == pytest.approx(5.0, abs=1e-9)


def test_set_speed_max_speed_change_below_full_jerk_uses_fixed_tj():
    """WPNAV_JERK 20 (tj = 0.3 s), 100 m at 10 m/s: 14.387298 s, S-curve to 4.387298 s /
    21.936492 m. At t = 6 slow to 5: position 21.936492 + 10*1.612702 = 38.063508, cruise
    left 78.063508 - 38.063508 = 40 m; 12*0.3 = 3.6 < 40/10 so the change is planned with
    calculate_path(V0 = 5, Vm = 10, 20 m): At = min(2.5, 5/0.6, ...) = 2.5 < Jm*tj = 6 and
    V0 > 0, so Am = 2.5, Jm = 2.5/0.3 = 8.333 at the fixed tj (solution 2),
    t4 = (5 - 0.75 - 2.5^2/8.333)/2.5 = 1.4 s: the change lasts 4*0.3 + 1.4 = 2.6 s over
    7.5*2.6 = 19.5 m. Braking from 5 (solution 2 from rest, tj = sqrt(2.5*pi/209.44) =
    0.193649): 2*0.193649 + 5/2.5 = 2.387298 s over 5.968246 m. Cruise at 5:
    (100 - 38.063508 - 19.5 - 5.968246)/5 = 7.293649 s. End 6 + 2.6 + 7.293649 + 2.387298 =
    18.280947 s."""
    snap = 0.5 * 20 * math.pi / 0.3
    leg = _leg(speed=10.0, jerk=20.0, snap=snap)
    assert leg.time_end() == pytest.approx(14.387298, abs=1e-6)
    leg.time = 6.0
    leg.set_speed_max(5.0, 2.5, 1.5)
    assert float(leg.tab.jref[sc.SEG_ACCEL_END + 1]) == pytest.approx(-2.5 / 0.3, abs=1e-9)
    assert float(leg.tab.T[sc.SEG_SPEED_CHANGE_END]) == pytest.approx(8.6, abs=1e-9)
    assert float(leg.tab.P[sc.SEG_SPEED_CHANGE_END]) == pytest.approx(38.063508 + 19.5, abs=1e-5)
    assert leg.time_end() == pytest.approx(18.280947, abs=2e-6)
