"""Wind sensitivity: the replay is the plan without wind, gets worse with more wind, is
bounded by physics, is seeded, and lets the wind win when the controller has no authority."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.distance import pdist

from showgen.config import Show, load_show
from showgen.errors import ShowgenError
from showgen.model import Choreography, Segment, Trajectories
from showgen.wind import replay_wind, summary_text, wind_sensitivity

SHOW_YAML = Path(__file__).resolve().parents[1] / "show.yaml"
SAMPLE_S = 0.5


@pytest.fixture(scope="module")
def base_show() -> Show:
    # every drone its own gusts unless a test says otherwise, whatever show.yaml's default
    show = load_show(SHOW_YAML)
    return dataclasses.replace(show, wind=dataclasses.replace(show.wind, common_fraction=0.0))


def with_wind(show: Show, **wind: float) -> Show:
    return dataclasses.replace(show, wind=dataclasses.replace(show.wind, **wind))


def with_accel(show: Show, a: float) -> Show:
    return dataclasses.replace(show, limits=dataclasses.replace(show.limits, max_accel_ms2=a))


def hand_choreography(parked: bool = False, land: bool = False) -> Choreography:
    """Six drones in a 2 x 3 lattice (2.13 m) at 20 m: hold 20 s, glide 12 m east in 20 s
    (a smooth cosine blend, peak acceleration 0.15 m/s^2), hold 20 s. ``parked`` adds a
    seventh drone that stays on the ground 30 m away; ``land`` adds a 20 s descent to the
    ground and 5 s standing there."""
    r, c = np.divmod(np.arange(6), 3)
    a = np.c_[c * 2.13, r * 2.13, np.full(6, 20.0)]
    if parked:
        a = np.vstack([a, [30.0, 30.0, 0.0]])
    shift = np.array([12.0, 0.0, 0.0])
    end = 85.0 if land else 60.0
    t = np.arange(0.0, end + 1e-9, SAMPLE_S)

    def blend(t0: float, t1: float) -> np.ndarray:
        s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
        return 0.5 - 0.5 * np.cos(np.pi * s)

    pos = a[:, None, :] + blend(20.0, 40.0)[None, :, None] * shift[None, None, :]
    if land:
        pos[:6, :, 2] -= 20.0 * blend(60.0, 80.0)[None, :]
    if parked:
        pos[-1] = a[-1]
    k20, k40, k60 = 40, 80, 120
    segments = [
        Segment("hold one", "hold", 0.0, 20.0, 0, k20),
        Segment("one->two", "transition", 20.0, 40.0, k20, k40),
        Segment("hold two", "hold", 40.0, 60.0, k40, k60),
    ]
    if land:
        segments.append(Segment("landing", "landing", 60.0, 85.0, k60, len(t) - 1))
    n = len(a)
    traj = Trajectories(
        t=t,
        positions=pos,
        colors=np.zeros((n, len(t), 3), dtype=np.uint8),
        segments=tuple(segments),
    )
    return Choreography(
        launch_positions=a * [1, 1, 0],
        landing_positions=a * [1, 1, 0],
        transitions=(),
        trajectories=traj,
    )


def plan_min_at_keyframes(choreo: Choreography) -> float:
    pos = choreo.trajectories.positions
    return min(float(pdist(pos[:, k]).min()) for k in range(pos.shape[1]))


def test_no_wind_replays_the_plan_exactly(base_show: Show) -> None:
    choreo = hand_choreography()
    r = wind_sensitivity(with_wind(base_show, max_force_ms2=0.0), choreo, runs=3)
    plan = plan_min_at_keyframes(choreo)
    assert plan == pytest.approx(2.13)
    assert r["plan_min_separation_m"] == plan
    assert r["min_separation_m"]["per_run"] == [plan] * 3
    assert r["max_deviation_m"]["max"] == 0.0
    assert [a["transition"] for a in r["arrival_error_m"]] == ["one->two"]
    assert r["arrival_error_m"][0]["max_m"] == 0.0
    assert r["runs_below_limit"] == 0
    json.dumps(r)  # JSON-ready


def test_stronger_wind_never_improves_separation(base_show: Show) -> None:
    choreo = hand_choreography()
    plan = plan_min_at_keyframes(choreo)
    worst, dev, arrival = [], [], []
    for force in (0.0, 0.25, 0.5, 1.0, 2.0):
        r = wind_sensitivity(with_wind(base_show, max_force_ms2=force, seed=4), choreo, runs=8)
        worst.append(r["min_separation_m"]["min"])
        dev.append(r["max_deviation_m"]["max"])
        arrival.append(r["arrival_error_m"][0]["mean_m"])
    assert worst[0] == plan
    assert all(b <= a for a, b in zip(worst, worst[1:], strict=False)), worst
    assert worst[-1] < plan - 0.3  # it really bites
    assert all(b > a for a, b in zip(dev, dev[1:], strict=False)), dev
    assert all(b > a for a, b in zip(arrival, arrival[1:], strict=False)), arrival


def test_deviation_is_bounded_by_the_position_loop(base_show: Show) -> None:
    # A critically damped loop has a non-negative impulse response of integral 1/omega^2:
    # |e| <= max_force / omega^2 while the controller has authority to spare.
    choreo = hand_choreography()
    force, omega = 0.8, base_show.wind.track_omega_rad_s
    r = wind_sensitivity(with_wind(base_show, max_force_ms2=force), choreo, runs=10)
    bound = force / omega**2
    assert r["max_deviation_m"]["max"] <= bound * 1.02
    assert r["max_deviation_m"]["max"] >= 0.5 * bound
    # Two drones pushed apart independently: separation within plan -/+ twice the bound.
    assert r["min_separation_m"]["min"] >= r["plan_min_separation_m"] - 2 * bound * 1.02


def test_a_controller_without_authority_loses_to_the_wind(base_show: Show) -> None:
    choreo = hand_choreography()
    show = with_wind(base_show, max_force_ms2=0.8, seed=1)
    ample = wind_sensitivity(show, choreo, runs=6)
    weak = wind_sensitivity(with_accel(show, 0.4), choreo, runs=6)
    bound = 0.8 / show.wind.track_omega_rad_s**2
    assert weak["max_deviation_m"]["max"] > 1.5 * bound
    assert weak["max_deviation_m"]["max"] > ample["max_deviation_m"]["max"]


def test_seeded_and_each_run_its_own_stream(base_show: Show) -> None:
    choreo = hand_choreography()
    show = with_wind(base_show, max_force_ms2=1.0, seed=9)
    a = wind_sensitivity(show, choreo, runs=4)
    b = wind_sensitivity(show, choreo, runs=4)
    assert a == b
    more = wind_sensitivity(show, choreo, runs=6)
    assert more["min_separation_m"]["per_run"][:4] == a["min_separation_m"]["per_run"]
    other = wind_sensitivity(with_wind(show, seed=10), choreo, runs=4)
    assert other["min_separation_m"]["per_run"] != a["min_separation_m"]["per_run"]
    assert len(set(a["min_separation_m"]["per_run"])) == 4  # runs differ from each other


def test_a_shared_wind_moves_drones_together(base_show: Show) -> None:
    choreo = hand_choreography()
    own = wind_sensitivity(with_wind(base_show, max_force_ms2=1.0, seed=2), choreo, runs=6)
    half = wind_sensitivity(
        with_wind(base_show, max_force_ms2=1.0, seed=2, common_fraction=0.5), choreo, runs=6
    )
    same = wind_sensitivity(
        with_wind(base_show, max_force_ms2=1.0, seed=2, common_fraction=1.0), choreo, runs=6
    )
    plan = own["plan_min_separation_m"]
    # One wind for all pushes the formation as a whole: drift without losing separation.
    assert same["max_deviation_m"]["max"] > 0.3
    assert same["min_separation_m"]["min"] == pytest.approx(plan, abs=1e-9)
    assert own["min_separation_m"]["min"] < half["min_separation_m"]["min"] < plan
    assert same["settings"]["common_fraction"] == 1.0


def test_drones_on_the_ground_feel_no_wind(base_show: Show) -> None:
    show = with_wind(base_show, max_force_ms2=1.0)
    rep = replay_wind(show, hand_choreography(parked=True).trajectories, runs=3)
    assert rep.max_deviation_m.shape == (3, 7)
    assert np.all(rep.max_deviation_m[:, 6] == 0.0)  # parked on its pad all show
    assert np.all(rep.max_deviation_m[:, :6] > 0.1)
    assert np.all(np.isnan(rep.touchdown_m))  # nobody lands in this show

    landing = replay_wind(show, hand_choreography(land=True).trajectories, runs=3)
    bound = 1.0 / show.wind.track_omega_rad_s**2
    td = landing.touchdown_m
    assert np.isfinite(td).all()
    assert np.all((td > 0.0) & (td <= bound * 1.02))  # where it touches down, off its pad
    r = wind_sensitivity(show, hand_choreography(land=True), runs=3)
    assert r["touchdown_error_m"]["max_m"] == pytest.approx(float(td.max()))


def test_summary_and_bad_runs(base_show: Show) -> None:
    choreo = hand_choreography()
    r = wind_sensitivity(with_wind(base_show, max_force_ms2=0.5), choreo, runs=2)
    text = summary_text(r)
    assert "2 runs" in text and "min separation" in text and "one->two" in text
    assert f"{r['min_separation_m']['min']:.2f}" in text
    with pytest.raises(ShowgenError, match="runs"):
        wind_sensitivity(base_show, choreo, runs=0)
