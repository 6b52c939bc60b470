"""The show's moves timed on the ArduCopter model (``showgen.moves``), and the parameter sheet.

Hand figures use the S-curve of SCurve::calculate_path: an S-curve from rest to V with
jerk J, rise time tj = 2 * ATC_INPUT_TC (calc_scurve_jerk_and_snap: snap = J*pi/(4*tc),
tj = J*pi/(2*snap)) and acceleration A reached where V >= A*tj + A²/J lasts
2*(tj + A/J) + (V - A*tj - A²/J)/A and covers V*T/2 (it is symmetric).
"""

from __future__ import annotations

import math
import os
import re

import numpy as np
import pytest
from conftest import make_show

from showgen import moves
from showgen.autopilot import params as ap
from showgen.errors import ShowgenError
from showgen.files import geodesy
from showgen.moves import legs as move_legs

TICK = 0.0025


@pytest.fixture(scope="module")
def show():
    return make_show()


def test_per_drone_speeds_make_a_straight_move_arrive_together(show):
    """Drones 20 m, 10 m and 5 m (3 m east, 4 m up) away arrive
    together: each gets its own track speed so its S-curve lasts the slowest's (bisection),
    no relative delay. A flat 0.3 m leg would need under 0.2 m/s horizontal
    (WPNAV_WP_SPEED_MIN, which AC_WPNav::set_speed_xy ignores): it is flown at 0.2 m/s and
    centred in the slot by a relative NAV_DELAY of floor((slot - its duration)/2) ms.
    A zero-length leg is not flown."""
    wp = np.array(
        [
            [[0, 0, 10], [20, 0, 10]],
            [[0, 3, 10], [10, 3, 10]],
            [[0, 6, 10], [3, 6, 14]],
            [[0, 9, 10], [0.3, 9, 10]],
            [[0, 12, 10], [0, 12, 10]],
        ],
        dtype=float,
    )
    legs = moves.plan_legs(wp, show)
    slot = legs.duration_s
    assert np.all(legs.wait_ms[:3] == 0)
    assert np.allclose(legs.arrival_s[:3], slot, atol=TICK)
    assert np.allclose(legs.durations_s[:3, 0], slot, atol=TICK)
    # different speeds for different distances: 20 m fastest, and the climb is up-bound
    v = legs.track_speed_ms[:, 0]
    assert v[0] > v[1] > 0 and v[0] == pytest.approx(2 * v[1], rel=0.15)
    # the flat short leg: at WPNAV_WP_SPEED_MIN, centred
    assert legs.speed_xy_ms[3, 0] == pytest.approx(0.2)
    dur = legs.durations_s[3, 0]
    assert dur < slot - 1.0
    assert legs.wait_ms[3, 0] == math.floor((slot - dur) / 2 * 1000.0)
    centre = moves.delay_wait_s(legs.wait_ms[3:4, :])[0, 0] + dur / 2
    assert centre == pytest.approx(slot / 2, abs=2 * TICK)
    assert not legs.moving()[4, 0] and legs.arrival_s[4] == 0.0


def test_spread_deviation_of_a_long_leg_is_the_jerk_corners_lead(show):
    """A long straight leg is retimed until every corner stays within the 0.9 m target (the
    bound is 1 m): it settles near V = 1.13 m/s. Hand figure of the lead at V: nominal J = 1, tj = 0.3: V < A*tj + A²/J
    for A = 2.5, so A solves A² + 0.3A = V and T = 2*(0.3 + A) (at 1.209: A = 0.9597,
    T = 2.519 s). Corner J = 20, tc 0.15 (tj = 0.3): A = 2.5 (A² + 6A = 24.2 gives
    2.76 > 2.5), T = 2*(0.3 + 0.125) + (V - 0.75 - 0.3125)/2.5 (0.909 s at 1.209). While
    both cruise the corner leads by V*(T1 - T20)/2 (0.973 m at 1.209), the largest."""
    wp = np.array([[[0, 0, 10], [120, 0, 10]], [[0, 3, 10], [60, 3, 10]]], dtype=float)
    legs = moves.plan_legs(wp, show)
    v = float(legs.track_speed_ms[0, 0])
    assert 1.08 <= v <= 1.17
    dev = moves.spread_deviation_m(legs, moves.copter_params(show), show.choreography.sample_s)
    assert 0.8 <= dev <= moves.SPREAD_DEVIATION_TARGET_M
    a = (-0.3 + math.sqrt(0.09 + 4.0 * v)) / 2.0
    t1 = 2.0 * (0.3 + a)
    t20 = 2.0 * (0.3 + 0.125) + (v - 0.75 - 0.3125) / 2.5
    assert dev == pytest.approx(v * (t1 - t20) / 2.0, abs=0.03)


def test_multi_leg_move_worst_arrival_bounds_every_corner(show):
    """3 legs of 1.5 m zigzag (0.8 m aside) per drone, 2 drones: each rest-to-rest leg's
    S-curve is about 0.35 s longer at ATC_INPUT_TC 0.25 (calc_scurve_jerk_and_snap: tj
    0.5 s instead of 0.3 s) and the relative NAV_DELAYs between legs carry it on, so the
    slowest corner arrives about 1 s after the nominal one: ``worst_duration_s`` is that
    arrival (within a tick of each corner's own), and the display is formed then
    (``ScheduledMove.display_at_s``)."""
    n, w = 2, 3
    wp = np.zeros((n, w + 1, 3))
    for i in range(n):
        for k in range(w + 1):
            wp[i, k] = (k * 1.5, i * 3.0 + (0.8 if k % 2 else 0.0), 20.0)
    legs = moves.plan_legs(wp, show)
    assert legs.worst_duration_s - legs.duration_s > 0.7
    t = np.arange(0.0, legs.worst_duration_s + 2.0, 0.0025)
    for corner in moves.corners(show):
        pos = moves.corner_positions(legs, corner.params, t)
        arrived = np.all(np.linalg.norm(pos - wp[:, -1][:, None, :], axis=2) < 1e-6, axis=0)
        first = t[np.argmax(arrived)]
        assert first <= legs.worst_duration_s + 0.0025, corner.name


def test_takeoff_move_refuses_a_layer_under_1_m_and_climbs_within_the_liftoff_spread(show):
    """takeoff_move: ModeAuto::takeoff_start climbs at least 1 m, so a layer 0.5 m up is
    refused. Its climb speed is min(WPNAV_SPEED_UP 2, limits 2, 0.9 x 1 m / 0.75 s = 1.2 m/s)
    (the liftoff spread 0-1.5 s around the nominal 0.75 s shifts the climb by 0.75 s at
    most: 1 m); nominal start spool 0.5 + 0.75 s, worst spool 0.5 + 1.5 s + the climb."""
    launch = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    with pytest.raises(ShowgenError, match="less than 1 m"):
        moves.takeoff_move(launch, launch + [0.0, 0.0, 0.5], show)
    tk = moves.takeoff_move(launch, launch + [[0.0, 0.0, 5.0], [0.0, 0.0, 7.0]], show)
    assert tk.climb_speed_ms == pytest.approx(float(np.float32(0.9 / 0.75)))
    assert tk.delay_s == pytest.approx(0.5 + 0.75)
    longest = max(p.duration_s for p in tk.profiles)
    assert tk.duration_s == pytest.approx(1.25 + longest)
    assert tk.worst_duration_s == pytest.approx(0.5 + 1.5 + longest)
    z = tk.positions(np.array([1.2, tk.duration_s + 1.0]))[:, :, 2]
    assert np.all(z[:, 0] == 0.0)
    assert z[:, 1] == pytest.approx([5.0, 7.0], abs=0.01)


def test_wire_quantization_round_trip(show):
    """quantize_to_wire: whole 1e-7 degrees and whole cm above home; quantizing again
    moves nothing (< 1e-6 m), and the altitude above home is whole cm, which the
    builder's cm + 0.5 cm parameter brings back through ArduPilot's
    int(float32(z) * 100f)."""
    rng = np.random.default_rng(3)
    homes = np.array([[0.0, 0.0, 0.0], [3.0, -3.0, 0.0]])
    pts = rng.uniform([-60, -60, 2], [60, 60, 80], size=(2, 50, 3))
    q = geodesy.quantize_to_wire(show.site, homes, pts)
    assert np.abs(q - pts).max() < 0.011  # at most half a cm and 1e-7 deg (1.1 cm)
    again = geodesy.quantize_to_wire(show.site, homes, q)
    assert np.abs(again - q).max() < 1e-6
    _, _, alt = geodesy.enu_to_geodetic(show.site, q.reshape(-1, 3))
    _, _, home_alt = geodesy.enu_to_geodetic(show.site, homes)
    rel_cm = (alt.reshape(2, 50) - home_alt[:, None]) * 100.0
    assert np.abs(rel_cm - np.rint(rel_cm)).max() < 1e-6
    sent = geodesy.wire_altitude_param(np.rint(rel_cm).astype(np.int64))
    stored = (sent.astype(np.float32) * np.float32(100.0)).astype(np.int64)  # truncation
    assert np.array_equal(stored, np.rint(rel_cm).astype(np.int64))


def test_parameter_sheet_round_trip_and_ardupilot_names():
    """to_sheet gives ArduPilot names (upper case, <= 16 characters: AP_MAX_NAME_SIZE) in
    ArduPilot units: WPNAV_SPEED 1000 cm/s, WPNAV_ACCEL 250 cm/s², ATC_INPUT_TC 0.15,
    LAND_SPEED 50 cm/s, LAND_ALT_LOW 1000 cm, MOT_SPOOL_TIME 0.5, ATC_ACCEL_R_MAX 110000
    cdeg/s², RTC_TZ_MIN 0. from_sheet(to_sheet(p)) == p, for the defaults and a changed set;
    a name absent keeps the base value; a NaN is refused."""
    default = ap.CopterParams()
    sheet = ap.to_sheet(default)
    assert tuple(sheet) == ap.sheet_names()
    for name in sheet:
        assert re.fullmatch(r"[A-Z][A-Z0-9_]*", name) and len(name) <= 16, name
    assert sheet["WPNAV_SPEED"] == 1000.0
    assert sheet["WPNAV_ACCEL"] == 250.0
    assert sheet["ATC_INPUT_TC"] == 0.15
    assert sheet["LAND_SPEED"] == 50.0
    assert sheet["LAND_ALT_LOW"] == 1000.0
    assert sheet["MOT_SPOOL_TIME"] == 0.5
    assert sheet["ATC_ACCEL_R_MAX"] == 110000.0
    assert sheet["RTC_TZ_MIN"] == 0 and sheet["AUTO_OPTIONS"] == 0
    assert ap.from_sheet(sheet) == default
    changed = default.with_changes(
        wpnav_speed_ms=7.5,
        wpnav_jerk_msss=20.0,
        atc_input_tc_s=0.25,
        land_speed_high_ms=2.5,
        auto_options=3,
        wpnav_accel_z_mss=1.6,
    )
    s2 = ap.to_sheet(changed)
    assert (s2["WPNAV_SPEED"], s2["WPNAV_JERK"], s2["LAND_SPEED_HIGH"]) == (750.0, 20.0, 250.0)
    assert s2["AUTO_OPTIONS"] == 3 and isinstance(s2["AUTO_OPTIONS"], int)
    assert ap.from_sheet(s2) == changed
    assert ap.from_sheet({"WPNAV_SPEED": 500}, base=changed).wpnav_jerk_msss == 20.0
    with pytest.raises(ValueError, match="WPNAV_SPEED"):
        ap.from_sheet({"WPNAV_SPEED": float("nan")})


def test_spread_corners_are_nominal_and_the_eight_corners(show):
    """spread_corners: nominal (liftoff 0.75 s) then liftoff 0/1.5 s x WPNAV_JERK 1/20 x
    ATC_INPUT_TC 0.15/0.25, the other parameters those of the show."""
    base = moves.copter_params(show)
    cs = ap.spread_corners(base)
    assert len(cs) == 9
    assert (cs[0].name, cs[0].params, cs[0].liftoff_s) == ("nominal", base, 0.75)
    got = {(c.liftoff_s, c.params.wpnav_jerk_msss, c.params.atc_input_tc_s) for c in cs[1:]}
    assert got == {(a, b, c) for a in (0.0, 1.5) for b in (1.0, 20.0) for c in (0.15, 0.25)}
    for c in cs[1:]:
        assert c.params.with_changes(wpnav_jerk_msss=1.0, atc_input_tc_s=0.15) == base
    # the show's speeds go to the autopilot: WPNAV_SPEED = limits.max_speed_h_ms
    assert base.wpnav_speed_ms == show.limits.max_speed_h_ms
    assert base.wpnav_speed_up_ms == base.wpnav_speed_dn_ms == show.limits.max_speed_v_ms


_SOLVE_ROWS = move_legs._solve_rows


def _solve_rows_noting_pid(payload, rows):
    """``moves.legs._solve_rows``, noting which process solved the share."""
    with open(os.environ["SHOWGEN_TEST_PIDS"], "a") as f:
        f.write(f"{os.getpid()}\n")
    return _SOLVE_ROWS(payload, rows)


def test_a_move_timed_on_every_core_is_the_same_to_the_bit(show, monkeypatch, tmp_path):
    """A fleet's move split among forked workers (drone rows) is timed exactly as in one
    process: the same speeds, durations, delays and spread deviation, bit for bit. 300
    drones on 2-leg moves of random lengths and directions, timed both ways."""
    rng = np.random.default_rng(7)
    n = 300
    start = np.column_stack([rng.uniform(0, 60, n), rng.uniform(0, 60, n), rng.uniform(10, 40, n)])
    mid = start + rng.normal(0.0, 8.0, (n, 3))
    end = mid + rng.normal(0.0, 8.0, (n, 3))
    wp = np.stack([start, mid, end], axis=1)
    monkeypatch.setenv("SHOWGEN_WORKERS", "1")
    alone = moves.plan_legs(wp, show)
    monkeypatch.setenv("SHOWGEN_WORKERS", "2")
    monkeypatch.setattr(move_legs, "PARALLEL_MIN_DRONES", 1)
    assert len(move_legs._row_parts(n)) == 2
    pids = tmp_path / "pids"
    monkeypatch.setenv("SHOWGEN_TEST_PIDS", str(pids))
    monkeypatch.setattr(move_legs, "_solve_rows", _solve_rows_noting_pid)
    shared = moves.plan_legs(wp, show)
    assert str(os.getpid()) not in pids.read_text().split(), "the shares were not forked"
    for name in ("speed_xy_ms", "speed_up_ms", "speed_dn_ms", "durations_s", "wait_ms"):
        assert np.array_equal(getattr(alone, name), getattr(shared, name)), name
    assert (alone.duration_s, alone.worst_duration_s, alone.speed_scale) == (
        shared.duration_s,
        shared.worst_duration_s,
        shared.speed_scale,
    )
    params = moves.copter_params(show)
    assert moves.spread_deviation_m(alone, params, 0.5) == moves.spread_deviation_m(
        shared, params, 0.5
    )
