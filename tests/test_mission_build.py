"""build_missions on a real choreography of a small default-like show, and what flies from it.

The rules pinned (ArduPilot 4.5.5; the model is ``showgen.autopilot``):
- seq 0 is home (frame GLOBAL, the launch slot); every move starts at an absolute
  NAV_DELAY (p1 -1) to its UTC hh:mm:ss; no NAV_DELAY(0, -1, -1, -1), which waits for the
  next whole second (``AP_RTC::get_time_utc``);
- every NAV_WAYPOINT holds 0 and is never followed by another NAV_WAYPOINT: no fast
  waypoint, whose next leg ``ModeAuto::set_next_wp`` would pre-build with this leg's speeds;
- a leg's three DO_CHANGE_SPEEDs (horizontal, climb, descent) come before its NAV_DELAY:
  the first runs when the previous NAV completes, the others at ticks 1 and 3 of the delay
  (``AP_Mission::advance_current_do_cmd``), so all are in force when the leg is built.
"""

from __future__ import annotations

import dataclasses
import datetime as dt

import numpy as np
import pytest
from conftest import make_choreography, make_show

from showgen import flight, moves, pipeline
from showgen.autopilot import auto
from showgen.errors import ShowgenError
from showgen.files import geodesy
from showgen.files.mavcmd import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_DELAY,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
)
from showgen.mission import build_missions, flown, reconstruct_trajectories, spread_check

NAV_LAST = 95


@pytest.fixture(scope="module")
def built():
    show = make_show(n_side=3)
    choreo = make_choreography(show)
    missions = build_missions(show, choreo)
    return show, choreo, missions


def _navs(items):
    """(index, item) of every NAV command after seq 0."""
    return [(k, it) for k, it in enumerate(items) if it.seq > 0 and it.command <= NAV_LAST]


def test_home_then_an_absolute_delay_to_every_moves_utc_second(built):
    """seq 0: NAV_WAYPOINT, frame GLOBAL, at the launch slot (AMSL). The absolute NAV_DELAYs
    (p1 -1), in order, are the moves' starts: 20:00:00 + t_start_s as (h, m, s)."""
    show, choreo, missions = built
    start = show.timing.start_utc
    want = []
    for mv in choreo.moves:
        when = start + dt.timedelta(seconds=round(mv.t_start_s))
        want.append((when.hour, when.minute, when.second))
    assert want[0] == (20, 0, 0) and len(set(want)) == len(want)
    for m in missions:
        home = m.items[0]
        assert (home.seq, home.command, home.frame) == (0, MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL)
        assert home.z == pytest.approx(show.site.alt_amsl_m, abs=0.01)
        absolute = [
            (int(it.param2), int(it.param3), int(it.param4))
            for it in m.items
            if it.command == MAV_CMD_NAV_DELAY and it.param1 <= 0
        ]
        assert absolute == want
        assert all(
            it.param1 == -1.0
            for it in m.items
            if it.command == MAV_CMD_NAV_DELAY and it.param1 <= 0
        )
        # the first NAV is the liftoff's NAV_DELAY, then NAV_TAKEOFF; the last is NAV_LAND
        navs = _navs(m.items)
        assert [it.command for _, it in navs[:2]] == [MAV_CMD_NAV_DELAY, MAV_CMD_NAV_TAKEOFF]
        assert navs[-1][1].command == MAV_CMD_NAV_LAND


def test_no_next_second_delay_and_no_fast_waypoint(built):
    """No NAV_DELAY(0, -1, -1, -1) (p1 <= 0 with every field -1); every NAV_WAYPOINT after
    seq 0 holds 0 and the NAV after it is a NAV_DELAY or NAV_LAND, never a waypoint."""
    _, _, missions = built
    for m in missions:
        for it in m.items:
            if it.command == MAV_CMD_NAV_DELAY and it.param1 <= 0:
                assert (it.param2, it.param3, it.param4) != (-1.0, -1.0, -1.0), it
        navs = _navs(m.items)
        for (_, it), (_, nxt) in zip(navs, navs[1:] + [(None, None)], strict=True):
            if it.command == MAV_CMD_NAV_WAYPOINT:
                assert it.param1 == 0.0
                assert nxt is not None and nxt.command in (MAV_CMD_NAV_DELAY, MAV_CMD_NAV_LAND)


def test_every_legs_speeds_are_set_before_its_nav_delay(built):
    """Before each NAV_WAYPOINT the previous NAV is a NAV_DELAY, and between the NAV before
    that delay and the delay stand exactly DO_CHANGE_SPEED types 1, 2, 3 (horizontal,
    climb, descent) with the plan's float32 speeds for that leg."""
    _, choreo, missions = built
    for i, m in enumerate(missions):
        items = m.items
        navs = _navs(items)
        planned = [
            (float(mv.legs.speed_xy_ms[i, j]), float(mv.legs.speed_up_ms[i, j]))
            for mv in choreo.moves
            if isinstance(mv.legs, moves.MoveLegs)
            for j in np.flatnonzero(mv.legs.moving()[i])
        ]
        legs_seen = 0
        for n, (k, it) in enumerate(navs):
            if it.command != MAV_CMD_NAV_WAYPOINT:
                continue
            k_delay, delay = navs[n - 1]
            assert delay.command == MAV_CMD_NAV_DELAY
            k_before = navs[n - 2][0]
            dos = items[k_before + 1 : k_delay]
            assert [d.command for d in dos] == [MAV_CMD_DO_CHANGE_SPEED] * 3, (i, it.seq)
            assert [int(d.param1) for d in dos] == [1, 2, 3]
            assert all(d.param2 > 0 for d in dos)
            assert (dos[0].param2, dos[1].param2) == pytest.approx(planned[legs_seen], rel=1e-6)
            assert items[k_delay + 1 : k] == ()  # nothing between the delay and the waypoint
            legs_seen += 1
        assert legs_seen == len(planned)


def test_flown_trajectories_are_the_plan_within_a_few_cm(built):
    """reconstruct_trajectories flies the stored missions on the nominal autopilot: every
    keyframe within 5 cm of the plan (the plan is the model's own flight of the moves)."""
    show, choreo, missions = built
    traj = reconstruct_trajectories(show, missions, choreo)
    gap = np.linalg.norm(traj.positions - choreo.trajectories.positions, axis=2)
    assert gap.max() < 0.05


def _commands(show, missions):
    return flight.commands_of([m.items for m in missions])


def _renumber(cmds):
    return [dataclasses.replace(c, seq=k) for k, c in enumerate(cmds)]


def _move_leg(choreo, cmds, k_move):
    """Index in ``cmds`` of the NAV_WAYPOINT of move ``k_move``'s first leg, and of its
    absolute NAV_DELAY."""
    start = choreo.moves[k_move].t_start_s
    when = (dt.datetime(2026, 12, 31, 20) + dt.timedelta(seconds=round(start))).time()
    for k, c in enumerate(cmds):
        if c.command == auto.MAV_CMD_NAV_DELAY and c.p1 <= 0:
            if (int(c.p2), int(c.p3), int(c.p4)) == (when.hour, when.minute, when.second):
                w = next(
                    j for j in range(k + 1, len(cmds)) if cmds[j].command == MAV_CMD_NAV_WAYPOINT
                )
                return w, k
    raise AssertionError("no such delay")


def _check(show, choreo, commands):
    flights = flown.fly_fleet(show, choreo, commands, moves.corners(show)[0])
    flown.check_legs(choreo, flights)


def test_check_legs_refuses_speeds_that_would_not_take(built):
    """Drone 2's third transition (uestc -> firework): (a) its climb and descent DO_CHANGE_SPEEDs moved after
    the NAV_DELAY: the climb runs when the delay ends, before the waypoint; the descent one
    tick after the leg is built: it reaches the leg in flight -> refused, naming drone 2
    and that item. (b) its binding DO_CHANGE_SPEED deleted: the leg is built at the
    previous leg's speed -> refused, naming drone 2 and the waypoint's item. (Deleting a
    non-binding axis' command changes nothing the leg is built with, so that one is the
    binding one: the smallest speed over the leg's fraction on that axis.)"""
    show, choreo, missions = built
    base = _commands(show, missions)
    _check(show, choreo, base)  # as built: accepted
    cmds = list(base[1])
    w, d = _move_leg(choreo, cmds, 3)
    assert [c.command for c in cmds[d - 3 : d]] == [MAV_CMD_DO_CHANGE_SPEED] * 3
    moved = cmds[: d - 2] + [cmds[d]] + cmds[d - 2 : d] + cmds[d + 1 :]
    moved = _renumber(moved)
    late_seq = d  # the descent DO, now right after the climb DO, after the delay
    assert moved[late_seq].command == MAV_CMD_DO_CHANGE_SPEED and moved[late_seq].p1 == 3
    with pytest.raises(ShowgenError, match=rf"drone 2: seq {late_seq}: DO_CHANGE_SPEED"):
        _check(show, choreo, [base[0], moved, *base[2:]])
    # the axis that binds this leg (the smallest speed over its fraction of the leg)
    legs = choreo.moves[3].legs
    j = int(np.flatnonzero(legs.moving()[1])[0])
    delta = legs.waypoints_m[1, j + 1] - legs.waypoints_m[1, j]
    h = np.hypot(delta[0], delta[1]) / np.linalg.norm(delta)
    z = delta[2] / np.linalg.norm(delta)
    ratios = [
        legs.speed_xy_ms[1, j] / max(h, 1e-12),
        legs.speed_up_ms[1, j] / z if z > 1e-9 else np.inf,
        legs.speed_dn_ms[1, j] / -z if z < -1e-9 else np.inf,
    ]
    k = d - 3 + int(np.argmin(ratios))
    deleted = _renumber(cmds[:k] + cmds[k + 1 :])
    with pytest.raises(ShowgenError, match=rf"drone 2, item {w - 1}: .*would not take"):
        _check(show, choreo, [base[0], deleted, *base[2:]])


def test_spread_check_small_show_holds_at_every_corner(built):
    """Nominal and the 8 corners (liftoff 0/1.5 s, WPNAV_JERK 1/20, ATC_INPUT_TC 0.15/0.25):
    no absolute NAV_DELAY missed, every display reached <= 0.5 s late, separation >= 1.5 m,
    and pipeline.spread_failures empty."""
    show, choreo, missions = built
    spread = spread_check(show, choreo, missions)
    assert len(spread) == 9 and spread[0].corner == "nominal"
    for c in spread:
        assert c.delays_missed == 0, c
        assert c.display_late_s <= pipeline.DISPLAY_LATE_MAX_S, c
        assert c.min_separation_m >= show.limits.min_separation_m, c
        assert c.problems == (), c
    assert pipeline.spread_failures(show, spread) == []


def test_takeoff_nav_delay_reached_early_by_the_reserve_at_the_slowest_corner(built):
    """The first move's NAV_DELAY (right after NAV_TAKEOFF) is where the climb must have
    ended: at the slowest corner (liftoff 1.5 s) every drone still waits >= DELAY_RESERVE_S
    there; the liftoff-0 corners wait 1.5 s longer (the same climb, 1.5 s earlier)."""
    show, choreo, missions = built
    commands = _commands(show, missions)
    waits = {}
    for corner in moves.corners(show):
        flights = flown.fly_fleet(show, choreo, commands, corner)
        w = []
        for f in flights:
            take = next(n for n in f.navs if n.command == auto.MAV_CMD_NAV_TAKEOFF)
            rec = next(r for r in f.delays if r.t_start_s >= take.t_end_s - 1e-9)
            assert rec.absolute
            w.append(rec.wait_s)
        waits[corner.name] = min(w)
    slowest = min(waits, key=waits.get)
    assert slowest.startswith("liftoff 1.5 s")
    assert waits[slowest] >= moves.DELAY_RESERVE_S
    early = waits["liftoff 0 s, WPNAV_JERK 1, ATC_INPUT_TC 0.15"]
    late = waits["liftoff 1.5 s, WPNAV_JERK 1, ATC_INPUT_TC 0.15"]
    assert early - late == pytest.approx(1.5, abs=0.0026)  # whole ms of the clock + a tick


def test_stored_altitudes_are_the_plans_to_the_centimetre(built):
    """quantize_to_wire put the plan on whole cm above home; the builder sends cm + 0.5 cm
    so that ArduPilot's int(float32(z) * 100f) (AP_Mission::mavlink_int_to_mission_cmd,
    truncated) keeps that very cm: stored altitude == plan altitude, every waypoint."""
    show, choreo, missions = built
    for i, m in enumerate(missions):
        pts = [
            mv.legs.waypoints_m[i, j + 1]
            for mv in choreo.moves
            if isinstance(mv.legs, moves.MoveLegs)
            for j in np.flatnonzero(mv.legs.moving()[i])
        ]
        wps = [it for it in m.items if it.seq > 0 and it.command == MAV_CMD_NAV_WAYPOINT]
        assert len(wps) == len(pts)
        # altitude above home is geodetic (the ENU z differs by d^2/2R, 0.07 mm at 30 m)
        _, _, home_alt = geodesy.enu_to_geodetic(show.site, choreo.launch_positions[i : i + 1])
        _, _, alt = geodesy.enu_to_geodetic(show.site, np.array(pts))
        for it, a in zip(wps, alt, strict=True):
            stored_cm = int(np.float32(it.z) * np.float32(100.0))
            plan_cm = (a - home_alt[0]) * 100.0
            assert abs(plan_cm - round(plan_cm)) < 1e-6  # the plan is on whole cm
            assert stored_cm == round(plan_cm)


def test_the_autopilot_models_command_numbers_are_mavlinks():
    """showgen.autopilot (pure: no pymavlink) keeps its own copy of the commands it flies;
    each is the number pymavlink's enum gives (``files.mavcmd``)."""
    from showgen.files.mavcmd import mav_cmd

    names = [n for n in dir(auto) if n.startswith("MAV_CMD_") and n != "MAV_CMD_NAV_LAST"]
    assert "MAV_CMD_NAV_DELAY" in names
    for name in names:
        assert getattr(auto, name) == mav_cmd(name.removeprefix("MAV_CMD_")), name


def test_a_large_fleet_flown_on_every_core_is_the_same_to_the_bit(built, monkeypatch):
    """Above ``SPREAD_FLIGHT_MAX_DRONES`` the nominal flight is flown in parts by forked
    workers writing their drones' rows of one shared array: the positions are those of one
    process, bit for bit; a mission the autopilot would not fly as planned is still
    refused, naming its drone's number in the fleet (here the last, in the second part)."""
    show, choreo, missions = built
    monkeypatch.setenv("SHOWGEN_WORKERS", "2")
    alone, flights = flown.fly_nominal(show, missions, choreo)
    assert len(flights) == len(missions)
    monkeypatch.setattr(flown, "SPREAD_FLIGHT_MAX_DRONES", 1)
    shared, none = flown.fly_nominal(show, missions, choreo)
    assert none == [] and np.array_equal(alone.positions, shared.positions)
    last = missions[-1]
    faster = tuple(  # every commanded speed of the last drone half as fast again
        dataclasses.replace(it, param2=it.param2 * 1.5)
        if it.command == MAV_CMD_DO_CHANGE_SPEED
        else it
        for it in last.items
    )
    broken = dataclasses.replace(last, items=faster)
    with pytest.raises(ShowgenError, match=rf"drone {len(missions)}[:,]"):
        flown.fly_nominal(show, (*missions[:-1], broken), choreo)
