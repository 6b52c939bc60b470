"""The improved APF: the KD-tree step against the O(N^2) transcription, the paper's forces
by hand, convergence, separation, the fixed schedule against the paper's, failures reported."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from showgen.config import Apf
from showgen.errors import ShowgenError
from showgen.plan import (
    apf_force_parts_reference,
    apf_forces,
    apf_forces_reference,
    apf_step,
    apf_step_reference,
    plan_apf,
    straight_paths,
    thin_shared,
)


def paper_apf(**changes: object) -> Apf:
    """The paper's values (k_a 3, d*_goal 6 l, k_r 10, n 2, l 0.5, decay 0.99), R 3 m."""
    base = Apf(
        k_attract=3.0,
        d_goal_star_m=3.0,
        k_repulse=10.0,
        n=2.0,
        radius_m=3.0,
        step_m=0.5,
        decay=0.99,
        min_step_m=0.05,
        perturbation_m=0.1,
        converge_m=0.05,
        max_iterations=None,
        seed=0,
    )
    return dataclasses.replace(base, **changes)


def min_separation_along(paths: np.ndarray) -> float:
    """Exact closest approach of any two drones on (N, M, 3) paths, linear between indices
    (the relative motion of a pair is linear on each stretch)."""
    n = len(paths)
    i, j = np.triu_indices(n, 1)
    r = paths[i] - paths[j]  # (P, M, 3)
    r0, dr = r[:, :-1], np.diff(r, axis=1)
    dd = np.einsum("pmk,pmk->pm", dr, dr)
    s = np.clip(-np.einsum("pmk,pmk->pm", r0, dr) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    closest = np.linalg.norm(r0 + s[..., None] * dr, axis=2)
    return float(min(closest.min(), np.linalg.norm(r[:, -1], axis=1).min()))


def crossing_case() -> tuple[np.ndarray, np.ndarray]:
    """Four drones swapping through the centre: straight lines all meet at one point."""
    start = np.array([[-20, 0, 50], [20, 0, 50], [0, -20, 50], [0, 20, 50.0]])
    return start, start[[1, 0, 3, 2]]


# ---------------------------------------------------------------- forces and one step


def test_kdtree_step_equals_the_quadratic_reference() -> None:
    rng = np.random.default_rng(7)
    q = rng.uniform(0.0, 12.0, (40, 3))  # dense: many pairs inside R = 3 m
    goals = rng.uniform(-30.0, 30.0, (40, 3))
    goals[:3] = q[:3]  # some drones on their goal
    goals[3] = q[3] + (0.5, 0.0, 0.0)  # one inside d*_goal
    apf = paper_apf()
    f = apf_forces(q, goals, apf)
    f_ref = apf_forces_reference(q, goals, apf)
    assert np.abs(f).max() > 100.0  # repulsion really acts in this case
    np.testing.assert_allclose(f, f_ref, rtol=1e-10, atol=1e-9)

    steps = rng.uniform(0.1, 0.6, 40)
    stuck = np.zeros(40, dtype=bool)
    stuck[[5, 9, 20]] = True
    new = apf_step(q, goals, steps, apf, np.random.default_rng(3), stuck=stuck)
    new_ref = apf_step_reference(q, goals, steps, apf, np.random.default_rng(3), stuck=stuck)
    np.testing.assert_allclose(new, new_ref, rtol=0, atol=1e-12)
    moved = np.linalg.norm(new - q, axis=1)
    # Un-kicked drones move exactly min(l, d); kicked ones by at most l + perturbation.
    d = np.linalg.norm(goals - q, axis=1)
    plain = ~stuck
    np.testing.assert_allclose(moved[plain], np.minimum(steps, d)[plain], atol=1e-12)
    assert np.all(moved[stuck] <= steps[stuck] + apf.perturbation_m + 1e-12)
    assert np.all(moved[:3] == 0.0)  # at the goal: no force, no move


def test_the_papers_equations_on_a_hand_made_case() -> None:
    apf = paper_apf()
    # Drone 0 flies to a goal 10 m east (beyond d*_goal = 3 m); drones 1 and 2 hover on their
    # goals 2 m north and south of it (rho = 2 < R = 3).
    q = np.array([[0.0, 0.0, 10.0], [0.0, 2.0, 10.0], [0.0, -2.0, 10.0]])
    goals = np.array([[10.0, 0.0, 10.0], [0.0, 2.0, 10.0], [0.0, -2.0, 10.0]])
    f_att, f_rep1, f_rep2 = apf_force_parts_reference(q, goals, apf)
    # Attraction capped: k_a d*_goal = 3 * 3 = 9 toward the goal.
    np.testing.assert_allclose(f_att[0], [9.0, 0.0, 0.0])
    # Away from each neighbour: k_r (1/2 - 1/3) (1/2^2) 10^2 = 10 * (1/6) * (1/4) * 100.
    away = 10.0 * (1.0 / 6.0) * 0.25 * 100.0
    assert away == pytest.approx(41.6666666, rel=1e-6)
    # The two neighbours cancel north-south; toward the goal: 2 * (n/2) k_r (1/6)^2 d^(n-1).
    toward = 2 * 1.0 * 10.0 * (1.0 / 36.0) * 10.0
    np.testing.assert_allclose(f_rep1[0], [0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(f_rep2[0], [toward, 0.0, 0.0])
    # Drones on their goal feel nothing (d^n scaling): the goal stays reachable.
    np.testing.assert_allclose(f_att[1:] + f_rep1[1:] + f_rep2[1:], 0.0, atol=1e-12)

    # Only the northern neighbour: the away component shows, along -y.
    q2, g2 = q[:2], goals[:2]
    f = apf_forces(q2, g2, apf)
    np.testing.assert_allclose(f[0], [9.0 + toward / 2, -away, 0.0])
    np.testing.assert_allclose(f, apf_forces_reference(q2, g2, apf))
    new = apf_step(q2, g2, 0.5, apf, np.random.default_rng(0))
    direction = np.array([9.0 + toward / 2, -away, 0.0])
    np.testing.assert_allclose(new[0], q2[0] + 0.5 * direction / np.linalg.norm(direction))
    np.testing.assert_allclose(new[1], q2[1])

    # Inside d*_goal the attraction is linear: k_a * d.
    f_near = apf_forces(np.zeros((1, 3)), np.array([[2.0, 0.0, 0.0]]), apf)
    np.testing.assert_allclose(f_near[0], [6.0, 0.0, 0.0])


def test_a_step_never_overshoots_the_goal() -> None:
    apf = paper_apf()
    q = np.array([[0.0, 0.0, 0.0]])
    g = np.array([[0.2, 0.0, 0.0]])
    new = apf_step(q, g, 0.5, apf, np.random.default_rng(0))
    np.testing.assert_allclose(new, g)


def test_cancelled_force_gets_a_seeded_kick() -> None:
    # Drone 0's attraction is cancelled exactly by the repulsion of a drone right ahead on
    # the line to its goal: |F| ~ 0, a local minimum.
    apf = paper_apf(d_goal_star_m=100.0, n=0.0, k_repulse=1.0)
    # n = 0: F_rep1 = k_r (1/rho - 1/R)/rho^2, F_rep2 = 0. Attraction k_a d, d = 1 m -> 3.
    # Put the neighbour behind... solve (1/rho - 1/3)/rho^2 = 3 for rho by bisection.
    lo, hi = 0.1, 3.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if (1 / mid - 1 / 3) / mid**2 > 3.0:
            lo = mid
        else:
            hi = mid
    rho = 0.5 * (lo + hi)
    q = np.array([[0.0, 0.0, 0.0], [rho, 0.0, 0.0]])
    goals = np.array([[1.0, 0.0, 0.0], [rho, 0.0, 0.0]])
    f = apf_forces(q, goals, apf)
    assert np.linalg.norm(f[0]) < 1e-9
    a = apf_step(q, goals, 0.5, apf, np.random.default_rng(11))
    b = apf_step(q, goals, 0.5, apf, np.random.default_rng(11))
    c = apf_step(q, goals, 0.5, apf, np.random.default_rng(12))
    assert np.linalg.norm(a[0] - q[0]) == pytest.approx(apf.perturbation_m)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


# ---------------------------------------------------------------- planning


def test_crossing_converges_and_keeps_drones_apart_better_than_no_repulsion() -> None:
    # The paper's step alone (no limiter): the repulsion is what keeps them apart.
    start, goal = crossing_case()
    with_rep = plan_apf(start, goal, paper_apf(keep_apart_m=0.0), min_separation_m=1.5)
    without = plan_apf(
        start, goal, paper_apf(k_repulse=0.0, keep_apart_m=0.0), min_separation_m=1.5
    )
    for r in (with_rep, without):
        assert r.converged.all()
        np.testing.assert_array_equal(r.paths[:, -1], goal)  # on the slot, exactly
        np.testing.assert_array_equal(r.paths[:, 0], start)
        assert r.paths.shape[1] == r.iterations + 1
        assert r.keep[0] == 0 and r.keep[-1] == r.iterations
        thin = r.thinned
        assert thin.shape == (4, len(r.keep), 3) and len(r.keep) <= r.iterations + 1
    sep_with = min_separation_along(with_rep.paths)
    sep_without = min_separation_along(without.paths)
    assert sep_without < 0.5  # straight through the centre
    assert sep_with > 1.5
    assert with_rep.details["min_separation_at_iterations_m"] == pytest.approx(sep_with, abs=0.2)
    assert with_rep.details["iterations_below_min_separation"] == 0
    assert without.details["iterations_below_min_separation"] > 0
    # Every step is at most l (+ the arrival snap, + a kick) long: timing can rely on it.
    step = np.linalg.norm(np.diff(with_rep.paths, axis=1), axis=2)
    apf = paper_apf()
    assert np.all(step <= apf.step_m + apf.perturbation_m + apf.converge_m + 1e-12)
    assert with_rep.details["keep_apart_m"] == 0.0 and with_rep.details["steps_held_back"] == 0
    # The thinned path stays within its tolerance of every iteration, same instant.
    tol = with_rep.details["thinning_tolerance_m"]
    assert tol == pytest.approx(0.05 * 1.5)
    m = np.arange(with_rep.iterations + 1)
    for d in range(4):
        back = np.stack([np.interp(m, with_rep.keep, with_rep.thinned[d, :, k]) for k in range(3)])
        assert np.linalg.norm(back.T - with_rep.paths[d], axis=1).max() <= tol + 1e-9


def test_the_step_limiter_keeps_pairs_apart_even_without_repulsion() -> None:
    # Pure attraction through one point: only the limiter separates them, and it must,
    # at every iteration (less at most the arrival snap) and in between (linear motion).
    start, goal = crossing_case()
    apf = paper_apf(k_repulse=0.0)
    r = plan_apf(start, goal, apf, min_separation_m=1.5)
    assert r.details["keep_apart_m"] == pytest.approx(1.8)
    assert r.details["steps_held_back"] > 0
    assert r.converged.all()  # kicks break the symmetric stand-off
    d = np.linalg.norm(r.paths[:, None] - r.paths[None, :], axis=3)
    d[np.arange(4), np.arange(4)] = np.inf
    assert d.min() >= 1.8 - apf.converge_m
    assert min_separation_along(r.paths) >= 1.5


def test_keep_apart_on_a_random_crowd() -> None:
    rng = np.random.default_rng(4)
    q = rng.uniform(0.0, 10.0, (60, 3))
    q = q[np.linalg.norm(q[:, None] - q[None], axis=2).__add__(np.eye(60) * 9).min(axis=1) > 1.0]
    delta = rng.normal(0.0, 0.6, q.shape)
    frozen = np.zeros(len(q), dtype=bool)
    frozen[::5] = True
    delta[frozen] = 0.0
    from showgen.plan import keep_apart, neighbour_pairs

    i, j, rho = neighbour_pairs(q, 1.2 + 2 * 3.0)
    before = np.linalg.norm(q[:, None] - q[None], axis=2)
    off = ~np.eye(len(q), dtype=bool)
    free = ~frozen
    moved = {}
    for passes in (0, 8):
        out = keep_apart(q, delta, 1.2, i, j, rho, frozen, slide_passes=passes)
        after_q = q + out
        after = np.linalg.norm(after_q[:, None] - after_q[None], axis=2)
        # Nobody ends closer than 1.2 m unless it started closer, and then no closer.
        assert np.all(after[off] >= np.minimum(before[off], 1.2) - 1e-8)
        assert np.all(out[frozen] == 0.0)
        assert np.all(np.linalg.norm(out, axis=1) <= np.linalg.norm(delta, axis=1) + 1e-12)
        moved[passes] = float(np.linalg.norm(out[free], axis=1).sum())
        if passes == 0:  # plain shortening: directions kept, some steps cut, some not
            scale = np.linalg.norm(out[free], axis=1) / np.linalg.norm(delta[free], axis=1)
            assert np.all(scale <= 1.0 + 1e-12) and (scale < 1.0).any() and (scale == 1.0).any()
            cos = np.einsum("pk,pk->p", out[free], delta[free]) / (
                np.linalg.norm(out[free], axis=1) * np.linalg.norm(delta[free], axis=1) + 1e-300
            )
            assert np.all((cos > 1.0 - 1e-9) | (np.linalg.norm(out[free], axis=1) == 0.0))
    # Sliding keeps more of the motion than stopping does.
    assert moved[8] > moved[0]


def lattice_reshuffle() -> tuple[np.ndarray, np.ndarray]:
    """An 8 x 8 display (2.13 m) turned 0.3 rad and moved 15 m in its own vertical plane,
    assigned by squared distance: latecomers must enter between parked slots."""
    r, c = np.divmod(np.arange(64), 8)
    a = np.c_[c * 2.13, np.zeros(64), 20 + r * 2.13]
    ca, sa = np.cos(0.3), np.sin(0.3)
    rot = np.array([[ca, 0, -sa], [0, 1, 0], [sa, 0, ca]])
    b = (a - a.mean(0)) @ rot.T + a.mean(0) + [15.0, 0.0, 0.0]
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial.distance import cdist

    _, cols = linear_sum_assignment(cdist(a, b, "sqeuclidean"))
    return a, b[cols]


def test_limiter_and_detours_keep_separation_where_the_papers_step_breaks_it() -> None:
    start, goal = lattice_reshuffle()
    paper = plan_apf(start, goal, paper_apf(keep_apart_m=0.0), min_separation_m=1.5)
    fixed = plan_apf(start, goal, paper_apf(), min_separation_m=1.5)
    assert min_separation_along(paper.paths) < 1.4  # the paper's step squeezes through
    assert fixed.converged.all()
    np.testing.assert_array_equal(fixed.paths[:, -1], goal)
    assert fixed.details["detours"] > 0  # blocked drones went round, off the plane
    assert fixed.details["detour_normal"] == [0.0, 1.0, 0.0]
    assert np.abs(fixed.paths[:, :, 1]).max() > 1.0
    assert min_separation_along(fixed.paths) >= 1.8 - paper_apf().converge_m
    apf = paper_apf()
    step = np.linalg.norm(np.diff(fixed.paths, axis=1), axis=2)
    assert step.max() <= apf.step_m + apf.perturbation_m + apf.converge_m + 1e-12


def test_plan_is_deterministic_with_its_seed() -> None:
    start, goal = crossing_case()
    a = plan_apf(start, goal, paper_apf(seed=5), min_separation_m=1.5)
    b = plan_apf(start, goal, paper_apf(seed=5), min_separation_m=1.5)
    np.testing.assert_array_equal(a.paths, b.paths)
    assert a.details["perturbations"] == b.details["perturbations"]


def far_case() -> tuple[np.ndarray, np.ndarray]:
    start = np.array([[0.0, 0.0, 0.0], [3.5, 0.0, 0.0], [7.0, 0.0, 0.0]])
    goal = start + np.array([[0.0, 200.0, 40.0], [0.0, 260.0, 80.0], [0.0, 300.0, 120.0]])
    return start, goal


def test_fixed_schedule_reaches_far_goals_the_papers_schedule_cannot() -> None:
    start, goal = far_case()
    dist = np.linalg.norm(goal - start, axis=1)
    assert dist.min() > 200.0
    fixed = plan_apf(start, goal, paper_apf(), min_separation_m=1.5)
    paper = plan_apf(start, goal, paper_apf(schedule="paper"), min_separation_m=1.5)
    assert fixed.converged.all()
    np.testing.assert_array_equal(fixed.paths[:, -1], goal)
    assert fixed.schedule.startswith("fixed") and fixed.details["schedule"] == "fixed"
    # The paper's l = 0.5 * 0.99^k sums to at most 50 m: nobody arrives, nobody is moved.
    assert not paper.converged.any()
    travelled = np.linalg.norm(np.diff(paper.paths, axis=1), axis=2).sum(axis=1)
    assert np.all(travelled <= 50.0 + 1e-6)
    np.testing.assert_allclose(paper.final_distance_m, dist - travelled, atol=1e-6)
    assert paper.details["not_converged_drone_ids"] == [1, 2, 3]
    assert paper.schedule.startswith("paper")
    # The fixed schedule's cap follows from the distance and the step.
    assert fixed.details["iteration_cap"] >= dist.max() / 0.5
    assert fixed.iterations < fixed.details["iteration_cap"]


def test_a_drone_that_does_not_converge_is_reported_not_teleported() -> None:
    start = np.array([[0.0, 0.0, 10.0], [50.0, 0.0, 10.0]])
    goal = np.array([[100.0, 0.0, 10.0], [50.0, 3.0, 10.0]])
    r = plan_apf(start, goal, paper_apf(max_iterations=40), min_separation_m=1.5)
    assert r.converged.tolist() == [False, True]
    assert not r.ok
    assert r.iterations == 40
    np.testing.assert_allclose(r.paths[0, -1], [20.0, 0.0, 10.0], atol=1e-9)  # 40 x 0.5 m
    assert r.final_distance_m[0] == pytest.approx(80.0)
    assert r.details["not_converged_drone_ids"] == [1]
    assert r.details["max_remaining_m"] == pytest.approx(80.0)
    np.testing.assert_array_equal(r.paths[1, -1], goal[1])


def test_thinning_keeps_every_drone_within_tolerance() -> None:
    rng = np.random.default_rng(2)
    t = np.linspace(0.0, 1.0, 400)
    phase = rng.uniform(0.0, 6.0, (6, 1, 3))
    walk = 5.0 * np.sin(6.0 * t[None, :, None] + phase) + rng.normal(0.0, 0.02, (6, 400, 3))
    tol = 0.2
    keep = thin_shared(walk, tol)
    assert keep[0] == 0 and keep[-1] == 399 and len(keep) < 400
    for a, b in zip(keep[:-1], keep[1:], strict=True):
        k = np.arange(a, b + 1)
        w = ((k - a) / (b - a))[None, :, None]
        interp = walk[:, a][:, None] + w * (walk[:, b] - walk[:, a])[:, None]
        assert np.linalg.norm(walk[:, a : b + 1] - interp, axis=2).max() <= tol + 1e-12
    # A uniform straight flight needs only its ends; a stop in the middle is kept.
    line = np.linspace(0.0, 1.0, 50)[None, :, None] * np.array([[[10.0, 0.0, 0.0]]])
    assert thin_shared(line, 0.01).tolist() == [0, 49]
    stop = line.copy()
    stop[:, 25:] = stop[:, 25]
    assert 25 in thin_shared(stop, 0.01).tolist()


def test_straight_paths_and_bad_input() -> None:
    start, goal = crossing_case()
    p = straight_paths(start, goal)
    assert p.shape == (4, 2, 3)
    np.testing.assert_array_equal(p[:, 1], goal)
    with pytest.raises(ShowgenError, match="drones"):
        plan_apf(start, goal[:3], paper_apf(), min_separation_m=1.5)
    bad = start.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ShowgenError, match="NaN"):
        plan_apf(bad, goal, paper_apf(), min_separation_m=1.5)
