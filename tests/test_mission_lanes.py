"""The fleet-wide (vectorised) autopilot model equals the per-drone one, bit for bit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_mission_build import _slow_choreography, make_choreography, make_show

from showgen.mission import build_missions, fly_mission, geodesy
from showgen.mission import items as mi
from showgen.mission import kinematics as K
from showgen.mission import lanes as L
from showgen.mission.fleetfly import ItemColumns, fly_missions
from showgen.mission.manifest import GeoPoint


def _random_legs(rng: np.random.Generator, m: int) -> tuple[np.ndarray, ...]:
    u = np.where(rng.random(m) < 0.5, 0.0, rng.uniform(0, 3, m))
    v = rng.uniform(0.05, 10, m)
    length = np.where(rng.random(m) < 0.1, rng.uniform(0, 1e-3, m), rng.uniform(0, 40, m))
    acc = rng.choice([2.5, 1.0, 2.3, 1.7], m) * rng.uniform(0.5, 1.5, m)
    b_end = np.where(rng.random(m) < 0.4, 0.0, rng.uniform(0, 30, m))
    return u, v, length, acc, b_end


def test_leg_profile_lanes_equal_the_scalar_profile():
    rng = np.random.default_rng(1)
    u, v, length, acc, b_end = _random_legs(rng, 4000)
    ds, va, vb, total, exit_v = L.leg_profile(u, v, length, acc, b_end)
    for i in range(len(u)):
        pieces, t, e = K.leg_profile(float(u[i]), float(v[i]), float(length[i]), acc[i], b_end[i])
        got = [(ds[i, j], va[i, j], vb[i, j]) for j in range(4) if ds[i, j] > 0]
        assert got == [tuple(p) for p in pieces]
        assert (t, e) == (total[i], exit_v[i])
    assert L.leg_time(u, v, length, acc, b_end).tolist() == total.tolist()


def test_speed_solve_lanes_stop_on_brentqs_float():
    rng = np.random.default_rng(2)
    u, _, length, acc, b_end = _random_legs(rng, 3000)
    target = rng.uniform(0.1, 30, len(u))
    v_max = rng.uniform(0.5, 10, len(u))
    v_min = rng.choice([0.2, 0.1, 0.35], len(u))
    got = L.solve_speed(u, target, length, acc, b_end, v_max, v_min)
    solve = K.solve_speed.__wrapped__  # uncached: every call really runs brentq
    want = [
        solve(*(float(a[i]) for a in (u, target, length, acc, b_end, v_max, v_min)))
        for i in range(len(u))
    ]
    assert got.tolist() == want
    # the three ways out: too slow to be on time, early at the slowest, and a real root
    assert (got == v_max).any() and (got == np.minimum(v_min, v_max)).any()
    assert ((got > np.minimum(v_min, v_max)) & (got < v_max)).any()


def _fleet_vs_scalar(show, choreo, missions) -> None:
    t = choreo.trajectories.t
    homes = None
    home_points: list[GeoPoint | None] = [None] * len(missions)
    if show.mission.dialect == "px4":
        lat, lon, alt = geodesy.enu_to_geodetic(show.site, choreo.launch_positions)
        la, lo = geodesy.to_e7(lat) / 1e7, geodesy.to_e7(lon) / 1e7
        al = alt.astype(np.float32).astype(float)
        homes = np.column_stack([la, lo, al])
        home_points = [GeoPoint(*map(float, r)) for r in homes]
    flight = fly_missions(show, ItemColumns.from_items([m.items for m in missions]), homes)
    got = flight.positions(t)
    for i, m in enumerate(missions):
        want = fly_mission(show, m.items, home_points[i]).positions(t)
        assert np.array_equal(got[i], want), f"drone {i + 1}"
    # sampled anywhere, not only on keyframes
    tt = np.linspace(-5.0, float(t[-1]) + 5.0, 997)
    got = flight.positions(tt)
    for i, m in enumerate(missions):
        assert np.array_equal(got[i], fly_mission(show, m.items, home_points[i]).positions(tt))


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_fleet_flight_equals_fly_mission(dialect):
    choreo = make_choreography(curved=True, n_side=3)
    show = make_show(dialect)
    _fleet_vs_scalar(show, choreo, build_missions(show, choreo))


def test_fleet_flight_with_lights_rtl_hops_and_missed_delays():
    choreo = make_choreography(curved=False)
    lights = dataclasses.replace(make_show().mission.lights, mode="servo")
    for show in (make_show(lights=lights), make_show(end="rtl")):
        _fleet_vs_scalar(show, choreo, build_missions(show, choreo))
    slow = _slow_choreography(0.1)
    for dialect in ("ardupilot", "px4"):
        show = make_show(dialect)
        _fleet_vs_scalar(show, slow, build_missions(show, slow))
    # a NAV_DELAY whose time has passed waits a day; a relative one waits its seconds
    show = make_show()
    missions = list(build_missions(show, choreo))
    items = list(missions[0].items)
    delays = [k for k, it in enumerate(items) if it.command == mi.MAV_CMD_NAV_DELAY]
    items[delays[1]] = dataclasses.replace(items[delays[1]], param4=items[delays[1]].param4 - 15)
    items[delays[2]] = dataclasses.replace(items[delays[2]], param1=3.0)
    missions[0] = dataclasses.replace(missions[0], items=tuple(items))
    _fleet_vs_scalar(show, choreo, tuple(missions))


def _same_missions(show, choreo) -> None:
    fast = build_missions(show, choreo)
    ref = mi.build_missions_per_drone(show, choreo)
    assert len(fast) == len(ref)
    for a, b in zip(fast, ref, strict=True):
        assert (a.drone_id, a.network, a.sysid) == (b.drone_id, b.network, b.sysid)
        # repr: every float to its last bit, NaN equal to NaN, -0.0 apart from 0.0
        assert repr(a.items) == repr(b.items), f"drone {a.drone_id}"
        assert np.array_equal(a.waypoints_t, b.waypoints_t)
        assert np.array_equal(a.waypoints, b.waypoints)


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_fleet_builder_makes_the_per_drone_builders_items(dialect):
    show = make_show(dialect)
    _same_missions(show, make_choreography(curved=True, n_side=3))
    _same_missions(show, make_choreography(curved=False, hold_s=0.0))  # short slack
    _same_missions(show, _slow_choreography(0.1))  # hop and hold
    _same_missions(make_show(dialect, simplify_tolerance_m=0.15), make_choreography(hold_s=0.0))


def test_fleet_builder_with_lights_and_rtl():
    choreo = make_choreography(curved=False)
    for mode in ("servo", "script"):
        lights = dataclasses.replace(make_show().mission.lights, mode=mode)
        _same_missions(make_show(lights=lights), choreo)
    _same_missions(make_show(end="rtl"), choreo)


def test_fleet_builder_on_a_planned_show():
    """tests/shows/small.yaml with APF paths (curved, many waypoints) and straight ones."""
    from pathlib import Path

    from showgen import choreograph, formation
    from showgen.config import load_show

    base = load_show(Path(__file__).parent / "shows" / "small.yaml")
    for planner in ("straight", "apf"):
        show = dataclasses.replace(
            base, choreography=dataclasses.replace(base.choreography, planner=planner)
        )
        choreo = choreograph.choreograph(show, formation.build_displays(show))
        _same_missions(show, choreo)
        px4 = dataclasses.replace(show, mission=dataclasses.replace(show.mission, dialect="px4"))
        _same_missions(px4, choreo)
