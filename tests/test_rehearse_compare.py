"""The pure part of the rehearsal: flown vs planned figures, the show clock, the verdict."""

from __future__ import annotations

import numpy as np
import pytest

from showgen.model import Segment, Trajectories
from showgen.rehearsal_compare import (
    FlownTrack,
    compare,
    deviation_by_segment,
    flown_on_grid,
    resample,
)
from showgen.rehearse import RehearsedShow, judge
from showgen.rehearse.ground import Telemetry, show_times


def _plan() -> Trajectories:
    """Three drones, 0..20 s: takeoff to 10 m (0..4 s), a 6 s transition east, a hold."""
    t = np.arange(0.0, 20.01, 0.5)
    n = 3
    pos = np.zeros((n, len(t), 3))
    for i in range(n):
        pos[i, :, 1] = 4.0 * i  # 4 m apart along north
        pos[i, :, 2] = np.clip(t / 4.0, 0, 1) * 10.0
        pos[i, :, 0] = np.clip((t - 4.0) / 6.0, 0, 1) * 12.0
    segs = (
        Segment("takeoff", "takeoff", 0.0, 4.0, 0, 8),
        Segment("takeoff->line", "transition", 4.0, 10.0, 8, 20),
        Segment("hold line", "hold", 10.0, 20.0, 20, 40),
    )
    return Trajectories(t, pos, np.zeros((n, len(t), 3), np.uint8), segs)


def _track(plan: Trajectories, i: int, t: np.ndarray, offset=(0.0, 0.0, 0.0), delay_s=0.0):
    p = np.stack(
        [
            np.interp(np.clip(t - delay_s, 0, None), plan.t, plan.positions[i, :, k])
            for k in range(3)
        ],
        axis=1,
    )
    return FlownTrack(i + 1, t, p + np.asarray(offset), True)


def test_deviation_is_measured_at_the_same_show_time():
    plan = _plan()
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0, 20, 300))  # irregular stamps, as telemetry arrives
    tracks = [_track(plan, 0, t), _track(plan, 1, t, offset=(0, 0, 0.7)), _track(plan, 2, t)]
    r = compare(plan, tracks, arrival_tolerance_m=1.0)
    by = {d["drone"]: d for d in r["drones"]}
    assert by[1]["max_dev_m"] == pytest.approx(0.0, abs=1e-9)
    assert by[2]["max_dev_m"] == pytest.approx(0.7)
    assert by[2]["rms_dev_m"] == pytest.approx(0.7)
    assert r["max_deviation_m"] == pytest.approx(0.7)
    assert r["unfinished"] == []
    # a drone 1.5 s late in the transition deviates by speed x delay (2 m/s x 1.5 s = 3 m)
    late = _track(plan, 0, t)
    late.positions[:, 0] = _track(plan, 0, t, delay_s=1.5).positions[:, 0]  # east leg only
    r = compare(plan, [late, tracks[1], tracks[2]], arrival_tolerance_m=1.0)
    assert r["drones"][0]["max_dev_m"] == pytest.approx(3.0, abs=0.05)
    seg = {s["segment"]: s for s in r["deviation_by_segment"]}
    assert seg["takeoff->line"]["max_dev_m"] == pytest.approx(3.0, abs=0.05)
    assert seg["takeoff->line"]["drone"] == 1
    # it reached its slot 1.5 s late: the arrival says so (grid resolution 0.5 s)
    arr = r["arrivals"][0]
    assert arr["segment"] == "takeoff->line"
    assert arr["arrival_delay_s"] == pytest.approx(1.5 - 1.0 / 2.0, abs=0.51)
    assert arr["drones_not_arrived"] == []


def test_flown_separation_where_and_when():
    plan = _plan()
    t = np.arange(0, 20.01, 0.25)
    tracks = [_track(plan, i, t) for i in range(3)]
    # drone 2 drifts north towards drone 3 during the hold, closest (1.0 m) at t = 15 s
    drift = np.clip(1.0 - np.abs(t - 15.0) / 3.0, 0, 1) * 3.0
    p = tracks[1].positions.copy()
    p[:, 1] += drift
    tracks[1] = FlownTrack(2, t, p, True)
    r = compare(plan, tracks, arrival_tolerance_m=1.0, grid_step_s=0.25)
    assert r["min_separation_m"] == pytest.approx(1.0, abs=1e-6)
    assert sorted(r["min_separation_at"]["drones"]) == [2, 3]
    assert r["min_separation_at"]["t_s"] == pytest.approx(15.0)


def test_a_silent_drone_is_not_invented_across_its_gap():
    plan = _plan()
    t = np.concatenate([np.arange(0, 8, 0.5), np.arange(14, 20.01, 0.5)])
    tr = _track(plan, 0, t)
    grid = np.arange(0, 20.01, 0.5)
    on_grid = resample(tr, grid, gap_s=2.0)
    assert np.isnan(on_grid[(grid > 8) & (grid < 14)]).all()
    assert np.isfinite(on_grid[grid < 7.5]).all() and np.isfinite(on_grid[grid > 14]).all()
    # over that gap separation is unverified, and the comparison says where
    others = [_track(plan, i, np.arange(0, 20.01, 0.5)) for i in (1, 2)]
    r = compare(plan, [tr, *others], arrival_tolerance_m=1.0, gap_s=2.0)
    assert r["separation_unverified"] == [{"from_s": 8.0, "to_s": 13.5}]
    assert r["separation_unverified_s"] == pytest.approx(5.5)
    assert r["separation_coverage"] < 1.0
    # and a dead drone (telemetry stops at 8 s) is unfinished and not counted as a late arrival
    dead = FlownTrack(
        1, np.arange(0, 8, 0.5), _track(plan, 0, np.arange(0, 8, 0.5)).positions, False
    )
    others = [_track(plan, i, np.arange(0, 20.01, 0.5)) for i in (1, 2)]
    r = compare(plan, [dead, *others], arrival_tolerance_m=1.0)
    assert r["unfinished"] == [1]
    assert r["arrivals"][0]["drones_not_arrived"] == [1]
    assert r["arrivals"][0]["drones_not_arrived_tracked"] == []
    assert r["arrivals"][0]["drones_unverified"] == [1]
    assert r["separation_unverified"] == []  # silence after its last word is not a gap
    _, flown = flown_on_grid(plan, [dead, *others])
    assert np.isnan(flown[0, -1]).all()


def test_deviation_after_the_plan_has_its_own_bucket():
    plan = _plan()
    t = np.arange(0, 25.01, 0.5)  # telemetry goes on 5 s after the plan's end
    tr = _track(plan, 0, t)
    p = tr.positions.copy()
    p[t > 20, 2] += 3.0
    rows = deviation_by_segment(plan, [FlownTrack(1, t, p, True)])
    after = rows[-1]
    assert after["segment"] == "after the plan"
    assert after["max_dev_m"] == pytest.approx(3.0)
    assert all(r["max_dev_m"] == pytest.approx(0.0) for r in rows[:-1])


def test_show_times_come_from_the_vehicles_system_time():
    start = 1_798_747_200.0  # 2026-12-31T20:00:00Z
    tel = Telemetry()
    # booted 30 s before the show's start (its time_boot_ms counts from there)
    tel.sync = [
        (int((start - 30.0 + 10.0) * 1e6), 10_000),
        (int((start - 30.0 + 40.0) * 1e6), 40_000),
    ]
    tel.boot_ms = [5_000, 30_000, 30_500, 45_250]
    t = show_times(tel, start)
    assert t == pytest.approx([-25.0, 0.0, 0.5, 15.25], abs=1e-6)
    # without any SYSTEM_TIME nothing can be placed on the show clock
    assert np.isnan(show_times(Telemetry(boot_ms=[1, 2]), start)).all()


def _result(**kw):
    base = {
        "drones": [{"drone": 1, "max_dev_m": 0.5, "max_dev_at_s": 3.0}],
        "max_deviation_m": 0.5,
        "min_separation_m": 2.0,
        "min_separation_at": {"drones": [1, 2], "t_s": 4.0},
        "arrivals": [{"segment": "a->b", "drones_not_arrived_tracked": []}],
        "unfinished": [],
        "telemetry_samples": 100,
    }
    base.update(kw)
    return base


def test_judge_names_every_broken_limit():
    rehearsed = RehearsedShow(
        None,  # type: ignore[arg-type]
        _plan(),
        "choreography",
        max_deviation_m=2.0,
        arrival_tolerance_m=1.0,
        min_separation_m=1.5,
        wind_ms2=0.0,
    )
    assert judge(_result(), rehearsed, {}) == ("pass", [])
    verdict, why = judge(
        _result(
            drones=[{"drone": 7, "max_dev_m": 2.5, "max_dev_at_s": 12.0}],
            max_deviation_m=2.5,
            min_separation_m=1.2,
            min_separation_at={"drones": [3, 9], "t_s": 40.5},
            arrivals=[{"segment": "a->b", "drones_not_arrived_tracked": [4]}],
            unfinished=[5],
        ),
        rehearsed,
        {"not_started": [{"drone": 6, "reason": "x"}]},
    )
    assert verdict == "fail"
    text = " | ".join(why)
    assert "deviation 2.50 m > 2 m (drone 7 at t = 12.0 s)" in text
    assert "separation 1.20 m < 1.5 m (drones 3 and 9 at t = 40.5 s)" in text
    assert "a->b: 1 drone(s) never within 1 m" in text
    assert "did not land and disarm: [5]" in text
    assert "never started" in text


def test_closest_approach_between_samples_is_found():
    """Two drones pass 0.6 m apart at t = 5 s, between telemetry samples 2 s apart."""
    plan = _plan()
    t = np.arange(0.0, 20.01, 2.0)
    x = np.clip(t - 5.0, -5.0, 5.0)  # 1 m/s east, passing x = 0 at t = 5
    a = np.stack([x, np.zeros_like(t), np.full_like(t, 10.0)], axis=1)
    b = np.stack([-x, np.full_like(t, 0.6), np.full_like(t, 10.0)], axis=1)
    far = np.stack([np.zeros_like(t), np.full_like(t, 50.0), np.full_like(t, 10.0)], axis=1)
    tracks = [FlownTrack(1, t, a, True), FlownTrack(2, t, b, True), FlownTrack(3, t, far, True)]
    r = compare(plan, tracks, arrival_tolerance_m=1.0, grid_step_s=2.0, gap_s=3.0)
    assert r["min_separation_m"] == pytest.approx(0.6, abs=1e-9)
    assert r["min_separation_at"]["t_s"] == pytest.approx(5.0, abs=1e-9)
    assert sorted(r["min_separation_at"]["drones"]) == [1, 2]
    # on the ground nothing counts: the same crossing at 0.3 m height is not a breach
    low = [FlownTrack(i + 1, t, tr.positions * [1, 1, 0.03], True) for i, tr in enumerate(tracks)]
    assert compare(plan, low, arrival_tolerance_m=1.0, grid_step_s=2.0)["min_separation_m"] is None
