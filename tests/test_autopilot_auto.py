"""ArduCopter AUTO's command sequencing, on hand-written stored missions (``auto.fly_mission``).

The rules, from ArduPilot 4.5.5 (figures worked out by hand in each test):
- ``AP_Mission::update`` / ``advance_current_nav_cmd``: when a NAV completes, the walk to the
  next NAV starts the first DO on the way *before* that NAV starts; the NAV starts; the same
  tick the DO is verified (DO_CHANGE_SPEED verifies true at once). Each later DO is started
  by ``advance_current_do_cmd`` on the next tick and verified the tick after: DO k (k >= 2)
  starts 2k - 3 ticks (2.5 ms each) after its NAV. A NAV that completes first resets
  ``_do_cmd``: the DOs not yet started never run.
- ``ModeAuto::do_change_speed`` -> ``AC_WPNav::set_speed_xy`` ignores < WPNAV_WP_SPEED_MIN
  (20 cm/s) but ``desired_speed_override.xy`` keeps it; ``ModeAuto::wp_start`` with wp_nav
  not active (after a takeoff) calls ``wp_and_spline_init(override.xy)`` (MAX with 20 cm/s)
  and applies the up/down overrides.
- ``AC_WPNav::set_wp_destination`` builds the leg when the NAV_WAYPOINT starts, with the
  speeds in force then; a later DO reaches the leg in flight (``set_speed_max``).
- ``ModeAuto::verify_nav_wp``: the hold ``p1`` is a uint16 of whole seconds, done when
  ``(millis() - loiter_time) / 1000 >= p1`` (integer division).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from showgen.autopilot import auto
from showgen.autopilot.params import NOMINAL_LIFTOFF_S, CopterParams, Corner

EPOCH_MS = 1_798_747_200_000  # 2026-12-31T20:00:00Z
TICK = 0.0025
NAN = math.nan
NOMINAL = Corner("nominal", CopterParams(), NOMINAL_LIFTOFF_S)


class _Mission:
    """Builds a stored mission: seq 0 home, then commands in order."""

    def __init__(self) -> None:
        self.cmds = [auto.Command(0, auto.MAV_CMD_NAV_WAYPOINT, position_m=(0.0, 0.0, 0.0))]

    def _add(self, command: int, p=(0.0, 0.0, 0.0, 0.0), pos=(NAN, NAN, NAN)) -> int:
        seq = len(self.cmds)
        self.cmds.append(auto.Command(seq, command, *p, position_m=pos))
        return seq

    def takeoff(self, alt: float) -> int:
        return self._add(auto.MAV_CMD_NAV_TAKEOFF, pos=(NAN, NAN, alt))

    def wp(self, x: float, y: float, z: float, hold: float = 0.0) -> int:
        return self._add(auto.MAV_CMD_NAV_WAYPOINT, (hold, 0, 0, 0), (x, y, z))

    def speed(self, kind: int, value: float) -> int:
        return self._add(auto.MAV_CMD_DO_CHANGE_SPEED, (kind, value, -1.0, 0.0))

    def delay(self, seconds: float) -> int:
        return self._add(auto.MAV_CMD_NAV_DELAY, (seconds, -1, -1, -1))

    def land(self) -> int:
        return self._add(auto.MAV_CMD_NAV_LAND)

    def fly(self, corner: Corner = NOMINAL) -> auto.Flight:
        return auto.fly_mission(self.cmds, np.zeros(3), corner, 0.0, EPOCH_MS)


def _leg(flight: auto.Flight, seq: int) -> auto.LegRecord:
    (leg,) = [g for g in flight.legs if g.seq == seq]
    return leg


def _nav(flight: auto.Flight, seq: int) -> auto.NavRecord:
    (nav,) = [n for n in flight.navs if n.seq == seq]
    return nav


def test_three_speed_changes_before_a_nav_delay_all_reach_the_next_leg():
    """WP, DO xy 1.0, DO climb 0.7, DO descent 0.6, NAV_DELAY 1 s, WP. The WP completes: DO 1
    starts, then the NAV_DELAY (tick 0); DO 2 starts at tick 1, DO 3 at tick 3, both long
    before the delay ends (tick 401). The second leg is built when its WP starts, with
    all three: xy 1.0, up 0.7, dn 0.6; it climbs 2 m over 5 m, so its track speed is
    kinematic_limit: z/xy = 2/5 = 0.4 < up/xy = 0.7, so xy binds: 1.0 * sqrt(29)/5."""
    m = _Mission()
    m.takeoff(10.0)
    m.wp(0.0, 5.0, 10.0)
    m.speed(1, 1.0)
    m.speed(2, 0.7)
    m.speed(3, 0.6)
    m.delay(1.0)
    second = m.wp(5.0, 5.0, 12.0)
    f = m.fly()
    assert f.problems == ()
    leg = _leg(f, second)
    assert (leg.speed_xy_ms, leg.speed_up_ms, leg.speed_dn_ms) == pytest.approx((1.0, 0.7, 0.6))
    assert leg.track_speed_ms == pytest.approx(math.sqrt(29.0) / 5.0)
    assert not leg.late_speed_change and not leg.fast
    # the first leg, after the takeoff, was built with the defaults: 10, 2.5, 1.5 m/s
    first = f.legs[0]
    assert (first.speed_xy_ms, first.speed_up_ms, first.speed_dn_ms) == (10.0, 2.5, 1.5)


def test_three_speed_changes_directly_before_a_waypoint_only_the_first_is_in_force():
    """WP, NAV_DELAY 1 s, DO xy 1.0, DO climb 0.7, DO descent 0.6, WP. The NAV_DELAY
    completes: DO 1 (xy 1.0) starts, then the WP starts and builds its leg: xy 1.0, but up
    and down still 2.5 and 1.5 (the defaults wp_and_spline_init set after the takeoff).
    DO 2 starts 1 tick later, DO 3 3 ticks later: both reach the leg in flight."""
    m = _Mission()
    m.takeoff(10.0)
    m.wp(0.0, 5.0, 10.0)
    m.delay(1.0)
    m.speed(1, 1.0)
    climb = m.speed(2, 0.7)
    m.speed(3, 0.6)
    second = m.wp(5.0, 5.0, 12.0)
    f = m.fly()
    leg = _leg(f, second)
    assert (leg.speed_xy_ms, leg.speed_up_ms, leg.speed_dn_ms) == pytest.approx((1.0, 2.5, 1.5))
    assert leg.late_speed_change
    assert any(p.startswith(f"seq {climb}:") and "in flight" in p for p in f.problems)
    assert any(p.startswith(f"seq {climb + 1}:") for p in f.problems)


def test_do_commands_not_started_when_their_nav_completes_are_dropped():
    """WP, DO xy 1.0, DO climb 0.7, DO descent 0.6, NAV_DELAY 0.004 s, WP. The delay is
    4 ms: verify_nav_delay ends it at tick 2 (5 ms > 4; tick 1 is 2-3 ms). DO 2 started at
    tick 1 (in force), DO 3 would start at tick 3: the NAV completed first, so it is
    dropped. With 0.001 s (1 ms, done at tick 1, which AP_Mission::update checks before
    the DOs) DO 2 is dropped too."""
    for seconds, want_up, dropped in ((0.004, 0.7, [3]), (0.001, 2.5, [2, 3])):
        m = _Mission()
        m.takeoff(10.0)
        m.wp(0.0, 5.0, 10.0)
        first_do = m.speed(1, 1.0)
        m.speed(2, 0.7)
        m.speed(3, 0.6)
        d = m.delay(seconds)
        second = m.wp(5.0, 5.0, 12.0)
        f = m.fly()
        nav = _nav(f, d)
        assert nav.t_end_s - nav.t_start_s == pytest.approx(
            (2 if seconds == 0.004 else 1) * TICK, abs=1e-9
        )
        leg = _leg(f, second)
        assert (leg.speed_xy_ms, leg.speed_up_ms, leg.speed_dn_ms) == pytest.approx(
            (1.0, want_up, 1.5)
        )
        never = sorted(int(p.split(":")[0][4:]) for p in f.problems if "never runs" in p)
        assert never == [first_do + k - 1 for k in dropped]


def test_change_speed_under_20_cms_is_ignored_by_the_leg():
    """DO_CHANGE_SPEED xy 0.15 m/s: AC_WPNav::set_speed_xy needs speed >= WPNAV_WP_SPEED_MIN
    (20 cm/s), so the next leg (wp_nav active: no re-init) keeps 10 m/s; 0.25 m/s takes."""
    for value, want in ((0.15, 10.0), (0.25, 0.25), (0.2, 0.2)):
        m = _Mission()
        m.takeoff(10.0)
        m.wp(0.0, 5.0, 10.0)
        m.speed(1, value)
        m.delay(1.0)
        second = m.wp(5.0, 5.0, 10.0)
        leg = _leg(m.fly(), second)
        assert leg.speed_xy_ms == pytest.approx(want)
        assert leg.track_speed_ms == pytest.approx(want)


def test_first_leg_after_a_takeoff_is_built_with_the_override_speeds():
    """DO xy 0.1, DO climb 0.8 before NAV_TAKEOFF; after the takeoff wp_nav is not active,
    so wp_start calls wp_and_spline_init(override.xy * 100 = 10 cm/s) -> MAX(10, 20) = 20
    cm/s, and set_speed_up(80): the leg is built at xy 0.2 m/s, up 0.8 m/s — although
    set_speed_xy had ignored the 0.1 (the speed in force was still WPNAV_SPEED 10 m/s).
    The climb itself ran at the 0.8 m/s the position controller then had."""
    m = _Mission()
    m.speed(1, 0.1)
    m.speed(2, 0.8)
    m.takeoff(10.0)
    first = m.wp(5.0, 0.0, 12.0)
    f = m.fly()
    leg = _leg(f, first)
    assert (leg.speed_xy_ms, leg.speed_up_ms, leg.speed_dn_ms) == pytest.approx((0.2, 0.8, 1.5))
    # the same after a NAV_DELAY that follows the takeoff (the submode stays TAKEOFF)
    m2 = _Mission()
    m2.takeoff(10.0)
    m2.speed(1, 3.0)
    m2.delay(1.0)
    w = m2.wp(5.0, 0.0, 10.0)
    assert _leg(m2.fly(), w).speed_xy_ms == pytest.approx(3.0)
    # no override: the defaults WPNAV_SPEED 10, _UP 2.5, _DN 1.5
    m3 = _Mission()
    m3.takeoff(10.0)
    w = m3.wp(5.0, 0.0, 10.0)
    leg3 = _leg(m3.fly(), w)
    assert (leg3.speed_xy_ms, leg3.speed_up_ms, leg3.speed_dn_ms) == (10.0, 2.5, 1.5)


def test_waypoint_hold_of_2_7_s_is_2_whole_seconds():
    """p1 is stored as uint16 (2.7 -> 2); verify_nav_wp: (elapsed_ms / 1000) >= 2 first at
    2000 ms after the waypoint is reached: the NAV completes 2.0 s after its leg ends."""
    m = _Mission()
    m.takeoff(10.0)
    w = m.wp(5.0, 0.0, 10.0, hold=2.7)
    m.delay(1.0)
    f = m.fly()
    leg, nav = _leg(f, w), _nav(f, w)
    assert nav.t_end_s - (leg.t_start_s + leg.duration_s) == pytest.approx(2.0, abs=1e-9)


def test_five_metre_leg_at_one_ms_lasts_7_32_s_in_a_mission():
    """DO xy 1 m/s, NAV_DELAY, WP 5 m east at the same altitude, default parameters:
    the S-curve leg (tests/test_autopilot_scurve.py works it out: jerk 1, snap 5.236,
    A = (sqrt(0.09 + 4) - 0.3)/2 = 0.861187, S-curves 2 x 2.322375 s, cruise 2.677625 s)
    lasts 7.322375 s; a trapezoid at WPNAV_ACCEL 2.5 says 5/1 + 1/2.5 = 5.4 s. The
    waypoint NAV completes when the leg ends (hold 0) and the next NAV starts then."""
    m = _Mission()
    m.takeoff(10.0)
    m.wp(0.0, 0.0, 10.0)  # the takeoff ends within its stop distance: square up at 10 m
    m.speed(1, 1.0)
    m.delay(1.0)
    w = m.wp(5.0, 0.0, 10.0)
    nxt = m.delay(1.0)
    f = m.fly()
    leg = _leg(f, w)
    assert leg.length_m == pytest.approx(5.0)
    assert leg.duration_s == pytest.approx(7.322375, abs=1e-5)
    assert leg.duration_s - (5.0 / 1.0 + 1.0 / 2.5) == pytest.approx(1.922375, abs=1e-5)
    nav = _nav(f, w)
    assert nav.t_end_s - nav.t_start_s == pytest.approx(7.322375, abs=1e-5)
    assert _nav(f, nxt).t_start_s == pytest.approx(nav.t_end_s, abs=1e-9)
    # mid-leg (t = 3.661 s, half time) the drone is half way by symmetry: 2.5 m
    mid = auto.positions_at([f], np.array([leg.t_start_s + leg.duration_s / 2]))[0, 0]
    assert mid == pytest.approx([2.5, 0.0, 10.0], abs=1e-6)


@pytest.mark.parametrize("liftoff", [0.0, 0.75, 1.5])
def test_takeoff_climb_starts_spool_time_plus_liftoff_after_nav_takeoff(liftoff):
    """_AutoTakeoff::run: THROTTLE_UNLIMITED after MOT_SPOOL_TIME (0.5 s default), then the
    liftoff (the corner's delay): the climb starts 0.5 + liftoff after the NAV starts;
    with MOT_SPOOL_TIME 1.2 it starts 1.2 + liftoff after."""
    for spool in (0.5, 1.2):
        corner = Corner("c", CopterParams(mot_spool_time_s=spool), liftoff)
        m = _Mission()
        t = m.takeoff(5.0)
        f = m.fly(corner)
        nav = _nav(f, t)
        (climb,) = [p for p in f.pieces if p.kind == "climb"]
        assert climb.t0_s - nav.t_start_s == pytest.approx(spool + liftoff, abs=1e-9)
        assert nav.t_end_s == pytest.approx(climb.t1_s)
        # before the climb the drone is on the ground
        z = auto.positions_at([f], np.array([climb.t0_s - 0.01, climb.t0_s + 1.0]))[0, :, 2]
        assert z[0] == 0.0 and z[1] > 0.0


def test_takeoff_climbs_at_least_1_m():
    """ModeAuto::takeoff_start: alt_target = MAX(target, current + 100 cm) when landed: a
    NAV_TAKEOFF to 0.4 m, or with altitude 0 (here), climbs to 1 m. _AutoTakeoff::run
    completes within the stop distance 0.5*(0.1*2.5)^2/1 = 0.03125 m below it."""
    for alt in (0.4, NAN, 3.0):
        m = _Mission()
        m.takeoff(alt)
        f = m.fly()
        goal = 3.0 if alt == 3.0 else 1.0
        assert goal - 0.03125 - 1e-9 <= f.pieces[-1].end_m[2] <= goal
        z = auto.positions_at([f], np.array([f.end_s + 1.0]))[0, 0, 2]
        assert z == pytest.approx(f.pieces[-1].end_m[2])


def test_land_after_waypoints_descends_to_the_ground_and_ends_the_mission():
    """NAV_LAND with lat/lon 0 lands where it is: the descent from 10 m ends on the ground,
    then the land detector's 1 s; the mission ends (commands after it never start)."""
    m = _Mission()
    m.takeoff(10.0)
    m.wp(5.0, 0.0, 10.0)
    land = m.land()
    after = m.wp(0.0, 0.0, 10.0)
    f = m.fly()
    nav = _nav(f, land)
    (descent,) = [p for p in f.pieces if p.kind == "descent"]
    assert descent.end_m == pytest.approx((5.0, 0.0, 0.0))
    assert nav.t_end_s == pytest.approx(descent.t1_s + auto.LAND_DETECT_S)
    assert all(n.seq != after for n in f.navs)
