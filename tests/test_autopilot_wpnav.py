"""AC_WPNav rules: jerk and snap, corner acceleration, fly-through blending of legs.

Hand figures use ArduCopter 4.5 defaults (WPNAV_JERK 1, ATC_INPUT_TC 0.15, WPNAV_ACCEL
2.5 m/s^2, WPNAV_ACCEL_Z 1, WPNAV_RADIUS 2 m, SCHED_LOOP_RATE 400 Hz, dt = 0.0025 s).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from showgen.autopilot import scurve as sc
from showgen.autopilot import wpnav as wn

G = 9.80665
DT = 0.0025


def test_jerk_and_snap_defaults():
    """ATC_RATE_R/P_MAX 0: jerk = WPNAV_JERK = 1; snap = 0.5*min(1*pi/(2*0.15),
    g*radians(1100) = 188.27) = 5.235988 m/s^4 (tj = 0.3 s)."""
    jerk, snap = wn.scurve_jerk_snap(wn.WPNavParams())
    assert jerk == 1.0
    assert snap == pytest.approx(0.5 * math.pi / 0.3, rel=1e-12)
    assert snap == pytest.approx(5.235988, abs=1e-6)


def test_jerk_and_snap_with_rate_and_accel_limits_binding():
    """ATC_RATE_R_MAX 5, ATC_RATE_P_MAX 10 deg/s, WPNAV_JERK 20: jerk = min(20,
    g*radians(5)) = 0.855792; snap = 0.5*0.855792*pi/0.3 = 4.480915 (accel term 188 does not
    bind). ATC_ACCEL_R_MAX 1000 cdeg/s/s (10 deg/s/s) with WPNAV_JERK 1: snap =
    0.5*min(10.472, g*radians(10) = 1.711583) = 0.855792. ATC_INPUT_TC 0.05 is floored at
    0.1: snap = 0.5*pi/0.2 = 7.853982. WPNAV_JERK 0 becomes WPNAV_ACCEL in cm/s/s = 250:
    snap = 0.5*min(250*pi/0.3, 188.2662) = 94.1371."""
    p = wn.WPNavParams.from_ardupilot({"ATC_RATE_R_MAX": 5, "ATC_RATE_P_MAX": 10, "WPNAV_JERK": 20})
    jerk, snap = wn.scurve_jerk_snap(p)
    assert jerk == pytest.approx(0.855792, abs=1e-6)
    assert snap == pytest.approx(4.480915, abs=1e-6)
    p = wn.WPNavParams.from_ardupilot({"ATC_ACCEL_R_MAX": 1000})
    assert wn.scurve_jerk_snap(p) == pytest.approx((1.0, 0.855792), abs=1e-6)
    assert wn.scurve_jerk_snap(wn.WPNavParams(input_tc_s=0.05))[1] == pytest.approx(
        7.853982, abs=1e-6
    )
    jerk, snap = wn.scurve_jerk_snap(wn.WPNavParams(jerk_msss=0.0))
    assert jerk == 250.0
    assert snap == pytest.approx(0.5 * G * math.radians(1100.0), rel=1e-12)


def test_parameter_units_convert_in_one_place():
    p = wn.WPNavParams.from_ardupilot(
        {"WPNAV_SPEED": 500, "WPNAV_RADIUS": 150, "ATC_ACCEL_P_MAX": 72000}
    )
    assert (p.speed_xy_ms, p.radius_m, p.accel_p_max_degss) == (5.0, 1.5, 720.0)
    back = p.to_ardupilot()
    assert back["WPNAV_SPEED"] == pytest.approx(500) and back["ATC_ACCEL_R_MAX"] == pytest.approx(
        110000
    )
    assert back["WPNAV_ACCEL_Z"] == pytest.approx(100) and back["SCHED_LOOP_RATE"] == 400


def test_corner_acceleration():
    """WPNAV_ACCEL_C 0 -> 2*WPNAV_ACCEL = 5 m/s^2; 300 cm/s/s -> 3."""
    assert wn.corner_accel_mss(wn.WPNavParams()) == 5.0
    assert wn.corner_accel_mss(wn.WPNavParams.from_ardupilot({"WPNAV_ACCEL_C": 300})) == 3.0


def test_single_stop_leg_reached_at_its_duration_rounded_up_to_the_loop():
    """5 m at 1 m/s lasts 7.322375 s: finished in step ceil(7.322375/0.0025) = 2929, t = 7.3225."""
    r = wn.fly_legs([[0, 0, 0], [5, 0, 0]], leg_speeds_ms=(1.0, 2.5, 1.5))
    assert r.reached_s[0] == pytest.approx(7.3225, abs=1e-9)
    np.testing.assert_allclose(r.pos_m[-1], [5, 0, 0], atol=1e-9)
    np.testing.assert_allclose(np.diff(r.t_s), DT)


def test_collinear_fly_through_holds_the_peak_speed():
    """Two 10 m legs at 5 m/s: each peaks at A*tj + A^2 with c^2*(c - 0.3) = 5, c = 1.816051,
    A = 1.516051, peak 2.753226 m/s, duration D = 4c = 7.264205 s, no cruise. 4.5: the
    window opens at t >= T15 - T4(next) once half the track is covered, and
    ``remaining < D/2`` needs t > D/2 = 3.632102: first step end 3.6325, so the next clock
    starts at 3.63. The predicted turn mid point is the waypoint itself (symmetry), speed
    2*v(D/4) = peak < 5, acceleration 0. Each leg's speed is peak - v(s) and v(s), so the
    sum holds the peak. Leg 1 counts reached when next clock >= remaining:
    k >= (D/dt + 1452)/2 = 2178.8, t = 5.4475; leg 2 ends at 3.63 + D = 10.8942 -> 10.895."""
    for version in ("4.5", "4.6"):
        r = wn.fly_legs(
            [[0, 0, 0], [10, 0, 0], [20, 0, 0]], leg_speeds_ms=(5.0, 2.5, 1.5), version=version
        )
        assert r.clock_start_s[1] == pytest.approx(3.63, abs=1e-9)
        assert r.reached_s == pytest.approx([5.4475, 10.895], abs=1e-9)
        speed = np.linalg.norm(r.vel_ms, axis=1)
        blend = (r.t_s > 3.7) & (r.t_s < 7.2)
        assert speed[blend] == pytest.approx(2.753226, abs=0.005)
        assert speed[blend].min() > 2.75
        assert r.pos_m[-1] == pytest.approx([20, 0, 0], abs=1e-9)


def _turn_mid(o, w, d, speed, t_this, p: wn.WPNavParams):
    """Turn mid point predicted by advance_target_along_track with this leg's clock at t_this."""
    jerk, snap = wn.scurve_jerk_snap(p)
    a = sc.SCurve.calculate_track(o, w, speed, 2.5, 1.5, 2.5, 1.0, snap, jerk)
    b = sc.SCurve.calculate_track(w, d, speed, 2.5, 1.5, 2.5, 1.0, snap, jerk)
    rem = a.time_end() - t_this
    pa, va, aa = a.at_time(t_this + 0.5 * rem)
    pb, vb, ab = b.at_time(0.5 * rem)
    return pa - a.track + pb, va + vb, aa + ab, a, b


@pytest.mark.parametrize("radius", [2.0, 0.5, 0.05])
def test_corner_blend_starts_when_the_turn_mid_point_is_within_wpnav_radius(radius):
    """90 deg corner, 20 m legs at 5 m/s (each 9.036878 s, peak 4.426 m/s). The next leg's
    clock starts at the first loop whose predicted mid point is within WPNAV_RADIUS (the
    speed and corner-acceleration tests pass: |v_xy| < 4.43 < 5, |a| < 5); the leg counts
    reached half way through the blend: reached = (D + clock_start)/2 within a step."""
    p = wn.WPNavParams(radius_m=radius)
    o, w, d = [0, 0, 0], [20, 0, 0], [20, 20, 0]
    r = wn.fly_legs([o, w, d], p, leg_speeds_ms=(5.0, 2.5, 1.5))
    start = float(r.clock_start_s[1])
    k = round(start / DT) + 1  # this leg's clock at the test
    pos, vel, acc, a, b = _turn_mid(o, w, d, 5.0, k * DT, p)
    assert np.linalg.norm(pos) < radius
    assert math.hypot(vel[0], vel[1]) < 5.0 and math.hypot(acc[0], acc[1]) < 5.0
    pos_before, *_ = _turn_mid(o, w, d, 5.0, (k - 1) * DT, p)
    assert np.linalg.norm(pos_before) >= radius
    assert k * DT >= a.time_turn_out() - b.time_turn_in()
    assert r.reached_s[0] == pytest.approx(0.5 * (a.time_end() + start), abs=1.5 * DT)
    cut = np.min(np.linalg.norm(r.pos_m - np.array(w, float), axis=1))
    assert cut == pytest.approx(radius, abs=0.01)


def test_smaller_radius_turns_later_and_slower():
    out = {}
    for radius in (2.0, 0.5, 0.05):
        r = wn.fly_legs(
            [[0, 0, 0], [20, 0, 0], [20, 20, 0]], wn.WPNavParams(radius_m=radius), leg_speeds_ms=5.0
        )
        speed = np.linalg.norm(r.vel_ms, axis=1)
        mid = (r.t_s > 5.0) & (r.t_s < r.reached_s[1] - 3.0)
        out[radius] = (r.clock_start_s[1], speed[mid].min(), r.reached_s[1])
    assert out[2.0][0] < out[0.5][0] < out[0.05][0]
    assert out[2.0][1] > out[0.5][1] > out[0.05][1]
    assert out[0.05][1] < 0.3  # nearly a stop at the 5 cm minimum radius
    assert out[2.0][2] < out[0.5][2] < out[0.05][2]


def test_climbing_corner_46_also_tests_3d_speed_and_vertical_accel():
    """Level leg then a 10 m climb (its track speed 2.5, accel 1 m/s^2). 4.5 compares only
    the horizontal speed and acceleration of the turn mid point; 4.6 the 3-D speed against
    min(5, 2.5) and |a_z| against WPNAV_ACCEL_Z = 1, so it starts the blend later."""
    pts = [[0, 0, 0], [20, 0, 0], [20, 0, 10]]
    r45 = wn.fly_legs(pts, leg_speeds_ms=(5.0, 2.5, 1.5), version="4.5")
    r46 = wn.fly_legs(pts, leg_speeds_ms=(5.0, 2.5, 1.5), version="4.6")
    assert r46.clock_start_s[1] > r45.clock_start_s[1] + 0.5
    p = wn.WPNavParams()
    k = round(r45.clock_start_s[1] / DT) + 1
    pos, vel, acc, a, b = _turn_mid(*pts, 5.0, k * DT, p)
    assert np.linalg.norm(pos) < 2.0 and math.hypot(vel[0], vel[1]) < 2.5
    assert np.linalg.norm(vel) >= 2.5 or abs(acc[2]) >= 1.0  # what 4.6 refuses
    k = round(r46.clock_start_s[1] / DT) + 1
    pos, vel, acc, a, b = _turn_mid(*pts, 5.0, k * DT, p)
    assert np.linalg.norm(vel) < 2.5 and abs(acc[2]) < 1.0 and np.linalg.norm(pos) < 2.0
    for r in (r45, r46):
        assert r.pos_m[-1] == pytest.approx([20, 0, 10], abs=1e-9)


def test_stop_waypoint_then_next_leg_from_rest():
    """fast False: leg 2 is built when leg 1 is reached and starts from rest: the two 5 m
    legs at 1 m/s take 2929 steps each (7.3225 s, see above)."""
    r = wn.fly_legs(
        [[0, 0, 0], [5, 0, 0], [5, 5, 0]], leg_speeds_ms=(1.0, 2.5, 1.5), fast=[False, False]
    )
    assert r.reached_s == pytest.approx([7.3225, 14.645], abs=1e-9)
    assert r.leg_start_s[1] == pytest.approx(7.3225) and r.clock_start_s[1] == pytest.approx(7.3225)
    i = np.searchsorted(r.t_s, 7.3225)
    assert np.linalg.norm(r.vel_ms[i]) < 1e-9


def test_speed_change_mid_leg_reaches_set_speed_max_figure():
    """100 m at 5 m/s slowed to 2 m/s at t = 10: 39.717076 s (test_autopilot_scurve),
    finished in step ceil(39.717076/0.0025) = 15887 -> 39.7175 s."""
    r = wn.fly_legs(
        [[0, 0, 0], [100, 0, 0]],
        leg_speeds_ms=(5.0, 2.5, 1.5),
        speed_changes=[(10.0, 2.0, 2.5, 1.5)],
    )
    assert r.reached_s[0] == pytest.approx(39.7175, abs=1e-9)
