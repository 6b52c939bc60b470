"""Assignment: exact optima (against dense scipy), certificates, structure paths."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

from showgen.assign import Assignment, assign, check_certificate
from showgen.errors import ShowgenError


def dense_optimum(start: np.ndarray, goal: np.ndarray, objective: str) -> float:
    d = cdist(start, goal)
    c = d * d if objective == "squared" else d
    r, k = linear_sum_assignment(c)
    return float(c[r, k].sum())


def launch_grid(rows: int, cols: int, spacing_m: float = 2.0) -> np.ndarray:
    gx, gy = np.meshgrid(np.arange(cols) * spacing_m, np.arange(rows) * spacing_m)
    return np.c_[gx.ravel(), gy.ravel(), np.zeros(rows * cols)]


def vertical_display(n: int, rng: np.random.Generator, y_m: float = 40.0) -> np.ndarray:
    return np.c_[rng.uniform(-30, 60, n), np.full(n, y_m), rng.uniform(90, 130, n)]


def is_permutation(a: np.ndarray) -> bool:
    return bool(np.array_equal(np.sort(a), np.arange(len(a))))


@pytest.mark.parametrize("objective", ["squared", "distance"])
def test_small_random_equals_dense(objective: str) -> None:
    rng = np.random.default_rng(3)
    start, goal = rng.normal(size=(300, 3)) * 20, rng.normal(size=(300, 3)) * 20 + 5
    res = assign(start, goal, objective)
    assert isinstance(res, Assignment)
    assert is_permutation(res.assignment)
    assert res.cost == pytest.approx(dense_optimum(start, goal, objective), rel=1e-12)
    assert res.certificate["checked"] and res.certificate["optimal"]


def test_grid_to_vertical_plane_is_a_sort_and_exact() -> None:
    rng = np.random.default_rng(4)
    start = launch_grid(20, 25)
    goal = vertical_display(500, rng)
    res = assign(start, goal, "squared")
    assert res.method.startswith("sort")
    assert res.cost == pytest.approx(dense_optimum(start, goal, "squared"), rel=1e-12)
    assert res.certificate["optimal"]


@pytest.mark.slow
def test_one_layer_landing_approach_is_a_sort_and_exact() -> None:
    """The landing approach onto one takeoff layer mirrors the takeoff: a vertical display
    to a flat grid shares one axis, so the exact sort solves it, in any input order."""
    rng = np.random.default_rng(9)
    approach = launch_grid(30, 50) + [0.0, 0.0, 5.0]
    display = vertical_display(1500, rng)
    for order in range(2):
        perm = np.random.default_rng(order).permutation(1500) if order else np.arange(1500)
        res = assign(display[perm], approach, "squared")
        assert res.method.startswith("sort") and res.certificate["optimal"], res.method
        assert res.cost == pytest.approx(
            dense_optimum(display[perm], approach, "squared"), rel=1e-12
        )


def test_certificate_catches_a_planted_suboptimal_assignment() -> None:
    rng = np.random.default_rng(5)
    start, goal = rng.uniform(0, 50, (200, 3)), rng.uniform(0, 50, (200, 3))
    res = assign(start, goal, "squared")
    u, v = res.certificate["u"], res.certificate["v"]
    bad = res.assignment.copy()
    bad[[0, 1]] = bad[[1, 0]]
    planted = check_certificate(start, goal, bad, u, v, "squared")
    assert not planted["optimal"] and planted["gap_bound"] > 0
    # duals nudged up on one start: some pair now violates u_i + v_j <= c_ij
    u2 = u.copy()
    u2[7] += 1.0
    assert not check_certificate(start, goal, res.assignment, u2, v, "squared")["optimal"]


def test_bottleneck_not_longer_than_squared() -> None:
    rng = np.random.default_rng(6)
    start, goal = launch_grid(12, 12), rng.uniform(-20, 40, (144, 3)) + [0, 0, 50]
    sq = assign(start, goal, "squared")
    bn = assign(start, goal, "bottleneck")
    assert bn.longest_m <= sq.longest_m + 1e-9
    assert bn.certificate["bottleneck"]["proven"]
    assert bn.sum_squared_m2 >= sq.sum_squared_m2 - 1e-6


def test_bad_input_is_a_clear_error() -> None:
    with pytest.raises(ShowgenError, match="as many goals"):
        assign(np.zeros((3, 3)), np.zeros((4, 3)))
    with pytest.raises(ShowgenError, match="objective"):
        assign(np.zeros((3, 3)), np.zeros((3, 3)), "fastest")
    with pytest.raises(ShowgenError, match="finite"):
        assign(np.full((2, 3), np.nan), np.zeros((2, 3)))


def jittered_grid_plane(n: int, rng: np.random.Generator) -> np.ndarray:
    side = int(np.ceil(np.sqrt(n)))
    gx, gz = np.meshgrid(np.arange(side, dtype=float), np.arange(side, dtype=float))
    pts = np.c_[gx.ravel(), np.zeros(side * side), gz.ravel() + 60.0][:n]
    return pts + rng.uniform(-0.3, 0.3, (n, 3)) * [1, 0, 1]


def disk_in_plane(n: int, rng: np.random.Generator) -> np.ndarray:
    r = np.sqrt(rng.random(n)) * np.sqrt(n) / 2
    th = rng.random(n) * 2 * np.pi
    return np.c_[r * np.cos(th) + 10, np.zeros(n), 80 + r * np.sin(th)]


@pytest.mark.parametrize(
    "case", ["plane_to_disk_odd", "random_3d", "grid_to_same_grid", "integer_grids", "lines"]
)
def test_multiscale_equals_dense(case: str) -> None:
    rng = np.random.default_rng(11)
    if case == "plane_to_disk_odd":  # 2-D shared coordinates, odd N (a triplet group)
        start, goal = jittered_grid_plane(1501, rng), disk_in_plane(1501, rng)
    elif case == "random_3d":
        start, goal = rng.uniform(0, 100, (1200, 3)), rng.normal(50, 30, (1200, 3))
    elif case == "grid_to_same_grid":  # identical sets: cost 0, massive ties
        start = launch_grid(30, 40)
        goal = start[rng.permutation(len(start))] + [0.0, 0.0, 0.0]
    elif case == "integer_grids":  # duplicated costs everywhere
        start = launch_grid(30, 40, 1.0)
        goal = launch_grid(40, 30, 1.0) + [3.0, -2.0, 10.0]
        goal[:, 2] += (np.arange(len(goal)) % 3) * 1.0
    else:  # collinear: both sets on lines (shared axis = 1-D, the sort path)
        t = np.sort(rng.random(1000))
        start = np.c_[t * 100, t * 50, np.zeros(1000)]
        goal = np.c_[rng.random(1000) * 80, np.zeros(1000), np.full(1000, 100.0)]
    res = assign(start, goal, "squared")
    assert is_permutation(res.assignment)
    assert res.certificate["optimal"], res.certificate
    ref = dense_optimum(start, goal, "squared")
    assert res.cost == pytest.approx(ref, rel=1e-10, abs=1e-8)
    if case in ("plane_to_disk_odd", "random_3d", "integer_grids"):
        assert res.method.startswith("multiscale")


def hex_disk(n: int, spacing_m: float, z_m: float) -> np.ndarray:
    """The n points of a hex lattice nearest its centre, horizontal at z_m."""
    side = int(np.ceil(np.sqrt(3.0 * n))) + 4
    a, b = np.meshgrid(np.arange(-side, side + 1), np.arange(-side, side + 1))
    pts = np.c_[((a + 0.5 * (b % 2)) * spacing_m).ravel(), (b * spacing_m * 0.75**0.5).ravel()]
    pts = pts[np.argsort(np.hypot(pts[:, 0], pts[:, 1]), kind="stable")[:n]]
    return np.c_[pts + [40.0, 60.0], np.full(n, z_m)]


@pytest.mark.parametrize("case", ["random", "lattices", "sparse"])
def test_shortest_path_phases_equal_dense(case: str) -> None:
    """The phases alone: an optimum of the graph (dense scipy's cost) and duals feasible on
    every edge, tight on it — on random points, on two lattices (ties everywhere) and on
    a sparse graph that holds a perfect matching."""
    from showgen.assign.phases import shortest_path_phases

    rng = np.random.default_rng(21)
    n = 240
    if case == "lattices":
        p, q = launch_grid(12, 20)[:, :2], hex_disk(n, 2.0, 0.0)[:, :2]
    else:
        p, q = rng.normal(size=(n, 2)), rng.normal(size=(n, 2)) + 0.3
    c = cdist(p, q, "sqeuclidean")
    c /= c.max()
    if case == "sparse":  # 8 random edges a row and a hidden perfect matching
        keep = np.zeros_like(c, dtype=bool)
        keep[np.arange(n)[:, None], rng.integers(0, n, (n, 8))] = True
        keep[np.arange(n), rng.permutation(n)] = True
        c = np.where(keep, c, np.inf)
    u = c.min(axis=1)  # feasible duals: u the row minima, v = 0
    rows, cols = np.nonzero(np.isfinite(c))
    reduced = c[rows, cols] - u[rows]
    indptr = np.searchsorted(rows, np.arange(n + 1))
    x, du, dv, _, phases = shortest_path_phases(indptr, cols, reduced, n, min_share=0.0)
    assert is_permutation(x) and 0 < phases < n
    r, k = linear_sum_assignment(c)
    assert c[np.arange(n), x].sum() == pytest.approx(c[r, k].sum(), rel=1e-12)
    slack = reduced - du[rows] - dv[cols]
    assert slack.min() > -1e-14
    assert np.abs(slack[cols == x[rows]]).max() < 1e-14
    if case == "lattices":  # crowded free rows: the phases stop, for the caller to finish
        x, *_, phases = shortest_path_phases(indptr, cols, reduced, 60)
        assert (x < 0).sum() > 100 and phases < 5


@pytest.mark.parametrize("max_phases", [60, 2])
def test_multiscale_by_phases_equals_dense(
    max_phases: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every level by the phases (``PHASES_MIN_N`` lowered), or by lapmod from their duals
    when they run out: square launch grid -> hex disk (both 2 m, horizontal), certified,
    dense scipy's cost."""
    from showgen.assign import multiscale

    monkeypatch.setattr(multiscale, "PHASES_MIN_N", 1)
    monkeypatch.setattr(multiscale, "MAX_PHASES", max_phases)
    start, goal = launch_grid(30, 40), hex_disk(1200, 2.0, 100.0)
    res = assign(start, goal, "squared")
    assert res.method.startswith("multiscale sparse shortest-path phases"), res.method
    assert res.certificate["optimal"], res.certificate
    assert res.cost == pytest.approx(dense_optimum(start, goal, "squared"), rel=1e-10)
    solvers = {lv.get("solver") for lv in res.certificate["levels"] if "edges" in lv}
    assert solvers == {"phases" if max_phases == 60 else "phases, then lapmod"}, solvers


@pytest.mark.parametrize("k", [4, 2])
def test_certificate_first_then_pricing_stays_exact(
    k: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Too few candidates: the first certificate fails, the KD-tree pricing brings the
    violated pairs in (up to its rounds; then ``add_starts``), the last one holds."""
    from showgen.assign import multiscale

    monkeypatch.setattr(multiscale, "K_CANDIDATES", k)
    monkeypatch.setattr(multiscale, "TOP_COL", False)
    rng = np.random.default_rng(11)
    start, goal = jittered_grid_plane(1501, rng), disk_in_plane(1501, rng)
    res = assign(start, goal, "squared")
    cert = res.certificate
    assert cert["optimal"] and cert["kd_pricing_rounds"] > 0 and cert["full_checks"] >= 2
    assert res.cost == pytest.approx(dense_optimum(start, goal, "squared"), rel=1e-10)


def layered_grid(side: int, layers: int = 2) -> np.ndarray:
    """A launch grid at takeoff height, grid neighbours on different layers (2 m apart)."""
    g = launch_grid(side, side)
    r, c = np.divmod(np.arange(side * side), side)
    g[:, 2] = 5.0 + 2.0 * ((r + c) % layers)
    return g


def coinciding_case(case: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    if case == "takeoff_layers":
        return layered_grid(40), disk_in_plane(1600, rng)
    if case == "landing_layers":
        return jittered_grid_plane(1600, rng), layered_grid(40)
    if case == "landing_lattice":  # a display lattice aligned with the launch columns: ties
        side = 40
        gx, gz = np.meshgrid(np.arange(2 * side) * 1.6, np.arange(side // 2) * 1.6)
        display = np.c_[gx.ravel(), np.full(gx.size, 60.0), gz.ravel() + 20.0]
        return display, layered_grid(side)
    start = layered_grid(39, 3)[:1501]
    goal = np.c_[rng.uniform(0, 80, 1501), np.zeros(1501), rng.uniform(40, 90, 1501)]
    return start, goal


COINCIDING = ["takeoff_layers", "landing_layers", "landing_lattice", "three_layers_odd"]


@pytest.mark.slow
@pytest.mark.parametrize("order", [0, 1, 2])
@pytest.mark.parametrize("case", COINCIDING)
def test_coinciding_points_equal_dense(case: str, order: int) -> None:
    """Seen from a vertical display plane, a launch column's drones on one takeoff layer
    coincide: groups of identical starts (or goals, for the landing), solved as a grouped
    transportation problem; exact against dense scipy in any input order."""
    start, goal = coinciding_case(case, np.random.default_rng(12))
    if order:
        rng = np.random.default_rng(order)
        start, goal = start[rng.permutation(len(start))], goal[rng.permutation(len(goal))]
    res = assign(start, goal, "squared")
    assert is_permutation(res.assignment)
    assert res.method.startswith("grouped transportation"), res.method
    assert res.certificate["optimal"], res.certificate
    landing = case.startswith("landing")
    assert ("coinciding goals" in res.method) == landing, res.method
    ref = dense_optimum(start, goal, "squared")
    assert res.cost == pytest.approx(ref, rel=1e-10, abs=1e-8)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["takeoff_layers", "landing_layers"])
def test_coinciding_points_by_the_sparse_solver_equal_dense(
    case: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The multiscale solver's grouped candidates (used where the grouped transportation
    problem would not fit) stay exact on the same instances."""
    from showgen.assign import api

    monkeypatch.setattr(api, "transport_usable", lambda groups, n: False)
    start, goal = coinciding_case(case, np.random.default_rng(12))
    res = assign(start, goal, "squared")
    assert res.method.startswith("multiscale") and res.certificate["optimal"], res.method
    assert ("goals to starts" in res.method) == (case == "landing_layers")
    ref = dense_optimum(start, goal, "squared")
    assert res.cost == pytest.approx(ref, rel=1e-10, abs=1e-8)


def test_grouped_transportation_equals_dense_with_ties() -> None:
    """The G x N transportation solver alone: integer lattices (ties everywhere), uneven
    supplies, a group holding one point; duals feasible for every pair, tight on the answer."""
    from showgen.assign.multiscale import point_groups
    from showgen.assign.transport import solve_grouped

    rng = np.random.default_rng(31)
    sites = np.c_[np.arange(30.0) % 10, np.arange(30.0) // 10 * 3.0]
    counts = rng.integers(1, 80, 30)
    p = np.repeat(sites, counts, axis=0)
    n = len(p)
    q = np.c_[rng.integers(0, 12, n), rng.integers(-2, 9, n)].astype(float)
    p = p[rng.permutation(n)]
    groups = point_groups(p)
    x, u, v, facts = solve_grouped(groups, q)
    assert is_permutation(x) and facts["groups"] == 30
    c = cdist(p, q, "sqeuclidean")
    assert (u[:, None] + v[None, :] <= c + 1e-9).all()
    assert np.allclose(u + v[x], c[np.arange(n), x], atol=1e-9)
    r, k = linear_sum_assignment(c)
    assert c[np.arange(n), x].sum() == pytest.approx(c[r, k].sum(), rel=1e-12, abs=1e-9)


def test_point_groups_collect_coinciding_points_and_give_up_when_too_big() -> None:
    from showgen.assign.multiscale import point_groups

    x = np.repeat(np.arange(50, dtype=float)[:, None], 3, axis=1)
    x = np.vstack([np.repeat(x, 4, axis=0), [[100.0, 0.0, 0.0]]])  # 50 groups of 4, 1 alone
    groups = point_groups(x)
    assert sorted(groups.counts.tolist()) == [1] + [4] * 50
    assert (groups.points[groups.of] == x).all()
    one_big = np.vstack([np.zeros((900, 2)), np.arange(100.0)[:, None] * [1.0, 1.0] + 1])
    assert len(point_groups(one_big).counts) == 101  # ranking 4,500 goals for 1 group: fine
    # one group of 1,000 and 100 pairs: 101 groups x 5,007 ranked > 200 x 1,200: each alone
    pairs = np.repeat(np.arange(1.0, 101.0)[:, None] * [1.0, 0.0], 2, axis=0)
    alone = point_groups(np.vstack([np.zeros((1000, 2)), pairs]))
    assert len(alone.counts) == 1200 and (alone.counts == 1).all()


def dense_bottleneck_reference(start: np.ndarray, goal: np.ndarray) -> tuple[float, float]:
    """Longest flight by bisection over all pair lengths, then min sum d^2 within it."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_bipartite_matching

    d = cdist(start, goal)
    values = np.unique(d)
    lo, hi = 0, len(values) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        m = maximum_bipartite_matching(csr_matrix(d <= values[mid]), perm_type="column")
        if (m >= 0).all():
            hi = mid
        else:
            lo = mid + 1
    t = values[lo]
    c = np.where(d <= t, d * d, np.inf)
    r, k = linear_sum_assignment(c)
    return float(t), float(c[r, k].sum())


def test_distance_multiscale_equals_dense() -> None:
    rng = np.random.default_rng(21)
    start, goal = jittered_grid_plane(1100, rng), disk_in_plane(1100, rng)
    res = assign(start, goal, "distance")
    assert res.method.startswith("multiscale")
    assert res.certificate["optimal"]
    assert res.cost == pytest.approx(dense_optimum(start, goal, "distance"), rel=1e-10)


@pytest.mark.parametrize("case", ["grid_to_vertical", "plane_to_disk"])
def test_sparse_bottleneck_equals_dense(case: str) -> None:
    rng = np.random.default_rng(22)
    n = 900  # above the dense size: the sparse threshold search and restricted solve run
    if case == "grid_to_vertical":
        start, goal = launch_grid(30, 30), vertical_display(n, rng)
    else:
        start, goal = jittered_grid_plane(n, rng), disk_in_plane(n, rng)
    res = assign(start, goal, "bottleneck")
    t_ref, sq_ref = dense_bottleneck_reference(start, goal)
    proof = res.certificate["bottleneck"]
    assert proof["exact"] and proof["proven"] and res.exact
    assert res.longest_m == pytest.approx(t_ref, rel=1e-12)
    assert res.sum_squared_m2 == pytest.approx(sq_ref, rel=1e-9)
    assert res.certificate["optimal"]
    sq = assign(start, goal, "squared")
    assert res.longest_m <= sq.longest_m + 1e-9


def test_nearly_flat_sets_stay_exact() -> None:
    """A launch grid with 0.1 mm of height noise: no exact 1-D structure, still exact."""
    rng = np.random.default_rng(23)
    start = launch_grid(30, 30) + np.c_[np.zeros((900, 2)), rng.normal(0, 1e-4, 900)]
    goal = vertical_display(900, rng)
    res = assign(start, goal, "squared")
    assert res.certificate["optimal"]
    assert res.cost == pytest.approx(dense_optimum(start, goal, "squared"), rel=1e-10)


def test_max_matching_matches_scipy() -> None:
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import maximum_bipartite_matching

    from showgen.assign.bottleneck import max_matching

    rng = np.random.default_rng(24)
    for n in (1, 5, 40, 200):
        for density in (0.02, 0.1, 0.5):
            mask = rng.random((n, n)) < density
            r, c = np.nonzero(mask)
            m = max_matching(n, r, c)
            ref = maximum_bipartite_matching(csr_matrix(mask), perm_type="column")
            assert (m >= 0).sum() == (ref >= 0).sum()
            hit = m >= 0
            assert mask[np.nonzero(hit)[0], m[hit]].all()  # only real pairs
            assert len(set(m[hit])) == hit.sum()  # each goal once


try:
    from hypothesis import given, settings
    from hypothesis import strategies as st
except ImportError:  # pragma: no cover
    given = None

if given is not None:

    @settings(max_examples=40, deadline=None)
    @given(
        n=st.integers(1, 25),
        seed=st.integers(0, 2**31 - 1),
        objective=st.sampled_from(["squared", "distance", "bottleneck"]),
        integer=st.booleans(),
    )
    def test_small_instances_match_dense(n: int, seed: int, objective: str, integer: bool) -> None:
        rng = np.random.default_rng(seed)
        if integer:  # small integer grids: duplicated points and costs
            start = rng.integers(0, 3, (n, 3)).astype(float)
            goal = rng.integers(0, 3, (n, 3)).astype(float)
        else:
            start, goal = rng.normal(size=(n, 3)) * 10, rng.normal(size=(n, 3)) * 10
        res = assign(start, goal, objective)
        assert is_permutation(res.assignment)
        assert res.certificate["optimal"]
        if objective == "bottleneck":
            t_ref, sq_ref = dense_bottleneck_reference(start, goal)
            assert res.longest_m == pytest.approx(t_ref, rel=1e-12, abs=1e-12)
            assert res.sum_squared_m2 == pytest.approx(sq_ref, rel=1e-9, abs=1e-9)
        else:
            assert res.cost == pytest.approx(
                dense_optimum(start, goal, objective), rel=1e-9, abs=1e-9
            )


def test_certificate_summary_drops_the_arrays() -> None:
    rng = np.random.default_rng(25)
    res = assign(rng.random((800, 3)), rng.random((800, 3)))
    summary = res.certificate_summary()
    assert "u" not in summary and "v" not in summary and summary["optimal"]
    assert len(res.certificate["u"]) == 800 and summary["max_violation"] <= summary["tolerance"]
