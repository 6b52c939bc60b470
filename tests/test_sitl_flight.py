"""The fake vehicle flies showgen's one ArduCopter model: what it reports (positions, events,
texts) is ``showgen.autopilot.auto`` flown on the commands it stores, with the parameters in
its table when AUTO starts; interruptions; a real showgen mission over UDP.

The reference commands are built here from the stored items with pymap3d, apart from sitl's
own conversion, so the test does not check sitl with itself.
"""

from __future__ import annotations

import datetime as dt
import math
import re

import numpy as np
import pymap3d
import pytest
from sitl_support import Ground, free_udp_port, mavlink

from showgen.autopilot import auto, vertical
from showgen.autopilot.params import NOMINAL_LIFTOFF_S, CopterParams, Corner, from_sheet
from sitl import Fleet, Item, SimClock, VehicleParams, VehicleSpec
from sitl.autopilot import MODE, Autopilot
from sitl.mission_server import stored_form
from sitl.params import ParamTable

HOME = (30.7503, 103.9306, 500.0)
START = dt.datetime(2026, 12, 31, 19, 59, 50, tzinfo=dt.UTC)  # t = 0
T_ABS = 10.0  # 20:00:00 UTC
EPOCH_MS = int(START.timestamp() * 1000)


# ---- missions and the reference -------------------------------------------------------
def _item(seq, cmd, frame=3, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0) -> Item:
    return Item(seq, frame, cmd, 0, 1, p1, p2, p3, p4, x, y, z)


def _e7(e: float, n: float) -> tuple[int, int]:
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, *HOME)
    return round(float(lat) * 1e7), round(float(lon) * 1e7)


def _stored(items: list[Item]) -> list[Item]:
    """As the vehicle stores them (ArduPilot's canonical form)."""
    out = []
    for it in items:
        s = stored_form(it)
        assert not isinstance(s, int), (it, s)
        out.append(s)
    return out


def hand_mission() -> list[Item]:
    """NAV_DELAY to 20:00:00 UTC, takeoff 10 m, horizontal speed 4 m/s, 40 m east with a 2 s
    hold, 40 m north climbing 2 m, NAV_DELAY 3 s, back home at that altitude, land."""
    a, b = _e7(40.0, 0.0), _e7(40.0, 40.0)
    return _stored(
        [
            _item(0, 16, frame=0, x=_e7(0, 0)[0], y=_e7(0, 0)[1], z=HOME[2]),
            _item(1, 93, frame=2, p1=-1.0, p2=20.0, p3=0.0, p4=0.0),
            _item(2, 22, z=10.0),
            _item(3, 178, frame=2, p1=1.0, p2=4.0, p3=-1.0),
            _item(4, 16, p1=2.0, x=a[0], y=a[1], z=10.0),
            _item(5, 16, x=b[0], y=b[1], z=12.0),
            _item(6, 93, frame=2, p1=3.0, p2=-1.0, p3=-1.0, p4=-1.0),
            _item(7, 16, x=_e7(0, 0)[0], y=_e7(0, 0)[1], z=0.0),  # z 0: the current altitude
            _item(8, 21),
        ]
    )


def reference_commands(items) -> list[auto.Command]:
    """The stored items as the model's commands, metres from HOME in ArduPilot's own frame
    (Location::get_vector_xy_from_origin_NE, written out here), z up."""
    out = []
    for it in items:
        pos = (math.nan, math.nan, math.nan)
        if it.seq > 0 and (it.x or it.y or it.z):
            e = n = math.nan
            if it.x or it.y:
                lat0, lon0 = round(HOME[0] * 1e7), round(HOME[1] * 1e7)
                n = (it.x - lat0) * 0.011131884502145034
                scale = float(np.cos(np.float32(np.radians((it.x + lat0) // 2 * 1e-7))))
                e = (it.y - lon0) * 0.011131884502145034 * scale
            u = math.nan if it.z == 0 else (it.z - HOME[2] if it.frame == 0 else it.z)
            pos = (float(e), float(n), float(u))
        p = (it.param1, it.param2, it.param3, it.param4)
        out.append(auto.Command(it.seq, it.command, *p, position_m=pos))
    return out


def reference(
    items,
    t_start: float,
    params: CopterParams | None = None,
    start: auto.Start | None = None,
) -> auto.Flight:
    corner = Corner("ref", params or CopterParams(), NOMINAL_LIFTOFF_S)
    (flight,) = auto.fly_missions(
        [reference_commands(items)], np.zeros((1, 3)), corner, t_start, EPOCH_MS, start
    )
    return flight


def autopilot(items, table: ParamTable | None = None, **kw) -> Autopilot:
    return Autopilot(
        HOME,
        VehicleParams(**kw),
        lambda: items,
        lambda t: START.timestamp() + t,
        t_s=0.0,
        param_table=table if table is not None else ParamTable(),
    )


def started(items, t: float = 3.0, table: ParamTable | None = None, **kw) -> Autopilot:
    ap = autopilot(items, table, **kw)
    assert ap.set_mode(t, MODE["GUIDED"]) is None and ap.arm(t) is None
    assert ap.mission_start(t) is None
    return ap


def _texts(ap: Autopilot) -> list[str]:
    return [e[2] for e in ap.outbox if e[0] == "STATUSTEXT"]


# ---- AUTO is the model ------------------------------------------------------------------
def test_auto_flies_the_model_of_its_stored_commands():
    items = hand_mission()
    ap = started(items, t=3.0)
    ref = reference(items, 3.0)
    assert not ref.problems
    ts = np.arange(0.0, ref.end_s + 5.0, 0.05)
    want = auto.positions_at([ref], ts)[0]
    got = np.array([ap.snapshot(float(t)).position_enu for t in ts])
    # (legs are read between 50 Hz samples of the model: within a * dt^2 / 8, 0.13 mm)
    assert np.abs(got - want).max() < 3e-4
    # the velocity is the model's: its derivative, checked by a difference of positions
    ap2 = started(items, t=3.0)
    speeds = []
    for t in (12.0, 15.5, 22.0, 24.0, 40.0):
        v = ap2.snapshot(t).velocity_enu
        p = auto.positions_at([ref], np.array([t - 1e-3, t + 1e-3]))[0]
        assert v == pytest.approx((p[1] - p[0]) / 2e-3, abs=2e-3)
        speeds.append(float(np.linalg.norm(v)))
    assert max(speeds) > 3.0  # it does move
    # every NAV's MISSION_CURRENT when it starts and MISSION_ITEM_REACHED when it completes
    navs = [n.seq for n in ref.navs]
    assert navs == [1, 2, 4, 5, 6, 7, 8]
    assert [s for _, s in ap.reached] == navs
    assert [t for t, _ in ap.reached] == pytest.approx([n.t_end_s for n in ref.navs], abs=1e-6)
    cur = [e[1] for e in ap.outbox if e[0] == "MISSION_CURRENT"]
    assert cur == navs
    # the absolute NAV_DELAY completes at the first 400 Hz tick after 20:00:00 UTC
    assert T_ABS < ap.reached[0][0] <= T_ABS + 0.0035
    # "Delaying N sec" as the model announces it: 7 s from 19:59:53, then the 3 s delay
    assert [d.announced for d in ref.delays] == ["Delaying 7 sec", "Delaying 3 sec"]
    assert [t for t in _texts(ap) if t.startswith("Delaying")] == [d.announced for d in ref.delays]
    # landed and disarmed where it took off, the mission over
    assert _texts(ap)[-2:] == ["Mission complete", "Disarming motors"]
    assert not ap.armed and ap.landed and not ap.mission_running
    assert ap.snapshot(ref.end_s + 10).position_enu == pytest.approx([0, 0, 0], abs=0.02)


def test_liftoff_and_landed_follow_the_model():
    items = hand_mission()
    ap = started(items, t=3.0)
    p = CopterParams()
    ref = reference(items, 3.0)
    climb = [x for x in ref.pieces if x.kind == "climb"][0]
    # spool-up (MOT_SPOOL_TIME) and liftoff detection after the NAV_DELAY
    delay_end = ref.navs[0].t_end_s
    assert climb.t0_s == pytest.approx(delay_end + p.mot_spool_time_s + NOMINAL_LIFTOFF_S)
    assert ap.snapshot(climb.t0_s - 0.01).landed
    assert not ap.snapshot(climb.t0_s + 0.01).landed


def test_param_set_before_auto_changes_the_flight_as_the_model_says():
    """WPNAV_JERK 5 (table, as a PARAM_SET stores it) before AUTO: the legs are the model's
    with jerk 5, shorter than with the default 1 m/s³."""
    items = hand_mission()
    table = ParamTable()
    assert table.set("WPNAV_JERK", 5.0) == 5.0
    ap = started(items, t=3.0, table=table)
    ap.advance(200.0)
    fast = reference(items, 3.0, from_sheet({"WPNAV_JERK": 5.0}))
    slow = reference(items, 3.0)
    # (the table holds float32 values, as AP_Param: ATC_INPUT_TC 0.15 is 0.150000006)
    assert [t for t, _ in ap.reached] == pytest.approx([n.t_end_s for n in fast.navs], abs=1e-6)
    assert fast.navs[3].t_end_s < slow.navs[3].t_end_s - 0.5
    # a change once AUTO runs does not reach the flight already computed (nor ModeAuto's legs)
    ap2 = started(items, t=3.0)
    ap2.param_table.set("WPNAV_JERK", 5.0)  # type: ignore[attr-defined]
    ap2.advance(200.0)
    assert [t for t, _ in ap2.reached] == pytest.approx([n.t_end_s for n in slow.navs], abs=1e-6)


def test_nav_delay_to_a_passed_time_of_day_waits_until_tomorrow():
    items = hand_mission()
    ap = started(items, t=12.0)  # 20:00:02: the 20:00:00 of the mission has passed
    ap.advance(13.0)
    assert "Delaying 86398 sec" in _texts(ap)
    assert ap.snapshot(600.0).landed and ap.current_seq == 1


def test_missing_takeoff_refused_on_the_ground():
    a = _e7(10.0, 0.0)
    items = _stored(
        [
            _item(0, 16, frame=0, z=HOME[2]),
            _item(1, 93, frame=2, p1=5.0, p2=-1.0, p3=-1.0, p4=-1.0),
            _item(2, 16, x=a[0], y=a[1], z=10.0),
        ]
    )
    ap = autopilot(items)
    ap.set_mode(0.0, MODE["GUIDED"])
    ap.arm(0.0)
    assert ap.mission_start(0.0) == "Auto: Missing Takeoff Cmd"
    assert ap.custom_mode == MODE["GUIDED"] and not ap.mission_running


def test_do_jump_is_followed_as_ap_mission_does():
    a = _e7(10.0, 0.0)
    items = _stored(
        [
            _item(0, 16, frame=0, z=HOME[2]),
            _item(1, 22, z=5.0),
            _item(2, 16, p1=1.0, x=a[0], y=a[1], z=5.0),
            _item(3, 16, p1=1.0, x=_e7(0, 0)[0], y=_e7(0, 0)[1], z=5.0),
            _item(4, 177, frame=2, p1=2.0, p2=1.0),  # back to 2, once
            _item(5, 21),
        ]
    )
    ap = started(items, t=0.0)
    ap.advance(300.0)
    assert [s for _, s in ap.reached] == [1, 2, 3, 2, 3, 5]
    assert not ap.armed


# ---- interruptions ----------------------------------------------------------------------
T_LEG = 24.0  # on the leg 40 m east (item 4)


def _flying() -> tuple[Autopilot, list[Item]]:
    items = hand_mission()
    ap = started(items, t=3.0)
    ap.advance(T_LEG)
    assert ap.current_seq == 4 and not ap.landed
    return ap, items


def test_loiter_holds_where_it_is_and_auto_resumes_the_current_item_from_there():
    ap, items = _flying()
    here = ap.snapshot(T_LEG).position_enu
    assert ap.set_mode(T_LEG, MODE["LOITER"]) is None
    assert not ap.mission_running
    assert ap.snapshot(30.0).position_enu == pytest.approx(here, abs=1e-9)
    assert ap.next_event_s() is None
    assert ap.set_mode(30.0, MODE["AUTO"]) is None and ap.mission_running
    # ModeAuto::init resumes item 4: the model from here, in the air, at item 5
    ref = reference(items, 30.0, start=auto.Start(4, tuple(here), airborne=True))
    ap.advance(300.0)
    resumed = [(t, s) for t, s in ap.reached if t >= 30.0]
    assert [s for _, s in resumed] == [n.seq for n in ref.navs]
    assert [t for t, _ in resumed] == pytest.approx([n.t_end_s for n in ref.navs], abs=1e-6)
    # wp_and_spline_init on AUTO entry: the leg is rebuilt at WPNAV_SPEED, not the 4 m/s
    assert ref.legs[0].speed_xy_ms == pytest.approx(10.0)


def test_set_current_restarts_the_model_at_that_item():
    ap, items = _flying()
    here = ap.snapshot(T_LEG).position_enu
    assert ap.set_current(T_LEG, 7) is None
    ref = reference(items, T_LEG, start=auto.Start(7, tuple(here), airborne=True))
    ap.advance(300.0)
    after = [(t, s) for t, s in ap.reached if t >= T_LEG]
    assert [s for _, s in after] == [7, 8]
    assert [t for t, _ in after] == pytest.approx([n.t_end_s for n in ref.navs], abs=1e-6)
    assert ap.set_current(300.0, 42) == "Set current: item 42 out of range"


def test_new_mission_while_flying_stops_it_where_it_is():
    items = hand_mission()
    store = {"items": items}
    ap = Autopilot(
        HOME, VehicleParams(), lambda: store["items"], lambda t: START.timestamp() + t,
        param_table=ParamTable(),
    )  # fmt: skip
    ap.set_mode(3.0, MODE["GUIDED"])
    ap.arm(3.0)
    ap.mission_start(3.0)
    here = ap.snapshot(T_LEG).position_enu
    store["items"] = items[:4]
    ap.mission_changed(T_LEG)
    assert not ap.mission_running and ap.current_seq == 1 and ap.armed
    assert ap.snapshot(40.0).position_enu == pytest.approx(here, abs=1e-9)


def test_land_mode_descends_in_place_on_the_model_and_disarms():
    ap, _ = _flying()
    here = ap.snapshot(T_LEG).position_enu
    assert ap.set_mode(T_LEG, MODE["LAND"]) is None
    prof = vertical.land_descent(float(here[2]), CopterParams())
    touchdown = T_LEG + prof.duration_s + auto.LAND_DETECT_S
    mid = ap.snapshot(T_LEG + 5.0).position_enu
    assert mid[:2] == pytest.approx(here[:2], abs=1e-9)
    assert mid[2] == pytest.approx(here[2] + prof.at(np.array([5.0]))[0], abs=1e-6)
    assert ap.snapshot(touchdown - 0.01).armed
    snap = ap.snapshot(touchdown + 0.01)
    # (vertical.land_descent keys its cache on the height to 0.1 mm)
    assert not snap.armed and snap.landed and snap.position_enu[2] == pytest.approx(0.0, abs=1e-4)


def test_rtl_climbs_flies_home_waits_and_lands():
    ap, _ = _flying()
    assert ap.set_mode(T_LEG, MODE["RTL"]) is None
    t = T_LEG
    peak = 0.0
    while ap.armed and t < 400.0:
        t += 0.5
        peak = max(peak, float(ap.snapshot(t).position_enu[2]))
    assert not ap.armed and ap.landed
    assert peak == pytest.approx(15.0, abs=0.05)  # RTL_ALT 1500 cm
    assert ap.snapshot(t).position_enu == pytest.approx([0.0, 0.0, 0.0], abs=0.02)


def test_mission_rtl_item_is_flown_and_reached():
    a = _e7(20.0, 0.0)
    items = _stored(
        [
            _item(0, 16, frame=0, z=HOME[2]),
            _item(1, 22, z=20.0),
            _item(2, 16, x=a[0], y=a[1], z=20.0),
            _item(3, 20),
        ]
    )
    ap = started(items, t=0.0)
    ap.advance(400.0)
    assert [s for _, s in ap.reached] == [1, 2, 3]
    assert not ap.armed and ap.snapshot(400.0).position_enu == pytest.approx([0, 0, 0], abs=0.02)


def test_guided_takeoff_is_the_models_auto_takeoff():
    ap = autopilot([])
    ap.set_mode(0.0, MODE["GUIDED"])
    ap.arm(0.0)
    assert ap.takeoff(0.0, 8.0) is None
    climb = vertical.takeoff_climb(8.0, CopterParams().wpnav_speed_up_ms, CopterParams())
    lift = CopterParams().mot_spool_time_s + NOMINAL_LIFTOFF_S
    snap = ap.snapshot(lift + climb.duration_s + 1.0)
    assert snap.position_enu[2] == pytest.approx(climb.dz_m[-1], abs=1e-6)
    assert not snap.landed and snap.armed
    assert ap.disarm(30.0) == "Disarm: vehicle is flying"


def test_wind_is_an_offset_within_its_bound_and_the_events_keep_the_models_times():
    items = hand_mission()
    windy = started(items, t=3.0, wind_max_accel_ms2=1.0, wind_seed=3)
    calm = started(items, t=3.0)
    offsets = [
        np.linalg.norm(windy.snapshot(t).position_enu - calm.snapshot(t).position_enu)
        for t in np.arange(14.0, 60.0, 0.25)
    ]
    assert max(offsets) > 0.01
    assert max(offsets) <= 1.0 / 1.5**2 * 1.05 * math.sqrt(2) + 1e-6  # a / w^2 on each axis
    windy.advance(300.0)
    calm.advance(300.0)
    assert windy.reached == calm.reached


# ---- over UDP ---------------------------------------------------------------------------
def _positions(msgs, v, home: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """GLOBAL_POSITION_INT as (sim times, metres from ``home`` in ArduPilot's own frame, the
    model's); time_boot_ms is whole ms of simulated time since the vehicle booted."""
    from showgen.autopilot import location

    ts, ps = [], []
    h = (round(home[0] * 1e7), round(home[1] * 1e7))
    for m in msgs:
        if m.get_type() == "GLOBAL_POSITION_INT":
            ts.append(v.boot_s + (m.time_boot_ms + 0.5) / 1000.0)
            e, n = location.en_from_origin(m.lat, m.lon, h[0], h[1])
            ps.append((float(e), float(n), m.alt / 1000.0 - home[2]))
    return np.array(ts), np.array(ps)


def test_telemetry_over_udp_is_the_model_after_a_param_set():
    speed = 20.0
    clock = SimClock(START, speed=speed)
    clock.jump_to(2.0)
    port = free_udp_port()
    items = hand_mission()
    with (
        Fleet([VehicleSpec(1, HOME)], base_port=port, clock=clock, telemetry_hz=50.0) as fleet,
        Ground(port) as ground,
    ):
        v = fleet.vehicle(1)
        ground.peers[0] = v.address
        ground.send(ground.mav.param_set_encode(1, 1, b"WPNAV_JERK", 5.0, 9))
        pv = ground.wait("PARAM_VALUE", 2.0, lambda m: m.param_id == "WPNAV_JERK")
        assert pv is not None and pv.param_value == 5.0
        assert ground.upload(items)[0] == mavlink.MAV_MISSION_ACCEPTED
        assert ground.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4).result == 0
        assert ground.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert ground.command(mavlink.MAV_CMD_MISSION_START).result == 0
        stored, _ = ground.download()
        ref = reference(stored, 5.0, from_sheet({"WPNAV_JERK": 5.0}))
        msgs = ground.collect(clock.wall_delay_until(ref.end_s + 3.0))
        disarmed = ground.wait(
            "HEARTBEAT", 2.5, lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        )
    t, p = _positions(msgs, v, HOME)
    flying = (t > T_ABS) & (t < ref.end_s)
    assert flying.sum() > 100  # 50 Hz wall at 20x: a position every 0.4 simulated s
    want = auto.positions_at([ref], t)[0]
    dev = np.linalg.norm(p - want, axis=1)
    # 1e-7 degree (1.1 cm) and 1 ms (at most 4 mm at 4 m/s) of the message's resolution
    assert dev[flying].max() < 0.03, f"max deviation {dev[flying].max():.3f} m"
    # the parameter mattered: with the default jerk the flight is elsewhere
    slow = auto.positions_at([reference(stored, 5.0)], t)[0]
    assert np.linalg.norm(p - slow, axis=1)[flying].max() > 0.5
    reached = [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [n.seq for n in ref.navs if n.t_end_s > 5.0]
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    delaying = [x for x in texts if x.startswith("Delaying")]
    assert delaying[-1] == "Delaying 3 sec"
    assert v.autopilot.reached[0][0] == pytest.approx(T_ABS, abs=0.0035)
    assert disarmed is not None  # a heartbeat after the landing says disarmed


@pytest.mark.slow
def test_showgen_mission_over_udp_flies_as_the_builders_model(tmp_path):
    """A mission from showgen's builder, uploaded and flown at 20x: the telemetry is the
    model the builder validates (``mission.flown``) within the message's resolution."""
    choreo_helpers = pytest.importorskip("choreo_helpers")
    from showgen import choreograph, flight, mission, moves
    from showgen.files.export import launch_point
    from showgen.mission import flown as mflown

    show = choreo_helpers.small_show(tmp_path, n=4, rows=2, cols=2)
    choreo = choreograph.choreograph(show, choreo_helpers.small_displays(4))
    missions = mission.build_missions(show, choreo)
    drone = 1
    dm = missions[drone]
    flights = mflown.fly_fleet(
        show, choreo, flight.commands_of([m.items for m in missions]), moves.corners(show)[0]
    )
    ref = flights[drone]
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
        sid = dm.sysid
        items = [
            Item(i.seq, i.frame, i.command, i.current, i.autocontinue, i.param1, i.param2,
                 i.param3, i.param4, i.x, i.y, i.z)
            for i in dm.items
        ]  # fmt: skip
        assert ground.upload(items, sysid=sid)[0] == mavlink.MAV_MISSION_ACCEPTED
        assert ground.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, sysid=sid).result == 0
        assert ground.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, sysid=sid).result == 0
        assert ground.command(mavlink.MAV_CMD_MISSION_START, sysid=sid).result == 0
        msgs = ground.collect(clock.wall_delay_until(ref.end_s + 3.0))
        disarmed = ground.wait(
            "HEARTBEAT", 2.5, lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        )
    t, p = _positions(msgs, v, (lp.lat_deg, lp.lon_deg, lp.alt_amsl_m))
    after = (t >= 0.0) & (t < ref.end_s)
    assert after.sum() > 100
    want = auto.positions_at([ref], t)[0]
    dev = np.linalg.norm(p - want, axis=1)
    assert dev[after].max() < 0.05, f"max deviation {dev[after].max():.3f} m"
    reached = [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [n.seq for n in ref.navs]
    # the absolute NAV_DELAYs complete on their UTC second (the first 400 Hz tick after it)
    start_s = show.timing.start_utc.timestamp()
    by_seq = {it.seq: it for it in dm.items}
    for t_r, seq in v.autopilot.reached:
        it = by_seq[seq]
        if it.command == 93 and it.param1 < 0:
            when = dt.datetime.fromtimestamp(start_s + t_r, dt.UTC)
            assert (when.hour, when.minute, when.second) == tuple(
                int(x) for x in (it.param2, it.param3, it.param4)
            )
            assert when.microsecond <= 3500
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    assert [x for x in texts if re.fullmatch(r"Delaying \d+ sec", x)][1:] == [
        d.announced for d in ref.delays
    ][1:]  # the first depends on when AUTO started
    assert disarmed is not None  # a heartbeat after the landing says disarmed


def test_reported_position_is_arduPilots_own_frame_inverted():
    """A vehicle's local frame is ArduPilot's (Location::get_vector_xy_from_origin_NE) and its
    reported position the home offset by it (Location::offset_latlng): a waypoint's lat/lon
    goes out and comes back to within 1e-4 of a 1e-7 degree, anywhere on Earth; and the
    frame is not WGS84: at 30.75 N a metre north is 0.4 % longer than pymap3d's."""
    from showgen.autopilot import location

    rng = np.random.default_rng(0)
    for lat0, lon0 in ((30.7503, 103.9306), (-45.0, 170.0), (69.0, -20.0)):
        h = (round(lat0 * 1e7), round(lon0 * 1e7))
        for _ in range(50):
            p = (h[0] + int(rng.integers(-90000, 90000)), h[1] + int(rng.integers(-90000, 90000)))
            east, north = location.en_from_origin(p[0], p[1], h[0], h[1])
            lat, lon = location.offset_latlng(h[0], h[1], float(north), float(east))
            assert abs(lat - p[0]) < 1e-4 and abs(lon - p[1]) < 2e-3
    east, north = location.en_from_origin(307503000 + 10000, 1039306000, 307503000, 1039306000)
    e, n, _ = pymap3d.geodetic2enu(30.7513, 103.9306, 0.0, 30.7503, 103.9306, 0.0)
    assert 1.0035 < float(north) / n < 1.0045 and east == 0.0
