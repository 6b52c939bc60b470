"""The auto takeoff climb and the landing descent, against hand figures from ArduPilot 4.5.5.

Defaults: WPNAV_ACCEL_Z a = 1 m/s², PSC_JERK_Z j = 5 m/s³ (AC_PosControl::
set_max_speed_accel_z keeps min(5, min(g, 1) * 2*pi*20/5 = 25.1) = 5), PSC_POSZ_P 1,
LAND_ALT_LOW 10 m, LAND_SPEED 0.5 m/s, WPNAV_SPEED_DN 1.5 m/s. Velocities are read back
from the 400 Hz positions: v_k = 1.5 fd_k - 0.5 fd_(k-1) (fd the finite difference; exact
to O(j dt^2) for update_pos_vel_accel's p += v dt + a dt²/2, v += a dt).
"""

from __future__ import annotations

import numpy as np
import pytest

from showgen.autopilot import vertical
from showgen.autopilot.params import LOOP_DT_S, CopterParams

DEFAULT = CopterParams()


def _velocity(prof: vertical.VerticalProfile) -> tuple[np.ndarray, np.ndarray]:
    """(heights from tick 2 on, their velocities)."""
    fd = np.diff(prof.dz_m) / LOOP_DT_S
    return prof.dz_m[2:], 1.5 * fd[1:] - 0.5 * fd[:-1]


@pytest.mark.parametrize(
    ("climb", "v_up", "binding"),
    [(5.0, 1.0, "rate"), (5.0, 2.5, "altitude"), (20.0, 2.5, "altitude")],
)
def test_takeoff_complete_at_the_first_tick_within_stop_distance_and_under_10_percent(
    climb, v_up, binding
):
    """_AutoTakeoff::run: complete when the target is within stop = 0.5*(0.1*v)²/a of the
    altitude and the climb rate under 0.1*v: v 1 -> stop 0.005 m, rate 0.1 m/s; v 2.5 ->
    stop 0.03125 m, rate 0.25 m/s. The profile ends at the first tick where both hold.
    5 m at 1 m/s: the altitude is within 5 mm before the rate falls under 0.1 (the rate
    decides); 5 m at 2.5 m/s the rate is under 0.25 first (the altitude decides)."""
    prof = vertical.takeoff_climb(climb, v_up, DEFAULT)
    z, v = _velocity(prof)
    stop = 0.5 * (0.1 * v_up) ** 2 / 1.0
    done = (z >= climb - stop) & (v < 0.1 * v_up)
    assert np.flatnonzero(done)[0] == len(z) - 1  # the last tick, and no earlier one
    assert prof.duration_s == pytest.approx((len(prof.dz_m) - 1) * LOOP_DT_S)
    before_alt, before_rate = z[-2] >= climb - stop, v[-2] < 0.1 * v_up
    assert (before_alt, before_rate) == ((True, False) if binding == "rate" else (False, True))
    assert np.all(z <= climb + 1e-9)  # no overshoot of the target


def test_takeoff_climb_speed_and_duration_bounds():
    """20 m at 2.5 m/s: the climb reaches exactly 2.5 m/s (WPNAV_SPEED_UP, the limit of
    shape_pos_vel_accel). Hand bounds on its duration: a jerk-limited trapezoid at the full
    acceleration, d/v + v/a + a/j = 8 + 2.5 + 0.2 = 10.7 s, below; above, the same with the
    approach at half the acceleration (shape_pos_vel_accel's accel_tc_max = a/2): speed-up
    2.7 s over 3.375 m, slow-down 2.5/0.5 = 5 s over 6.25 m, cruise 10.375/2.5 = 4.15 s,
    11.85 s. 5 m at 1 m/s: 5 + 1 + 0.2 = 6.2 s below; 1.2 + 2 + 3.4 = 6.6 s, + 0.2 jerk
    = 6.8 s above."""
    prof = vertical.takeoff_climb(20.0, 2.5, DEFAULT)
    _, v = _velocity(prof)
    assert v.max() == pytest.approx(2.5, abs=1e-6)
    assert 10.7 < prof.duration_s < 11.85
    slow = vertical.takeoff_climb(5.0, 1.0, DEFAULT)
    assert _velocity(slow)[1].max() == pytest.approx(1.0, abs=1e-6)
    assert 6.2 < slow.duration_s < 6.8
    # the climb speed is an input (a DO_CHANGE_SPEED climb in force): 0.5 m/s is slower
    assert vertical.takeoff_climb(5.0, 0.5, DEFAULT).duration_s > slow.duration_s + 4.0


def test_landing_below_land_alt_low_settles_at_land_speed():
    """From 5 m (under LAND_ALT_LOW 10 m): sqrt_controller(10 - 5) is positive, constrained
    to [-1.5, -0.5]: -0.5 m/s, LAND_SPEED, all the way down. Duration: 5/0.5 = 10 s plus
    the speed-up's lag, (v/a + a/j)/2 = (0.5 + 0.2)/2 = 0.35 s, for a jerk-limited ramp:
    10.35 s; the velocity shaping's sqrt approach adds a little (< 0.15 s)."""
    prof = vertical.land_descent(5.0, DEFAULT)
    z, v = _velocity(prof)
    assert prof.dz_m[-1] == pytest.approx(-5.0)
    assert v.min() == pytest.approx(-0.5, abs=1e-6)
    settled = z[:-1] < -1.0  # below 4 m (the touchdown tick is clipped to the ground)
    assert np.allclose(v[:-1][settled], -0.5, atol=1e-4)
    assert 10.35 <= prof.duration_s < 10.5


def test_landing_from_30_m_descends_at_wpnav_speed_dn_then_slows_to_land_speed():
    """From 30 m: error 10 - z < 0; sqrt_controller (kP 1, a 1 m/s²: linear within 1 m)
    gives -sqrt(2*1*(z - 10 - 0.5)), beyond -1.5 down to z = 10 + 0.5 + 1.5²/2 = 11.625 m:
    -1.5 m/s (WPNAV_SPEED_DN, LAND_SPEED_HIGH 0) above that, then slowing, -0.5 m/s
    (LAND_SPEED) from z = 10.5 m (linear: rate = e = 0.5). Duration bounds: speed-up lag
    (1.5 + 0.2)/2 = 0.85 s + 18.375/1.5 = 12.25 s to 11.625 m, then at 0.5-1.5 m/s:
    1.125/1.5 + 10.5/0.5 = 21.75 s (lower) or 11.625/0.5 = 23.25 s (upper): 34.85-36.35 s.
    With LAND_SPEED_HIGH 2.5 m/s the upper part is flown at 2.5 m/s; WPNAV_SPEED_DN 2 m/s
    at 2 m/s."""
    prof = vertical.land_descent(30.0, DEFAULT)
    z, v = _velocity(prof)
    height = 30.0 + z

    def v_at(h: float, zs=height, vs=v) -> float:
        return float(vs[np.argmin(np.abs(zs - h))])

    assert v_at(20.0) == pytest.approx(-1.5, abs=1e-6)
    assert v_at(12.0) == pytest.approx(-1.5, abs=1e-3)
    assert v_at(8.0) == pytest.approx(-0.5, abs=1e-6)
    assert v_at(5.0) == pytest.approx(-0.5, abs=1e-6)
    assert v.min() == pytest.approx(-1.5, abs=1e-6)
    assert 34.85 < prof.duration_s < 36.35
    for params, want in (
        (DEFAULT.with_changes(land_speed_high_ms=2.5), -2.5),
        (DEFAULT.with_changes(wpnav_speed_dn_ms=2.0), -2.0),
    ):
        p2 = vertical.land_descent(30.0, params)
        z2, v2 = _velocity(p2)
        assert v_at(20.0, 30.0 + z2, v2) == pytest.approx(want, abs=1e-6)
        assert v_at(5.0, 30.0 + z2, v2) == pytest.approx(-0.5, abs=1e-6)
        assert p2.duration_s < prof.duration_s


def test_land_alt_low_under_1_m_counts_as_1_m():
    """land_run_vertical_control uses MAX(LAND_ALT_LOW, 100 cm): LAND_ALT_LOW 0.2 m flies
    from 30 m exactly as 1 m would."""
    a = vertical.land_descent(30.0, DEFAULT.with_changes(land_alt_low_m=0.2))
    b = vertical.land_descent(30.0, DEFAULT.with_changes(land_alt_low_m=1.0))
    assert a.duration_s == b.duration_s
    z, v = _velocity(a)
    assert float(v[np.argmin(np.abs(30.0 + z - 5.0))]) == pytest.approx(-1.5, abs=1e-6)
