"""The show's sequence: launch grid, layered takeoff, displays, holds, landing, lights."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from choreo_helpers import display, small_displays, small_show, vertical_grid, vertical_ring

from showgen.choreograph import capt_facts, choreograph, launch_grid, takeoff_layers
from showgen.config import Launch
from showgen.errors import ShowgenError
from showgen.validate import describe, validate


def launch(rows: int = 3, cols: int = 4, spacing: float = 3.0, layers: int = 2) -> Launch:
    return Launch(rows, cols, spacing, 5.0, 2.0, layers, "own_slot")


def test_launch_grid_is_row_major_centred_on_the_ground() -> None:
    g = launch_grid(launch(), 12)
    assert g.shape == (12, 3)
    assert (g[:, 2] == 0).all()
    np.testing.assert_allclose(g.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(g[1] - g[0], [3.0, 0, 0])  # along a row: east
    np.testing.assert_allclose(g[4] - g[0], [0, 3.0, 0])  # next row: north
    # fewer drones than slots: the first n row-major slots of the same centred grid
    np.testing.assert_array_equal(launch_grid(launch(), 7), g[:7])
    with pytest.raises(ShowgenError, match="launch.rows"):
        launch_grid(launch(), 13)


def test_takeoff_layers_put_grid_neighbours_at_different_heights() -> None:
    lay = takeoff_layers(launch(rows=5, cols=6, layers=2), 30).reshape(5, 6)
    assert (lay[:, 1:] != lay[:, :-1]).all() and (lay[1:] != lay[:-1]).all()
    assert set(np.unique(takeoff_layers(launch(rows=5, cols=6, layers=3), 30))) == {0, 1, 2}


def test_small_straight_show_validates_and_is_sequenced(tmp_path) -> None:
    show = small_show(tmp_path, planner="straight")
    ch = choreograph(show, small_displays())
    tr = ch.trajectories
    res = validate(tr, show.limits)
    assert res.ok, describe(res)
    names = [t.name for t in ch.transitions]
    assert names == ["takeoff", "takeoff->grid", "grid->ring", "ring->approach", "landing"]
    # every move starts on a whole second; holds are at least hold_s
    for t in ch.transitions:
        assert t.t_start_s == int(t.t_start_s)
        assert t.planner == "straight"
    holds = {s.name: s.t_end_s - s.t_start_s for s in tr.segments if s.kind == "hold"}
    assert holds["hold grid"] >= 3.0 and holds["hold ring"] >= 2.5
    # segments tile the time line, keyframe indices match their times
    for a, b in zip(tr.segments, tr.segments[1:], strict=False):
        assert a.k_end == b.k_start and a.t_end_s == b.t_start_s
    for s in tr.segments:
        assert tr.t[s.k_start] == pytest.approx(s.t_start_s)
        assert tr.t[s.k_end] == pytest.approx(s.t_end_s)
    assert tr.segments[0].k_start == 0 and tr.segments[-1].k_end == len(tr.t) - 1
    assert np.diff(tr.t).max() <= show.choreography.sample_s + 1e-9
    # the show starts and ends on the launch grid; holds sit on the formation's slots
    np.testing.assert_array_equal(tr.positions[:, 0], ch.launch_positions)
    np.testing.assert_array_equal(tr.positions[:, -1], ch.landing_positions)
    np.testing.assert_array_equal(ch.landing_positions, ch.launch_positions)  # own_slot
    grid = next(t for t in ch.transitions if t.to_name == "grid")
    hold = next(s for s in tr.segments if s.name == "hold grid")
    slots = small_displays()[0].formation.positions
    # the slots as the mission items store them (whole 1e-7 degrees, whole cm)
    np.testing.assert_allclose(tr.positions[:, hold.k_start], slots[grid.assignment], atol=0.012)
    assert sorted(grid.assignment) == list(range(16))
    # assignment facts recorded
    assert grid.objective == "squared" and grid.assignment_cost > 0 and grid.longest_flight_m > 0
    assert grid.details["capt_holds"] is True


def test_takeoff_is_vertical_and_layered(tmp_path) -> None:
    show = small_show(tmp_path)
    ch = choreograph(show, small_displays())
    tr = ch.trajectories
    seg = tr.segments[0]
    assert seg.kind == "takeoff"
    p = tr.positions[:, seg.k_start : seg.k_end + 1]
    np.testing.assert_allclose(  # vertical: only the wire's grid (< 5 mm) moves it sideways
        p[:, :, :2],
        np.broadcast_to(ch.launch_positions[:, None, :2], p[:, :, :2].shape),
        atol=0.005,
    )
    top = p[:, -1, 2]
    np.testing.assert_allclose(np.unique(np.round(top, 2)), [5.0, 7.0])  # whole cm on the wire
    lay = top.reshape(4, 4)
    assert (lay[:, 1:] != lay[:, :-1]).all()
    land = tr.segments[-1]
    assert land.kind == "landing"
    q = tr.positions[:, land.k_start : land.k_end + 1]
    np.testing.assert_allclose(  # straight down from the approach point on the wire's grid
        q[:, :, :2],
        np.broadcast_to(ch.landing_positions[:, None, :2], q[:, :, :2].shape),
        atol=0.005,
    )


def test_lights_slot_colours_in_holds_black_on_ground_and_for_spares(tmp_path) -> None:
    show = small_show(tmp_path)
    lit = np.ones(16, dtype=bool)
    lit[[3, 9]] = False
    disp = (
        display("grid", vertical_grid(16), lit=lit, color=(255, 0, 0)),
        display("ring", vertical_ring(16), color=(0, 0, 255)),
    )
    ch = choreograph(show, disp)
    tr = ch.trajectories
    c = tr.colors
    assert c.shape == (*tr.positions.shape[:2], 3) and c.dtype == np.uint8
    assert (c[:, 0] == 0).all() and (c[:, -1] == 0).all()
    takeoff = tr.segments[0]
    assert (c[:, takeoff.k_start : takeoff.k_end + 1] == 0).all()
    grid = next(t for t in ch.transitions if t.to_name == "grid")
    hold = next(s for s in tr.segments if s.name == "hold grid")
    spare = ~lit[grid.assignment]
    held = c[:, hold.k_start]
    assert (held[spare] == 0).all()
    assert (held[~spare] == [255, 0, 0]).all()
    # the next transition blends red (or dark, for spares) into blue
    move = next(s for s in tr.segments if s.name == "grid->ring")
    mid = c[:, (move.k_start + move.k_end) // 2]
    assert (mid[~spare, 0] > 0).all() and (mid[~spare, 2] > 0).all()
    ring_hold = next(s for s in tr.segments if s.name == "hold ring")
    assert (c[:, ring_hold.k_start] == [0, 0, 255]).all()


def test_nearest_free_landing_uses_every_slot_once(tmp_path) -> None:
    show = small_show(tmp_path, landing="nearest_free")
    ch = choreograph(show, small_displays())
    assert validate(ch.trajectories, show.limits).ok
    land = ch.landing_positions
    key = lambda p: sorted(map(tuple, np.round(p, 9)))  # noqa: E731
    assert key(land) == key(ch.launch_positions)
    approach = next(t for t in ch.transitions if t.to_name == "approach")
    assert approach.objective == "squared"
    cert = approach.details["assignment_certificate"]  # proven like every display's
    assert cert["checked"] and cert["optimal"] and "u" not in cert


def test_fewer_drones_than_slots_and_mismatched_displays(tmp_path) -> None:
    # (nearest_free: the own-slot return of this set is not CAPT-safe on straight lines)
    show = small_show(tmp_path, n=14, rows=4, cols=4, landing="nearest_free")
    ch = choreograph(show, small_displays(14))
    assert len(ch.launch_positions) == 14
    assert validate(ch.trajectories, show.limits).ok
    with pytest.raises(ShowgenError, match="one slot per drone"):
        choreograph(show, (small_displays(14)[0], small_displays(13)[1]))
    with pytest.raises(ShowgenError, match="fleet.count"):
        choreograph(show, small_displays(12))


def test_capt_bound_is_the_spacing_formula() -> None:
    start = np.array([[0.0, 0, 0], [3.0, 0, 0]])
    goal = np.array([[0.0, 0, 10], [0.0, 0, 12.13]])
    f = capt_facts(start, goal, "squared", 1.5)
    assert f["capt_bound_m"] == pytest.approx(3.0 * 2.13 / np.hypot(3.0, 2.13))
    assert f["capt_holds"] is True
    assert capt_facts(start, goal, "distance", 1.5)["capt_holds"] is False


def planted_rotation(tmp_path, planner: str):
    """Two drones 2 m apart turn by 90° while flying 20 m: straight lines pass 1.41 m apart."""
    show = small_show(tmp_path, n=2, rows=1, cols=2, planner=planner)
    names = ("pair", "turned")
    show = dataclasses.replace(
        show,
        displays=tuple(
            dataclasses.replace(d, name=n) for d, n in zip(show.displays, names, strict=True)
        ),
    )
    disp = (
        display("pair", np.array([[-1.0, 30, 20], [1.0, 30, 20]])),
        display("turned", np.array([[0.0, 50, 19], [0.0, 50, 21]])),
    )
    return show, choreograph(show, disp)


@pytest.mark.slow
def test_straight_planner_leaves_a_planted_unsafe_transition_to_the_validator(tmp_path) -> None:
    show, ch = planted_rotation(tmp_path, "straight")
    res = validate(ch.trajectories, show.limits)
    assert not res.ok
    worst = res.violations[0]
    assert worst.kind == "separation" and worst.drones == (1, 2)
    # sqrt(2) for the symmetric swap, to the wire's grid (waypoints on whole 1e-7 degrees)
    assert worst.value == pytest.approx(np.sqrt(2.0), abs=0.01)
    move = next(t for t in ch.transitions if t.name == "pair->turned")
    assert move.t_start_s <= worst.t_s <= move.t_start_s + move.duration_s
    assert move.details["capt_holds"] is False


@pytest.mark.slow
def test_auto_repairs_a_planted_unsafe_transition_with_apf(tmp_path) -> None:
    pytest.importorskip("showgen.plan")
    show, ch = planted_rotation(tmp_path, "auto")
    res = validate(ch.trajectories, show.limits)
    assert res.ok, describe(res)
    by_name = {t.name: t for t in ch.transitions}
    bad = by_name["pair->turned"]
    assert bad.planner == "apf"
    assert "APF repair validated" in bad.details["auto"]
    assert bad.details["straight_min_separation_m"] < 1.5 <= bad.details["apf_min_separation_m"]
    assert bad.details["schedule"]
    assert bad.details["not_converged"] == []
    assert bad.t_start_s == int(bad.t_start_s)
    # the safe transitions stay straight
    assert by_name["takeoff->pair"].planner == "straight"
    assert by_name["turned->approach"].planner == "straight"


@pytest.mark.slow
def test_apf_planner_builds_a_show_that_validates(tmp_path) -> None:
    pytest.importorskip("showgen.plan")
    show = small_show(tmp_path, planner="apf")
    ch = choreograph(show, small_displays())
    res = validate(ch.trajectories, show.limits)
    assert res.ok, describe(res)
    moves = [t for t in ch.transitions if t.name not in ("takeoff", "landing")]
    assert all(t.planner == "apf" for t in moves)
    assert all(t.details["converged"] == 16 for t in moves)


def test_auto_does_not_try_apf_on_a_formation_above_the_ceiling(tmp_path) -> None:
    show = small_show(tmp_path, planner="auto")
    disp = (
        display("grid", vertical_grid(16)),
        display("ring", vertical_grid(16, base=145.0)),  # top rows above 150 m
    )
    ch = choreograph(show, disp)
    move = next(t for t in ch.transitions if t.to_name == "ring")
    assert move.planner == "straight"
    assert "no APF repair tried" in move.details["auto"]
    res = validate(ch.trajectories, show.limits)
    assert {v.kind for v in res.violations} == {"ceiling"}
