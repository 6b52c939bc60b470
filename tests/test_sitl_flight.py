"""The fake vehicle flies: closed-form kinematics, ArduCopter mission semantics, and a real
showgen mission (issue 4's builder) rehearsed over UDP at 20x time, telemetry vs plan."""

from __future__ import annotations

import datetime as dt
import math

import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_sitl_support import Ground, free_udp_port, mavlink

from sitl import Fleet, Item, Limits, SimClock, VehicleParams, VehicleSpec, profile
from sitl.autopilot import Autopilot, ms_until_utc_time_of_day

HOME = (30.7503, 103.9306, 500.0)


# ---- kinematics ------------------------------------------------------------------------
def test_rest_to_rest_leg_times():
    # L >= v^2 / a: L / v + v / a; else 2 sqrt(L / a)
    assert profile(40.0, 0.0, 4.0, 2.5).duration_s == pytest.approx(40 / 4 + 4 / 2.5)
    assert profile(4.0, 0.0, 4.0, 2.5).duration_s == pytest.approx(2 * math.sqrt(4 / 2.5))


@settings(max_examples=150, deadline=None)
@given(
    length=st.floats(0.01, 500.0),
    v0=st.floats(0.0, 12.0),
    v_max=st.floats(0.2, 12.0),
    accel=st.floats(0.3, 5.0),
    v_end=st.floats(0.0, 12.0),
)
def test_profile_respects_its_limits(length, v0, v_max, accel, v_end):
    p = profile(length, v0, v_max, accel, v_end)
    t = np.linspace(0.0, p.duration_s, 400)
    s = np.array([p.at(x)[0] for x in t])
    v = np.array([p.at(x)[1] for x in t])
    assert s[-1] == pytest.approx(length, abs=1e-6)
    assert np.all(np.diff(s) >= -1e-9)  # never backwards
    assert v.max() <= max(v0, v_max) + 1e-6
    if len(t) > 2 and p.duration_s > 0:
        a = np.abs(np.diff(v) / np.diff(t))
        braking = v0 * v0 - min(v_end, v_max) ** 2 > 2 * accel * length  # must brake harder
        if not braking:
            assert a.max() <= accel * (1 + 1e-6) + 1e-6


def test_sloped_leg_takes_the_tighter_limit():
    lim = Limits(speed_h=10.0, speed_up=2.5, speed_down=1.5, accel_h=2.5, accel_z=1.0)
    v, a = lim.along(np.array([0.6, 0.0, 0.8]))
    assert v == pytest.approx(min(10 / 0.6, 2.5 / 0.8))
    assert a == pytest.approx(min(2.5 / 0.6, 1.0 / 0.8))
    v, _ = lim.along(np.array([0.0, 0.6, -0.8]))
    assert v == pytest.approx(1.5 / 0.8)


@settings(max_examples=300, deadline=None)
@given(
    now=st.integers(1_700_000_000, 1_800_000_000),
    frac=st.sampled_from([0.0, 0.25, 0.999]),
    pattern=st.sampled_from(["hms", "ms", "s"]),
    h=st.integers(0, 23),
    m=st.integers(0, 59),
    s=st.integers(0, 59),
)
def test_nav_delay_time_of_day_as_ap_rtc(now, frac, pattern, h, m, s):
    """AP_RTC::get_time_utc: wait until the next whole second whose specified fields
    (hour:min:sec, or min:sec with hour -1, or sec alone) match; now itself counts."""
    t = now + frac
    cur = dt.datetime.fromtimestamp(t, dt.UTC)
    if pattern == "hms":
        want = cur.replace(hour=h, minute=m, second=s, microsecond=0)
        step = dt.timedelta(days=1)
        args = (h, m, s)
    elif pattern == "ms":
        want = cur.replace(minute=m, second=s, microsecond=0)
        step = dt.timedelta(hours=1)
        args = (-1, m, s)
    else:
        want = cur.replace(second=s, microsecond=0)
        step = dt.timedelta(minutes=1)
        args = (-1, -1, s)
    if want < cur:
        want += step
    assert ms_until_utc_time_of_day(t, *args) == pytest.approx(
        (want - cur).total_seconds() * 1000.0, abs=1e-3
    )


# ---- ArduCopter mission semantics, no sockets ------------------------------------------
def _item(seq, cmd, frame=3, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0) -> Item:
    return Item(seq, frame, cmd, 0, 1, p1, p2, p3, p4, x, y, z)


def _enu_e7(e: float, n: float) -> tuple[int, int]:
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, *HOME)
    return round(float(lat) * 1e7), round(float(lon) * 1e7)


def test_mission_timing_follows_arducopter_rules():
    """takeoff 10 m (climb 2.5 m/s, accel_z 1) -> DO_CHANGE_SPEED 4 -> waypoint 40 m east,
    hold 2 s -> NAV_DELAY to an absolute UTC time -> waypoint 40 m north -> land."""
    start = dt.datetime(2026, 12, 31, 19, 59, 0, tzinfo=dt.UTC)
    t_abs = 60.0  # 20:00:00
    ax, ay = _enu_e7(40.0, 0.0)
    bx, by = _enu_e7(40.0, 40.0)
    mission = [
        _item(0, 16, frame=0, x=_enu_e7(0, 0)[0], y=_enu_e7(0, 0)[1], z=500.0),
        _item(1, 22, z=10.0),
        _item(2, 178, frame=2, p1=1.0, p2=4.0, p3=-1.0),
        _item(3, 16, p1=2.0, x=ax, y=ay, z=10.0),
        _item(4, 93, frame=2, p1=-1.0, p2=20.0, p3=0.0, p4=0.0),
        _item(5, 16, p1=0.0, x=bx, y=by, z=10.0),
        _item(6, 21, x=bx, y=by, z=0.0),
    ]
    start_s = start.timestamp()
    ap = Autopilot(HOME, VehicleParams(), lambda: mission, lambda t: start_s + t, t_s=0.0)
    assert ap.set_mode(0.0, 4) is None and ap.arm(0.0) is None
    assert ap.mission_start(0.0) is None
    ap.advance(400.0)
    reached = dict((seq, t) for t, seq in ap.reached)
    takeoff = 10 / 2.5 + 2.5 / 1.0
    leg = 40 / 4 + 4 / 2.5
    assert reached[1] == pytest.approx(takeoff)
    # (legs are 40 m to within the 1e-7 degree rounding of the items: 1 cm)
    assert reached[3] == pytest.approx(takeoff + leg + 2.0, abs=0.01)  # whole-second hold
    assert reached[4] == pytest.approx(t_abs, abs=1e-6)  # departs exactly at 20:00:00 UTC
    assert reached[5] == pytest.approx(t_abs + leg, abs=0.01)
    # land from 10 m: LAND_ALT_LOW is 10 m, so all of it at LAND_SPEED 0.5 m/s (accel 1)
    assert reached[6] == pytest.approx(t_abs + leg + 10 / 0.5 + 0.5 / 1.0, abs=0.01)
    assert not ap.armed and ap.landed and not ap.mission_running
    snap = ap.snapshot(400.0)
    assert snap.position_enu == pytest.approx([40.0, 40.0, 0.0], abs=0.05)


def test_fast_waypoints_fly_through_and_do_commands_run_between():
    mission = [
        _item(0, 16, frame=0, x=_enu_e7(0, 0)[0], y=_enu_e7(0, 0)[1], z=500.0),
        _item(1, 22, z=10.0),
        _item(2, 16, x=_enu_e7(30, 0)[0], y=_enu_e7(30, 0)[1], z=10.0),
        _item(3, 178, frame=2, p1=1.0, p2=2.0, p3=-1.0),
        _item(4, 16, x=_enu_e7(60, 0)[0], y=_enu_e7(60, 0)[1], z=10.0),
    ]
    ap = Autopilot(HOME, VehicleParams(), lambda: mission, lambda t: t, t_s=0.0)
    ap.set_mode(0.0, 4)
    ap.arm(0.0)
    ap.mission_start(0.0)
    ap.advance(200.0)
    reached = dict((seq, t) for t, seq in ap.reached)
    # the DO_CHANGE_SPEED between waypoints 2 and 4 ran when 2 was reached
    do_t = [t for t, seq, cmd, _ in ap.events if cmd == 178][0]
    assert do_t == pytest.approx(reached[2])
    assert ap.limits.speed_h == 2.0
    # takeoff 6.5 s; waypoint 2 flown through at 10 m/s (straight on): 0 -> 10 m/s over
    # 20 m, 10 m cruising: 5 s
    assert reached[2] == pytest.approx(6.5 + 5.0, abs=0.01)
    # then it brakes to the new 2 m/s at 2.5 m/s^2 (3.2 s, 19.2 m), cruises 10 m (5 s) and
    # stops (0.8 s): 9 s
    assert reached[4] == pytest.approx(reached[2] + 9.0, abs=0.01)


# ---- a showgen mission, over UDP, telemetry vs plan ------------------------------------
def _telemetry_positions(msgs, start_utc_s: float, site) -> tuple[np.ndarray, np.ndarray]:
    st_msgs = [m for m in msgs if m.get_type() == "SYSTEM_TIME"]
    assert st_msgs, "no SYSTEM_TIME from the vehicle"
    s0 = st_msgs[0]
    utc_at_boot = s0.time_unix_usec / 1e6 - s0.time_boot_ms / 1000.0
    ts, ps = [], []
    for m in msgs:
        if m.get_type() == "GLOBAL_POSITION_INT":
            t = utc_at_boot + m.time_boot_ms / 1000.0 - start_utc_s
            e, n, u = pymap3d.geodetic2enu(
                m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0, site.lat_deg, site.lon_deg,
                site.alt_amsl_m,
            )  # fmt: skip
            ts.append(t)
            ps.append((float(e), float(n), float(u)))
    return np.array(ts), np.array(ps)


def test_showgen_mission_rehearsed_follows_the_plan(tmp_path):
    choreo_helpers = pytest.importorskip("choreo_helpers")
    from showgen import choreograph, mission
    from showgen.mission.export import launch_point

    show = choreo_helpers.small_show(tmp_path, n=4, rows=2, cols=2)
    choreo = choreograph.choreograph(show, choreo_helpers.small_displays(4))
    missions = mission.build_missions(show, choreo)
    flown = mission.reconstruct_trajectories(show, missions, choreo)
    drone = 1
    dm = missions[drone]
    lp = launch_point(show, dm)
    speed, lead = 20.0, 8.0
    clock = SimClock(show.timing.start_utc, speed=speed)
    clock.jump_to(-lead)
    port = free_udp_port()
    spec = VehicleSpec(dm.sysid, (lp.lat_deg, lp.lon_deg, lp.alt_amsl_m), dm.network, dm.drone_id)
    with (
        Fleet([spec], base_port=port, clock=clock, telemetry_hz=50.0) as fleet,
        Ground(port) as ground,
    ):
        v = fleet.vehicle(dm.sysid, dm.network)
        ground.peers[0] = v.address
        items = [
            Item(
                i.seq,
                i.frame,
                i.command,
                i.current,
                i.autocontinue,
                i.param1,
                i.param2,
                i.param3,
                i.param4,
                i.x,
                i.y,
                i.z,
            )  # fmt: skip
            for i in dm.items
        ]
        sid = dm.sysid
        # as a ground station would: ask for the battery at 10 Hz (default 0.5 Hz)
        ack = ground.command(
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_SYS_STATUS, 100_000,
            sysid=sid,
        )  # fmt: skip
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        assert ground.upload(items, sysid=sid)[0] == mavlink.MAV_MISSION_ACCEPTED
        guided = ground.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, sysid=sid)
        assert guided.result == mavlink.MAV_RESULT_ACCEPTED
        assert ground.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, sysid=sid).result == 0
        assert ground.command(mavlink.MAV_CMD_MISSION_START, sysid=sid).result == 0
        end_s = float(flown.t[-1]) + 25.0
        msgs = ground.collect(clock.wall_delay_until(end_s))
    t, p = _telemetry_positions(msgs, show.timing.start_utc.timestamp(), show.site)
    landing = [s for s in choreo.trajectories.segments if s.kind == "landing"][0]
    before = (t >= 0.0) & (t < landing.t_start_s)
    assert before.sum() > 60  # 50 Hz wall at 20x: a position every 0.4 simulated s
    plan = np.stack([np.interp(t, flown.t, flown.positions[drone, :, k]) for k in range(3)], 1)
    dev = np.linalg.norm(p - plan, axis=1)
    # the fake ArduCopter and the builder's autopilot model agree to within 0.3 m up to landing
    assert dev[before].max() < 0.3, f"max deviation {dev[before].max():.2f} m"
    # every NAV item was reached in order, the absolute NAV_DELAYs at their exact second
    reached = [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"]
    nav = [i.seq for i in dm.items if i.command < 95 and i.seq > 0]
    assert reached == nav
    start_s = show.timing.start_utc.timestamp()
    for t_r, seq in v.autopilot.reached:
        it = dm.items[seq]
        if it.command == 93 and it.param1 < 0:
            target = dt.datetime.fromtimestamp(start_s + t_r, dt.UTC)
            assert (target.hour, target.minute, target.second) == (
                int(it.param2),
                int(it.param3),
                int(it.param4),
            )
            assert abs((start_s + t_r) % 1.0) < 1e-6 or abs((start_s + t_r) % 1.0 - 1) < 1e-6
    # it lands at its slot and disarms
    assert np.linalg.norm(p[-1][:2] - flown.positions[drone, -1, :2]) < 0.3
    assert abs(p[-1][2] - choreo.landing_positions[drone, 2]) < 0.05
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"][-1]
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    bats = [m.battery_remaining for m in msgs if m.get_type() == "SYS_STATUS"]
    assert len(bats) > 30  # the 10 Hz asked for
    assert bats[0] > bats[-1]  # the battery drained in flight


def test_wind_pushes_within_bounds_and_waypoints_still_reached():
    mission = [
        _item(0, 16, frame=0, x=_enu_e7(0, 0)[0], y=_enu_e7(0, 0)[1], z=500.0),
        _item(1, 22, z=10.0),
        _item(2, 16, p1=3.0, p2=1.0, x=_enu_e7(20, 0)[0], y=_enu_e7(20, 0)[1], z=10.0),
        _item(3, 21),
    ]
    params = VehicleParams(wind_max_accel_ms2=1.0, wind_seed=3)
    ap = Autopilot(HOME, params, lambda: mission, lambda t: t, t_s=0.0)
    calm = Autopilot(HOME, VehicleParams(), lambda: mission, lambda t: t, t_s=0.0)
    for a in (ap, calm):
        a.set_mode(0.0, 4)
        a.arm(0.0)
        a.mission_start(0.0)
    offsets = []
    for x in np.arange(8.0, 20.0, 0.25):
        offsets.append(np.linalg.norm(ap.snapshot(x).position_enu - calm.snapshot(x).position_enu))
    assert max(offsets) > 0.01  # it does push
    assert max(offsets) <= 1.0 / 1.5**2 * 1.05 * math.sqrt(2) + 1e-6  # bounded: a / w^2
    ap.advance(300.0)
    assert [seq for _, seq in ap.reached] == [1, 2, 3]


def test_local_geodetic_model_matches_pymap3d():
    """The telemetry's ENU -> WGS84 (pymap3d tabulated as a 2nd-order model) agrees with
    pymap3d itself to under 1 mm within 1.5 km of home, anywhere on Earth."""
    from sitl.geodesy import local_models

    homes = np.array([[30.7503, 103.9306, 500.0], [-45.0, 170.0, 10.0], [69.0, -20.0, 1200.0]])
    rng = np.random.default_rng(0)
    for model in local_models(homes):
        for _ in range(100):
            x = np.append(rng.uniform(-1500, 1500, 2), rng.uniform(-20, 300))
            lat, lon, alt = model.to_geodetic(*x)
            back = pymap3d.geodetic2enu(lat, lon, alt, *model.home)
            assert np.linalg.norm(np.array(back, dtype=float) - x) < 1e-3
