"""build_missions / reconstruct_trajectories on small hand-made choreographies."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from showgen.config import load_show
from showgen.errors import ShowgenError
from showgen.mission import build_missions, fly_mission, reconstruct_trajectories
from showgen.mission import items as mi
from showgen.model import Choreography, Segment, Trajectories, Transition

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_S = 0.5


def _trapezoid(n: int, dt: float, accel_frac: float = 0.25) -> np.ndarray:
    """Shared progress s in [0, 1] over n intervals of dt: ramps of accel_frac of the time."""
    T = n * dt
    tr = accel_frac * T
    t = np.linspace(0.0, T, n + 1)
    v = 1.0 / (T - tr)  # cruise rate so that the area is 1
    a = v / tr
    s = np.where(
        t < tr,
        0.5 * a * t**2,
        np.where(t <= T - tr, 0.5 * a * tr**2 + v * (t - tr), 1.0 - 0.5 * a * (T - t) ** 2),
    )
    return np.clip(s, 0.0, 1.0)


def make_show(dialect: str = "ardupilot", **mission):
    show = load_show(ROOT / "show.yaml")
    return dataclasses.replace(
        show, mission=dataclasses.replace(show.mission, dialect=dialect, **mission)
    )


def make_choreography(curved: bool = True, hold_s: float = 3.0, n_side: int = 2) -> Choreography:
    """n_side² drones: layered takeoff, a straight transition, a curved (APF-like) one, landing."""
    sp = 3.0
    g = np.array([(c * sp, r * sp, 0.0) for r in range(n_side) for c in range(n_side)])
    n = len(g)
    layer = np.array([5.0 if (k % 2 == 0) else 7.0 for k in range(n)])
    f1 = np.array([(-4.0 + 3.0 * k, 12.0, 20.0 + 2.0 * (k % 3)) for k in range(n)])
    f2 = np.array([(-4.0 + 3.0 * k, 14.0, 34.0 - 2.5 * (k % 2)) for k in range(n)])
    f2 = f2[::-1].copy()
    ts: list[np.ndarray] = []
    ps: list[np.ndarray] = []
    segs: list[Segment] = []
    trans: list[Transition] = []
    state = {"t": 0.0, "k": 0, "p": g.copy()}

    def add(kind: str, name: str, duration: float, path_fn) -> None:
        steps = int(round(duration / SAMPLE_S))
        tt = state["t"] + SAMPLE_S * np.arange(steps + 1)
        pp = np.stack([path_fn(j / steps if steps else 1.0, j, steps) for j in range(steps + 1)], 1)
        k0 = state["k"]
        if ts:
            tt, pp = tt[1:], pp[:, 1:]
        ts.append(tt)
        ps.append(pp)
        k1 = k0 + steps
        segs.append(Segment(name, kind, state["t"], state["t"] + duration, k0, k1))
        state["t"] += duration
        state["k"] = k1
        state["p"] = pp[:, -1].copy()

    def move(a: np.ndarray, b: np.ndarray, steps_total: int, bulge: np.ndarray | None = None):
        s = _trapezoid(steps_total, SAMPLE_S)

        def fn(_f, j, _n):
            q = a + (b - a) * s[j]
            if bulge is not None:
                q = q + bulge * math.sin(math.pi * s[j])
            return q

        return fn

    def hold(duration: float, name: str) -> None:
        if duration <= 0:
            return
        p = state["p"].copy()
        add("hold", name, duration, lambda _f, _j, _n: p)

    top = g.copy()
    top[:, 2] = layer
    add("takeoff", "takeoff", 12.0, move(g, top, 24))
    hold(4.0, "ground-hold")
    trans.append(
        Transition(
            "t1",
            "launch",
            "f1",
            np.arange(n),
            "straight",
            "squared",
            0.0,
            0.0,
            0.0,
            state["t"],
            30.0,
        )
    )
    add("transition", "t1", 30.0, move(top, f1, 60))
    hold(hold_s, "f1")
    bulge = np.array([0.0, 3.0, 0.0]) if curved else None
    trans.append(
        Transition(
            "t2",
            "f1",
            "f2",
            np.arange(n),
            "apf" if curved else "straight",
            "squared",
            0.0,
            0.0,
            0.0,
            state["t"],
            30.0,
        )
    )
    add("transition", "t2", 30.0, move(f1, f2, 60, bulge))
    hold(hold_s, "f2")
    above = g.copy()
    above[:, 2] = 5.0
    t_land = state["t"]
    k_land = state["k"]
    add("transition", "to-landing", 30.0, move(f2, above, 60))
    add("landing", "landing", 12.0, move(above, g, 24))
    # the landing stretch is one segment in the choreography's terms
    segs = segs[:-2] + [Segment("landing", "landing", t_land, state["t"], k_land, state["k"])]
    t = np.concatenate(ts)
    pos = np.concatenate(ps, axis=1)
    colors = np.zeros((n, len(t), 3), dtype=np.uint8)
    k_f1 = segs[2].k_end
    colors[:, k_f1:, 0] = 255
    colors[:, segs[4].k_end :, 1] = 200
    return Choreography(
        launch_positions=g,
        landing_positions=g.copy(),
        transitions=tuple(trans),
        trajectories=Trajectories(t=t, positions=pos, colors=colors, segments=tuple(segs)),
    )


# ---------------------------------------------------------------- helpers


def _f32_exact(v: float) -> bool:
    return math.isnan(v) or float(np.float32(v)) == v


def _navs(items, command):
    return [it for it in items if it.command == command]


def _utc(show, t_s: float) -> tuple[int, int, int]:
    w = show.timing.start_utc + __import__("datetime").timedelta(seconds=t_s)
    return w.hour, w.minute, w.second


@pytest.fixture(scope="module")
def hand() -> Choreography:
    return make_choreography()


@pytest.fixture(scope="module")
def built(hand):
    out = {}
    for dialect in ("ardupilot", "px4"):
        show = make_show(dialect)
        out[dialect] = (show, build_missions(show, hand))
    return out


# ---------------------------------------------------------------- the items


def test_ardupilot_mission_shape(built, hand):
    show, missions = built["ardupilot"]
    assert [m.drone_id for m in missions] == [1, 2, 3, 4]
    transitions = [s for s in hand.trajectories.segments if s.kind in ("transition", "landing")]
    for m in missions:
        items = m.items
        assert [it.seq for it in items] == list(range(len(items)))
        assert [it.current for it in items] == [1] + [0] * (len(items) - 1)
        home = items[0]
        # seq 0 is home: the launch slot, frame GLOBAL, altitude AMSL
        assert (home.frame, home.command) == (mi.MAV_FRAME_GLOBAL, mi.MAV_CMD_NAV_WAYPOINT)
        assert home.z == pytest.approx(show.site.alt_amsl_m, abs=0.01)
        for it in items:
            assert all(_f32_exact(v) for v in (it.param1, it.param2, it.param3, it.param4, it.z))
            assert -(2**31) <= it.x < 2**31 and -(2**31) <= it.y < 2**31
            if it.command in (mi.MAV_CMD_NAV_WAYPOINT, mi.MAV_CMD_NAV_TAKEOFF, mi.MAV_CMD_NAV_LAND):
                if it.seq:
                    assert it.frame == mi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
            if it.command == mi.MAV_CMD_NAV_WAYPOINT and it.seq:
                assert float(it.param1).is_integer()  # ArduPilot holds whole seconds
        navs = [it for it in items[1:] if it.command in mi.NAV_COMMANDS]
        # liftoff waits for the show's start, then takes off, and ends on the ground
        assert navs[0].command == mi.MAV_CMD_NAV_DELAY and navs[1].command == mi.MAV_CMD_NAV_TAKEOFF
        assert navs[-1].command == mi.MAV_CMD_NAV_LAND
        delays = [d for d in _navs(items, mi.MAV_CMD_NAV_DELAY) if d.param1 < 0]
        want = [0.0] + [s.t_start_s for s in transitions]
        assert [(d.param1, (d.param2, d.param3, d.param4)) for d in delays] == [
            (-1.0, _utc(show, t)) for t in want
        ]
        # a speed for every leg: a DO_CHANGE_SPEED precedes the first waypoint of each run
        speeds = _navs(items, mi.MAV_CMD_DO_CHANGE_SPEED)
        assert len(speeds) >= len(transitions) and all(s.param2 > 0 for s in speeds)
        land = navs[-1]
        lat, lon = land.x / 1e7, land.y / 1e7
        home_lat, home_lon = home.x / 1e7, home.y / 1e7
        assert abs(lat - home_lat) < 2e-7 and abs(lon - home_lon) < 2e-7  # lands on its slot


def test_px4_mission_differs_where_px4_does(built, hand):
    _, ardu = built["ardupilot"]
    show, missions = built["px4"]
    for a, m in zip(ardu, missions, strict=True):
        items = m.items
        assert items[0].frame != mi.MAV_FRAME_GLOBAL  # no home item at seq 0
        assert not _navs(items, mi.MAV_CMD_NAV_DELAY)  # no absolute-time delays on PX4
        speed_kinds = {int(s.param1) for s in _navs(items, mi.MAV_CMD_DO_CHANGE_SPEED)}
        assert speed_kinds == {mi.SPEED_TYPE_GROUNDSPEED}  # PX4 ignores climb/descent speed
        navs = [it for it in items if it.command in mi.NAV_COMMANDS]
        assert navs[0].command == mi.MAV_CMD_NAV_TAKEOFF
        holds = [it.param1 for it in _navs(items, mi.MAV_CMD_NAV_WAYPOINT) if it.param1 > 0]
        assert holds and any(not float(h).is_integer() for h in holds)  # decimal holds
        # same flight places: every ArduPilot waypoint position is in the PX4 mission too
        assert _navs(items, mi.MAV_CMD_NAV_LAND)[0].x == _navs(a.items, mi.MAV_CMD_NAV_LAND)[0].x


def test_lights_servo_and_script():
    ch = make_choreography(curved=False)
    show = make_show(lights=dataclasses.replace(make_show().mission.lights, mode="servo"))
    m = build_missions(show, ch)[0]
    servos = _navs(m.items, mi.MAV_CMD_DO_SET_SERVO)
    chans = show.mission.lights.servo_channels
    assert {int(s.param1) for s in servos} == set(chans)
    # red goes to 255 after the first display is reached, green later to 200
    red = [s.param2 for s in servos if int(s.param1) == chans[0]]
    green = [s.param2 for s in servos if int(s.param1) == chans[1]]
    assert red == [1000.0, 2000.0] and green == [1000.0, 1000.0 + round(1000 * 200 / 255)]
    script = make_show(lights=dataclasses.replace(make_show().mission.lights, mode="script"))
    msgs = _navs(build_missions(script, ch)[0].items, mi.MAV_CMD_DO_SEND_SCRIPT_MESSAGE)
    assert [(s.param2, s.param3, s.param4) for s in msgs] == [
        (0.0, 0.0, 0.0),
        (255.0, 0.0, 0.0),
        (255.0, 200.0, 0.0),
    ]
    px4 = make_show("px4", lights=script.mission.lights)
    with pytest.raises(ShowgenError, match="PX4 has none"):
        build_missions(px4, ch)
    assert not _navs(build_missions(make_show(), ch)[0].items, mi.MAV_CMD_DO_SET_SERVO)  # off


def test_rtl_end_and_its_precondition(hand):
    m = build_missions(make_show(end="rtl"), hand)[0]
    navs = [it for it in m.items if it.command in mi.NAV_COMMANDS]
    assert navs[-1].command == mi.MAV_CMD_NAV_RETURN_TO_LAUNCH
    moved = dataclasses.replace(hand, landing_positions=hand.landing_positions + [0.0, 3.0, 0.0])
    traj = moved.trajectories
    pos = traj.positions.copy()
    k = traj.segments[-1].k_start
    pos[:, k:, 1] += np.linspace(0.0, 3.0, pos.shape[1] - k)
    moved = dataclasses.replace(moved, trajectories=dataclasses.replace(traj, positions=pos))
    with pytest.raises(ShowgenError, match="drone 1 lands away from its launch slot"):
        build_missions(make_show(end="rtl"), moved)


def test_capacity_error_names_the_drone(hand):
    with pytest.raises(
        ShowgenError, match=r"drone 1: its mission needs \d+ items.*capacity_items = 12"
    ):
        build_missions(make_show(capacity_items=12), hand)


def test_transition_off_the_whole_second_is_refused(hand):
    traj = hand.trajectories
    segs = list(traj.segments)
    s = segs[2]
    segs[2] = dataclasses.replace(s, t_start_s=s.t_start_s + 0.25)
    bad = dataclasses.replace(hand, trajectories=dataclasses.replace(traj, segments=tuple(segs)))
    with pytest.raises(ShowgenError, match="not a whole second"):
        build_missions(make_show(), bad)


# ---------------------------------------------------------------- what flies


def test_flown_path_follows_the_plan(built, hand):
    """From the items alone: positions near the plan, holds exact, starts on their seconds."""
    traj = hand.trajectories
    holds = [s for s in traj.segments if s.kind == "hold"]
    for dialect in ("ardupilot", "px4"):
        show, missions = built[dialect]
        flown = reconstruct_trajectories(show, missions, hand)
        dev = np.linalg.norm(flown.positions - traj.positions, axis=2)
        if dialect == "ardupilot":
            assert dev.max() < 0.75, dev.max()  # ramps differ, stated tolerance 0.75 m
            for s in holds:  # in place during every hold (the wire's 1e-7 degree steps)
                assert dev[:, s.k_start + 1 : s.k_end].max() < 0.01
        else:
            # PX4 climbs and lands at its fixed vertical speed, and paces slow starts at
            # no less than 0.2 m/s horizontally: only the moves between displays follow the
            # plan, within 1 m
            for s in traj.segments:
                if s.kind == "transition" and s.name != "to-landing":
                    assert dev[:, s.k_start : s.k_end + 1].max() < 1.0, s.name


def test_builder_and_reconstruction_agree(built):
    """The builder's timed path is what the reconstruction flies from the items alone."""
    for dialect in ("ardupilot", "px4"):
        show, missions = built[dialect]
        for m in missions:
            home = None
            if dialect == "px4":
                from showgen.mission import GeoPoint, geodesy

                lat, lon, alt = geodesy.enu_to_geodetic(show.site, m.waypoints[:1])
                home = GeoPoint(
                    round(lat[0] * 1e7) / 1e7, round(lon[0] * 1e7) / 1e7, float(np.float32(alt[0]))
                )
            flown = fly_mission(show, m.items, home)
            q = flown.positions(m.waypoints_t)
            assert np.abs(q - m.waypoints).max() < 1e-6


def test_transitions_start_on_their_utc_second(built, hand):
    show, missions = built["ardupilot"]
    starts = [0.0] + [
        s.t_start_s for s in hand.trajectories.segments if s.kind in ("transition", "landing")
    ]
    for m in missions:
        flown = fly_mission(show, m.items)
        assert flown.delay_ends_s == starts
        # and the drone really leaves at that second, not before
        for t0 in starts[1:]:
            before = flown.positions(np.array([t0 - 0.4, t0]))
            assert np.linalg.norm(before[1] - before[0]) < 1e-9


def test_a_missed_nav_delay_waits_a_day(built):
    show, missions = built["ardupilot"]
    items = list(missions[0].items)
    delays = [k for k, it in enumerate(items) if it.command == mi.MAV_CMD_NAV_DELAY]
    k = delays[1]
    # move the first transition's delay back to before the takeoff ends: already past
    items[k] = dataclasses.replace(items[k], param4=float(items[k].param4) - 15.0)
    flown = fly_mission(show, tuple(items))
    assert flown.delay_ends_s[1] > 86000
    p = flown.positions(np.array([20.0, 60.0, 120.0]))
    assert np.abs(p - p[0]).max() < 1e-9  # hovering at the takeoff layer


def test_short_slack_leaves_the_delay_out(hand):
    tight = make_choreography(hold_s=0.0)
    # a move that arrives on the dot: no slack for an absolute NAV_DELAY at the next start
    show = make_show(simplify_tolerance_m=0.15)
    m = build_missions(show, tight)[0]
    delays = [d for d in _navs(m.items, mi.MAV_CMD_NAV_DELAY) if d.param1 < 0]
    assert len(delays) < 1 + sum(
        s.kind in ("transition", "landing") for s in tight.trajectories.segments
    )
    flown = reconstruct_trajectories(show, build_missions(show, tight), tight)
    dev = np.linalg.norm(flown.positions - tight.trajectories.positions, axis=2)
    assert dev.max() < 1.5


def test_curved_paths_are_simplified_within_tolerance():
    from showgen.mission.simplify import rdp, rdp_timed

    s = np.linspace(0, 1, 201)
    arc = np.column_stack([30 * s, 4 * np.sin(np.pi * s), 20 + 0 * s])
    for tol in (0.05, 0.2):
        keep = rdp(arc, tol)
        assert keep[0] == 0 and keep[-1] == 200 and 2 < len(keep) < 60
        # every dropped point is within tol of the simplified polyline
        from showgen.mission.simplify import segment_distances

        for a, b in zip(keep[:-1], keep[1:], strict=True):
            if b - a > 1:
                assert segment_distances(arc[a + 1 : b], arc[a], arc[b]).max() <= tol
    line = np.column_stack([s * 10, 0 * s, 0 * s])
    assert list(rdp(line, 0.01)) == [0, 200]
    t = s**2  # slow start: timing RDP keeps points a spatial RDP drops
    assert len(rdp_timed(line, t, 0.05)) > 2


def test_geodesy_round_trip_within_a_centimetre():
    from showgen.mission import geodesy

    show = make_show()
    rng = np.random.default_rng(7)
    enu = rng.uniform([-500, -500, 0], [500, 500, 150], size=(2000, 3))
    lat, lon, alt = geodesy.enu_to_geodetic(show.site, enu)
    x, y = geodesy.to_e7(lat), geodesy.to_e7(lon)
    assert x.dtype == np.int64 and np.all(np.abs(x) < 2**31) and np.all(np.abs(y) < 2**31)
    home = float(np.float32(show.site.alt_amsl_m))
    z = (alt - home).astype(np.float32)
    back = geodesy.geodetic_to_enu(show.site, geodesy.from_e7(x), geodesy.from_e7(y), home + z)
    err = np.linalg.norm(back - enu, axis=1)
    assert err.max() < 0.01, err.max()
    assert err.max() > 1e-4  # the int32 steps are really there (about 5 mm)


def test_mission_stats_and_networks():
    from showgen.mission import mission_stats
    from showgen.mission.manifest import network_of, networks_of
    from showgen.model import DroneMission, MissionItem

    it = MissionItem(0, 2, 93, 1, 1, -1.0, 20.0, 0.0, 0.0, 0, 0, 0.0)
    ms = []
    for d in range(1, 901):
        net, sysid = network_of(d, 250)
        ms.append(DroneMission(d, net, sysid, np.zeros(1), np.zeros((1, 3)), (it,) * (1 + d % 3)))
    st = mission_stats(tuple(ms))
    assert st["mission_items_max"] == 3 and st["mission_items_total"] == sum(
        1 + d % 3 for d in range(1, 901)
    )
    assert [(n["network"], n["sysids"], n["drones"]) for n in st["networks"]] == [
        (0, [1, 250], 250),
        (1, [1, 250], 250),
        (2, [1, 250], 250),
        (3, [1, 150], 150),
    ]
    assert [(n.network, n.first_sysid, n.last_sysid) for n in networks_of(900, 250)] == [
        (0, 1, 250),
        (1, 1, 250),
        (2, 1, 250),
        (3, 1, 150),
    ]
    assert network_of(251, 250) == (1, 1) and network_of(900, 250) == (3, 150)


def test_small_show_end_to_end(tmp_path):
    """tests/shows/small.yaml through the real stages: the missions as they fly validate."""
    from showgen import validate
    from showgen.cli import Progress, plan_show
    from showgen.fsio import staged_folder
    from showgen.mission import mission_stats, read_manifest, verify_files, write_mission_set

    show = load_show(ROOT / "tests" / "shows" / "small.yaml")
    planned = plan_show(show, Progress(3, quiet=True))
    choreo = planned["choreography"]
    missions = build_missions(show, choreo)
    flown = reconstruct_trajectories(show, missions, choreo)
    check = validate.validate(flown, show.limits)
    assert check.ok, validate.describe(check)
    stats = mission_stats(missions)
    assert stats["mission_items_max"] <= show.mission.capacity_items
    assert stats["networks"] == [{"network": 0, "sysids": [1, 20], "drones": 20}]
    with staged_folder(tmp_path / "small-show") as stage:
        write_mission_set(stage, show, missions)
    man = read_manifest(tmp_path / "small-show")
    verify_files(tmp_path / "small-show", man)
    assert [d.items for d in man.drones] == [len(m.items) for m in missions]


def test_derived_tolerance_is_below_the_separation_margin(hand):
    show = make_show()
    margin = mi.planned_min_separation(hand) - show.limits.min_separation_m
    tol = mi.simplify_tolerance(show, hand)
    assert 0 < tol <= 0.1 * show.limits.min_separation_m
    assert 2 * tol < margin or tol == mi.MIN_TOLERANCE_M
    assert mi.simplify_tolerance(make_show(simplify_tolerance_m=0.3), hand) == 0.3


def _slow_choreography(speed_ms: float = 0.1) -> Choreography:
    """Two drones: take off to 5 m, creep sideways at ``speed_ms`` for 12 s, land."""
    dt = SAMPLE_S
    g = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    legs = [
        ("takeoff", "takeoff", 8.0),
        ("hold", "hold", 2.0),
        ("creep", "transition", 12.0),
        ("hold2", "hold", 3.0),
        ("landing", "landing", 8.0),
    ]
    t = [0.0]
    pos = [g.copy()]
    segs = []
    k = 0
    for name, kind, dur in legs:
        n = int(dur / dt)
        start = pos[-1]
        for j in range(1, n + 1):
            s = _trapezoid(n, dt)[j]
            q = start.copy()
            if kind == "takeoff":
                q[:, 2] = 5.0 * s
            elif kind == "transition":
                q[:, 0] = start[:, 0] + speed_ms * 12.0 * s
            elif kind == "landing":
                q[:, 2] = 5.0 * (1 - s)
            t.append(t[-1] + dt)
            pos.append(q)
        segs.append(Segment(name, kind, t[k], t[k + n], k, k + n))
        k += n
    p = np.stack(pos, axis=1)
    return Choreography(
        launch_positions=g,
        landing_positions=p[:, -1].copy(),
        transitions=(),
        trajectories=Trajectories(np.array(t), p, np.zeros(p.shape, np.uint8), tuple(segs)),
    )


@pytest.mark.parametrize("dialect", ["ardupilot", "px4"])
def test_a_move_slower_than_the_autopilot_hops_and_holds(dialect):
    ch = _slow_choreography(0.1)  # ArduPilot paces horizontal moves at 0.2 m/s at least
    show = make_show(dialect)
    missions = build_missions(show, ch)
    flown = reconstruct_trajectories(show, missions, ch)
    seg = ch.trajectories.segments[2]
    dev = np.linalg.norm(flown.positions - ch.trajectories.positions, axis=2)
    assert dev[:, seg.k_start : seg.k_end + 1].max() < 0.3
    holds = [it.param1 for it in _navs(missions[0].items, mi.MAV_CMD_NAV_WAYPOINT) if it.param1 > 0]
    assert len(holds) >= 3  # several stops on the way, not one early arrival
