"""Exact assignment at scale: multiscale duals, a sparse solve, pricing until certified.

For the squared cost the instance is the normalised one of ``structure.squared_frame``,
c_ij = |p_i - q_j|^2; the distance cost (c = |p - q|) runs the same scheme with
exhaustive chunked searches where the KD-tree trick below needs squares.

1. Coarsen each set by averaging consecutive pairs along its Morton (Z-order) curve and
   solve the half-size problem the same way (dense at ``DENSE_MAX`` or fewer points).
2. Spread its duals down as a c-transform: v_j = min_I c(P_I, q_j) - U_I over the coarse
   starts, then u_i = min_j c_ij - v_j, then v_j = min_i c_ij - u_i (feasible for every
   pair, every start and goal tight). Spreading the matched coarse start's dual instead
   (v_j = c(P_I, q_j) - U_I) is off by the square of the partner's offset, several local
   spacings on random sets: measured 450x the local cost scale, and lapmod 10x slower.
3. Candidates: the lowest reduced costs of each start (``K_CANDIDATES``; ``K_COARSE`` on
   coarse levels) and, at full size, of each goal, found exactly by a KD-tree on points
   lifted by one coordinate, |(p, 0) - (q, sqrt(M - v))|^2 = c(p, q) - v + M
   (``LiftedTree``: one fit and tree per dual, queried as often as needed); plus every
   pair between matched coarse groups, whose block matching is an explicit perfect
   matching inside the graph — checked, since ``lap.lapmod`` hangs or answers with
   non-edges on graphs without one.
4. Solve the reduced costs (>= 0) on that graph: levels of ``PHASES_MIN_N`` points or
   more by shortest-path phases (``phases``: Hopcroft–Karp on the tight edges, then
   multi-source Dijkstra dual moves, an optimum and its duals at once), smaller ones by
   ``lap.lapmod`` with duals by Bellman–Ford (``duals``; capped on coarse levels).
5. Price all pairs with the lifted KD-tree (``price``); starts with a violated pair bring
   their best pairs in; solve again. ``showgen.assign.api`` checks the certificate over all
   N^2 pairs in the original coordinates (first: it prices only when that fails) and
   feeds any violated starts back (``add_starts``).

Each level's facts (size, edges, seconds, "solver" and "phases") go to ``levels``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from lap import lapmod
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from showgen.assign.dense import solve_dense
from showgen.assign.duals import matching_duals
from showgen.assign.phases import shortest_path_phases

DENSE_MAX = 32  # levels at most this size are solved dense
K_CANDIDATES = 12  # lowest reduced costs kept per start and per goal
KD_PRICING_ROUNDS = 5  # lifted KD-tree pricing rounds (re-solves) before a full certificate
COARSE_BF_PASSES = 150  # Bellman–Ford passes on coarse levels (their duals only seed)
# levels of this many points or more are solved by shortest-path phases (``phases``), the
# smaller by lapmod: at 5,000 (square launch grid -> hex disk, both 2 m) lapmod and the
# Bellman–Ford duals took 0.14 s, the phases 0.06 s (16 of them); 1,000 - 3,000 drones,
# the same time within the noise, and lapmod keeps the smaller shows' assignments as they
# were (the two pick different optima where several cost the same)
PHASES_MIN_N = 4000
MAX_PHASES = 60  # then lapmod finishes from the phases' duals (at most 25 seen, 5k - 16k)
K_COARSE_DISTANCE = 16  # distance duals spread less well: measured 10.5 -> 5.9 s at 5k
# the same on the coarser levels, which seed the duals: at 8 a coarse level's restricted
# optimum can miss its true optimum and spread bad duals (16,000 disk -> rings, 1 input order
# in 10: 11 sparse solves, 53 s); at 16 every order took 1 solve (2.3-5.1 s at load 3)
K_COARSE = 16
PRICE_TOL = 1e-12  # violations below this (normalised units, costs ~1) are rounding
COL_CANDIDATES = False  # goal-side candidates on coarse levels too
TOP_COL = True  # goal-side candidates on the full-size level
WORKERS = 2  # KD-tree query threads (the machine has 2 cores)
# queries of fewer points x k run in the calling thread: starting two threads costs more
# there (5,000 drones, median of 15 solves: 0.308 s with threads for every query, 0.273)
THREADED_QUERY = 10_000
GROUP_TOL = 1e-9  # starts this close (normalised units) count as one point for candidates
GROUP_RANK_BUDGET = 200  # ranked goals held for grouping, per start (else no grouping)
GROUP_SHARED = 4  # ranked goals every member of a group pairs with
GROUP_REACH = 5  # a group of m ranks 5 (m - 1) + k goals (16,000: 3 -> 4 sparse solves, 5 -> 2)


class SparseSolveError(RuntimeError):
    """The sparse pricing loop did not converge (a bug, or a pathological instance)."""


def _spread_bits(x: np.ndarray, dims: int) -> np.ndarray:
    x = x.astype(np.uint64)
    if dims == 2:
        x &= np.uint64(0xFFFFFFFF)
        for shift, mask in (
            (16, 0x0000FFFF0000FFFF),
            (8, 0x00FF00FF00FF00FF),
            (4, 0x0F0F0F0F0F0F0F0F),
            (2, 0x3333333333333333),
            (1, 0x5555555555555555),
        ):
            x = (x | (x << np.uint64(shift))) & np.uint64(mask)
        return x
    x &= np.uint64(0x1FFFFF)
    for shift, mask in (
        (32, 0x1F00000000FFFF),
        (16, 0x1F0000FF0000FF),
        (8, 0x100F00F00F00F00F),
        (4, 0x10C30C30C30C30C3),
        (2, 0x1249249249249249),
    ):
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


def morton_order(x: np.ndarray) -> np.ndarray:
    """Indices of the points (n, d), d <= 3, in Z-order of their bounding box."""
    d = x.shape[1]
    bits = {1: 62, 2: 31, 3: 21}[d]
    lo, hi = x.min(axis=0), x.max(axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    cells = np.floor((x - lo) / span * ((1 << bits) - 1)).astype(np.uint64)
    if d == 1:
        key = cells[:, 0]
    else:
        dims = 2 if d == 2 else 3
        key = np.zeros(len(x), dtype=np.uint64)
        for k in range(d):
            key |= _spread_bits(cells[:, k], dims) << np.uint64(k)
    return np.argsort(key, kind="stable")


def coarsen(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Groups of 2 (one of 3 when n is odd) consecutive along the Morton curve.

    Returns (members (m, 3) int, -1 padded; means (m, d)).
    """
    n = len(x)
    order = morton_order(x)
    m = n // 2
    members = np.full((m, 3), -1, dtype=np.int64)
    members[:, :2] = order[: 2 * m].reshape(m, 2)
    if n % 2:
        members[-1, 2] = order[-1]
    sizes = (members >= 0).sum(axis=1)
    safe = np.where(members >= 0, members, 0)
    means = (x[safe] * (members >= 0)[:, :, None]).sum(axis=1) / sizes[:, None]
    return members, means


def _quadratic_fit(x: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares f(x) ~ x^T A x + a.x + b, with I - A kept positive definite."""
    n, d = x.shape
    iu = np.triu_indices(d)
    feats = np.hstack([x[:, iu[0]] * x[:, iu[1]], x, np.ones((n, 1))])
    # the normal equations (a few columns): lstsq on the n rows took 2 ms a fit, 19 fits a
    # 5,000-drone solve; any fit is exact for the queries, it only keeps them local
    coef, *_ = np.linalg.lstsq(feats.T @ feats, feats.T @ f, rcond=None)
    quad = np.zeros((d, d))
    quad[iu] = coef[: len(iu[0])]
    quad = (quad + quad.T) / 2.0  # off-diagonal terms were fitted once, shared by (k, l), (l, k)
    lam, vec = np.linalg.eigh(np.eye(d) - quad)
    lam = np.maximum(lam, 0.05)  # keep the transformed cost a true squared distance
    quad = np.eye(d) - (vec * lam) @ vec.T
    return quad, coef[len(iu[0]) : len(iu[0]) + d], float(coef[-1])


class LiftedTree:
    """The others o lifted for ``best``: one fit and one KD-tree for any number of queries.

    Exact: with dual = o^T A o + a.o + b + r(o) (a quadratic fit, I - A = V diag(l) V^T
    positive definite) |p - o|^2 - dual = |o' - p'|^2 - r(o) + (a term of p alone), where
    o' = sqrt(l) V^T o and p' = V^T (p + a/2) / sqrt(l); lifting o' by sqrt(max r - r(o))
    makes that a Euclidean nearest-neighbour query. The fit only keeps the KD-tree's
    queries local; the values returned are computed directly.
    """

    def __init__(self, others: np.ndarray, dual: np.ndarray) -> None:
        quad, lin, const = _quadratic_fit(others, dual)
        lam, vec = np.linalg.eigh(np.eye(others.shape[1]) - quad)
        root = np.sqrt(lam)
        resid = dual - (np.einsum("ij,jk,ik->i", others, quad, others) + others @ lin + const)
        top = float(resid.max())
        lift = np.sqrt(np.maximum(top - resid, 0.0))[:, None]
        self.others, self.dual = others, dual
        self._shift, self._axes = lin / 2.0, vec / root
        # big leaves: the lifted queries sit far from the surface (measured 0.67 -> 0.42 s)
        self._tree = cKDTree(np.hstack([(others @ vec) * root, lift]), leafsize=64)

    def best(self, points: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """For each point p: the k others o with the lowest |p - o|^2 - dual_o, and those
        values, lowest first."""
        p_t = np.hstack([(points + self._shift) @ self._axes, np.zeros((len(points), 1))])
        k = min(k, len(self.others))
        workers = WORKERS if len(points) * k >= THREADED_QUERY else 1
        _, idx = self._tree.query(p_t, k=k, workers=workers)
        idx = idx.reshape(len(points), k).astype(np.int64)
        diff = points[:, None, :] - self.others[idx]
        vals = np.einsum("ijk,ijk->ij", diff, diff) - self.dual[idx]
        order = np.argsort(vals, axis=1, kind="stable")
        return np.take_along_axis(idx, order, axis=1), np.take_along_axis(vals, order, axis=1)


def _brute_best(
    points: np.ndarray, others: np.ndarray, dual: np.ndarray, k: int, metric: str
) -> tuple[np.ndarray, np.ndarray]:
    """``LiftedTree.best`` for any cdist metric, by exhaustive search in chunks of rows."""
    n = len(points)
    k = min(k, len(others))
    idx = np.empty((n, k), dtype=np.int64)
    vals = np.empty((n, k))
    rows = max(1, 2_000_000 // max(len(others), 1))

    def chunk(s: int) -> None:
        c = cdist(points[s : s + rows], others, metric)
        c -= dual[None, :]
        part = np.argpartition(c, k - 1, axis=1)[:, :k] if k < c.shape[1] else np.argsort(c, axis=1)
        pv = np.take_along_axis(c, part, axis=1)
        order = np.argsort(pv, axis=1, kind="stable")
        idx[s : s + rows] = np.take_along_axis(part, order, axis=1)
        vals[s : s + rows] = np.take_along_axis(pv, order, axis=1)

    with ThreadPoolExecutor(WORKERS) as pool:  # cdist and numpy release the GIL
        list(pool.map(chunk, range(0, n, rows)))
    return idx, vals


def _edge_costs(
    p: np.ndarray, q: np.ndarray, rows: np.ndarray, cols: np.ndarray, metric: str = "sqeuclidean"
) -> np.ndarray:
    d = p[rows] - q[cols]
    d2 = np.einsum("ij,ij->i", d, d)
    return d2 if metric == "sqeuclidean" else np.sqrt(d2)


def _block_edges(
    members_p: np.ndarray, members_q: np.ndarray, coarse_match: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Every pair between matched coarse groups (+ the two triplets): holds a perfect matching."""
    mq = members_q[coarse_match]
    rows = np.repeat(members_p, 3, axis=1).ravel()
    cols = np.tile(mq, (1, 3)).ravel()
    if members_p[-1, 2] >= 0:  # odd n: join the two triplets
        rows = np.concatenate([rows, np.repeat(members_p[-1], 3)])
        cols = np.concatenate([cols, np.tile(members_q[-1], 3)])
    ok = (rows >= 0) & (cols >= 0)
    return rows[ok], cols[ok]


def _block_matching(
    members_p: np.ndarray, members_q: np.ndarray, coarse_match: np.ndarray
) -> np.ndarray:
    """A perfect matching inside ``_block_edges``: the proof that the candidate graph has one."""
    n = int((members_p >= 0).sum())
    x = np.full(n, -1, dtype=np.int64)
    mq = members_q[coarse_match]
    both = (members_p >= 0) & (mq >= 0)
    x[members_p[both]] = mq[both]
    spare_p = members_p[(members_p >= 0) & (mq < 0)]  # a triplet start matched to a pair
    spare_q = mq[(mq >= 0) & (members_p < 0)]  # a triplet goal matched to a pair
    x[spare_p] = spare_q  # both are members of the two triplets, joined in _block_edges
    return x


@dataclass(frozen=True)
class PointGroups:
    """Starts that coincide (a launch column's drones at one takeoff layer, seen from a
    vertical display plane): one query point per group.

    Identical starts get identical candidate lists, so k candidates each give a group of m
    only k goals where its optimum needs m: the group ranks ``GROUP_REACH * (m - 1) + k``
    goals instead (exactly k for a start alone). Grouping only chooses candidates; the
    certificate still checks every pair.
    """

    points: np.ndarray  # (S, d) one point per group
    of: np.ndarray  # (n,) group of each start
    counts: np.ndarray  # (S,) members per group
    members: np.ndarray  # (n,) starts ordered by group
    offsets: np.ndarray  # (S + 1,) group s's members are members[offsets[s]:offsets[s + 1]]

    def widths(self, groups: np.ndarray, k: int, n: int) -> np.ndarray:
        """Goals ranked for each of ``groups`` (at most n)."""
        return np.minimum(GROUP_REACH * (self.counts[groups] - 1) + k, n)


def point_groups(x: np.ndarray, k: int = K_CANDIDATES) -> PointGroups:
    """Group coinciding points (within ``GROUP_TOL``); every point alone when ranking the
    groups' goals would hold more than ``GROUP_RANK_BUDGET`` entries per point."""
    n = len(x)
    _, first, of, counts = np.unique(
        np.round(x / GROUP_TOL), axis=0, return_index=True, return_inverse=True, return_counts=True
    )
    of = of.ravel()
    many = counts > 1
    ranked = int(many.sum()) * int(GROUP_REACH * (counts.max(initial=1) - 1) + k)
    if not many.any() or ranked > GROUP_RANK_BUDGET * n:
        of, first, counts = np.arange(n), np.arange(n), np.ones(n, dtype=np.int64)
    members = np.argsort(of, kind="stable")
    offsets = np.concatenate([[0], np.cumsum(counts)])
    return PointGroups(x[first], of, counts, members, offsets)


def _member_pairs(
    groups: PointGroups, sel: np.ndarray, best: np.ndarray, widths: np.ndarray, n: int
) -> np.ndarray:
    """Keys i * n + j for the groups ``sel`` and their ranked goals ``best`` (one row each,
    ``widths`` of it used): every member pairs with the first ``GROUP_SHARED`` goals and
    with every m-th goal after its own rank — identical rows with identical pairs stall
    ``lap.lapmod`` (measured at 5,000 with every member on every ranked goal: 3.2 s a
    solve, 0.1 s so)."""
    counts = groups.counts[sel]
    rows_of_group = np.repeat(np.arange(len(sel)), counts)
    within = np.arange(len(rows_of_group)) - np.repeat(np.cumsum(counts) - counts, counts)
    starts = groups.members[groups.offsets[sel][rows_of_group] + within]
    per_member = widths[rows_of_group]
    r = np.repeat(rows_of_group, per_member)
    pos = np.arange(len(r)) - np.repeat(np.cumsum(per_member) - per_member, per_member)
    rank = np.repeat(within, per_member)
    keep = (pos < GROUP_SHARED) | (pos % np.repeat(counts[rows_of_group], per_member) == rank)
    return np.repeat(starts, per_member)[keep] * n + best[r[keep], pos[keep]]


def _group_pairs(
    groups: PointGroups,
    sel: np.ndarray,
    k: int,
    n: int,
    best: Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray]:
    """Candidate keys for the members of the groups ``sel`` and each group's lowest value.

    ``best(points, w)`` ranks the w lowest values for each point: (indices, values), sorted.
    Lone starts and real groups are ranked apart, each as wide as it needs.
    """
    widths = groups.widths(sel, k, n)
    keys: list[np.ndarray] = []
    lowest = np.empty(len(sel))
    for part in (groups.counts[sel] == 1, groups.counts[sel] > 1):
        if part.any():
            idx, val = best(groups.points[sel[part]], int(widths[part].max()))
            keys.append(_member_pairs(groups, sel[part], idx, widths[part], n))
            lowest[part] = val[:, 0]
    return np.concatenate(keys), lowest


class SparseAssignment:
    """Exact min sum c(p_i, q_x[i]) for (n, d) point sets, d in (2, 3), by the scheme above.

    ``metric`` "sqeuclidean" (c = |p - q|^2: normalised sets, lifted KD-tree candidates
    and pricing) or "euclidean" (c = |p - q|: candidates by exhaustive chunked search).
    ``x``, ``u``, ``v`` hold the optimal assignment on the candidate graph and its duals;
    with ``price`` (squared only) the lifted KD-tree prices every pair first (``price``,
    else the caller may); starts whose duals some pair violates can be fed back with
    ``add_starts`` until a certificate over all pairs holds.
    """

    def __init__(
        self,
        p: np.ndarray,
        q: np.ndarray,
        metric: str = "sqeuclidean",
        groups: PointGroups | None = None,
        price: bool = True,
    ) -> None:
        self.p = np.ascontiguousarray(p, dtype=float)
        self.q = np.ascontiguousarray(q, dtype=float)
        self.metric = metric
        self.n = len(p)
        self.levels: list[dict] = []
        self.rounds = 0
        self.groups = point_groups(self.p) if groups is None else groups  # of p, if given
        self.x, self.u, self.v, self.keys = self._level(self.p, self.q)
        self.kd_rounds = 0
        if price and metric == "sqeuclidean":
            self.price()

    def _ranker(
        self, others: np.ndarray, dual: np.ndarray
    ) -> Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray]]:
        """best(points, k): the k others with the lowest c(p, o) - dual_o for each point."""
        if self.metric == "sqeuclidean":
            return LiftedTree(others, dual).best
        return lambda points, k: _brute_best(points, others, dual, k, self.metric)

    def _level(
        self, p: np.ndarray, q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n = len(p)
        if n <= DENSE_MAX:
            x, u, v = solve_dense(cdist(p, q, self.metric))
            self.levels.append({"n": n, "method": "dense"})
            return x, u, v, np.arange(n) * n + x
        members_p, coarse_p = coarsen(p)
        members_q, coarse_q = coarsen(q)
        c_match, c_u, _, _ = self._level(coarse_p, coarse_q)
        t0 = time.perf_counter()
        # spread: v_j = min_I |P_I - q_j|^2 - U_I, the c-transform of the coarse start duals
        # at the fine goals (exact at the coarse goals); then u = its c-transform, v again
        v = self._ranker(coarse_p, c_u)(q, 1)[1][:, 0]
        coarse_k = K_COARSE if self.metric == "sqeuclidean" else K_COARSE_DISTANCE
        k = K_CANDIDATES if n == self.n else coarse_k
        groups = self.groups if n == self.n else point_groups(p, k)
        row_keys, lowest = _group_pairs(
            groups, np.arange(len(groups.counts)), k, n, self._ranker(q, v)
        )
        u = lowest[groups.of]
        arange = np.arange(n)
        parts = [row_keys]
        if COL_CANDIDATES or (n == self.n and TOP_COL):
            col_idx, col_val = self._ranker(groups.points, lowest)(q, k)
            v = col_val[:, 0].copy()
            # goal j pairs with one member of each of its best groups: the (j mod m)-th,
            # so a group's goals spread over its members
            pick = groups.members[
                groups.offsets[col_idx] + arange[:, None] % groups.counts[col_idx]
            ]
            parts.append(pick.ravel() * n + np.repeat(arange, col_idx.shape[1]))
        br, bc = _block_edges(members_p, members_q, c_match)
        keys = _sorted_unique(np.concatenate([br * n + bc, *parts]))
        proof = _block_matching(members_p, members_q, c_match)
        if not _contains(keys, arange * n + proof):
            raise SparseSolveError("candidate graph lost its perfect matching")
        t1 = time.perf_counter()
        facts: dict = {}
        x, u, v = self._solve(p, q, keys, u, v, facts)
        self.levels.append(
            {
                "n": n,
                "edges": int(len(keys)),
                **facts,
                "candidates_s": round(t1 - t0, 4),
                "solve_s": round(time.perf_counter() - t1, 4),
            }
        )
        return x, u, v, keys

    def _solve(
        self,
        p: np.ndarray,
        q: np.ndarray,
        keys: np.ndarray,
        u: np.ndarray,
        v: np.ndarray,
        facts: dict | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cap = None if len(p) == self.n else COARSE_BF_PASSES
        return solve_on_graph(p, q, keys, u, v, self.metric, cap, facts)

    def price(self) -> int:
        """Price every pair with the lifted KD-tree (squared only); bring violated pairs in
        and re-solve, up to ``KD_PRICING_ROUNDS`` times. Returns the re-solves."""
        rounds = self._price_kd()
        self.kd_rounds += rounds
        return rounds

    def _price_kd(self) -> int:
        n, k = self.n, K_CANDIDATES
        for rnd in range(KD_PRICING_ROUNDS):
            # a violated pair (i, j) shows in start i's minimum: one query finds them all
            tree = LiftedTree(self.q, self.v)
            row_val = tree.best(self.p, 1)[1]
            bad_rows = np.nonzero(row_val[:, 0] < self.u - PRICE_TOL)[0]
            if len(bad_rows) == 0:
                return rnd
            sel = np.unique(self.groups.of[bad_rows])
            keys, _ = _group_pairs(self.groups, sel, k, n, tree.best)
            self._grow(keys)
        return KD_PRICING_ROUNDS

    def _grow(self, new_keys: np.ndarray) -> None:
        """Add candidate pairs (i * n + j) and re-solve from the current duals."""
        self.keys = _sorted_unique(np.concatenate([self.keys, new_keys]))
        u = graph_row_duals(self.p, self.q, self.keys, self.v, self.metric)
        self.x, self.u, self.v = self._solve(self.p, self.q, self.keys, u, self.v)
        self.rounds += 1

    def add_starts(self, starts: np.ndarray, k: int = K_CANDIDATES) -> None:
        """Bring in the k best goals (lowest c_ij - v_j, over all goals) of ``starts`` (of
        their groups: m - 1 + k for each member); re-solve."""
        sel = np.unique(self.groups.of[np.asarray(starts, dtype=np.int64)])
        keys, _ = _group_pairs(
            self.groups,
            sel,
            k,
            self.n,
            lambda pts, w: _brute_best(pts, self.q, self.v, w, self.metric),
        )
        self._grow(keys)


SparseSquared = SparseAssignment  # the squared-cost use, by its old name


def graph_row_duals(
    p: np.ndarray, q: np.ndarray, keys: np.ndarray, v: np.ndarray, metric: str
) -> np.ndarray:
    """u_i = min over the graph's pairs (i, j) of c_ij - v_j: feasible with v on the graph."""
    n = len(p)
    rows, cols = np.divmod(keys, n)
    u = np.full(n, np.inf)
    np.minimum.at(u, rows, _edge_costs(p, q, rows, cols, metric) - v[cols])
    return u


def solve_on_graph(
    p: np.ndarray,
    q: np.ndarray,
    keys: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    metric: str,
    max_passes: int | None = None,
    facts: dict | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Optimum on the sparse graph ``keys`` (sorted i * n + j) and its duals.

    (u, v) must be feasible on the graph. From ``PHASES_MIN_N`` rows, shortest-path phases
    (``phases``) solve the reduced costs (>= 0): the optimum and duals tight on it; if they
    stop first (``MAX_PHASES``, or too little progress), lapmod finishes from their duals.
    Below, or then,
    ``lap.lapmod`` solves them and Bellman–Ford turns them into duals tight on the answer
    (approximate if capped by ``max_passes``). ``facts`` (if given) gets "solver" and
    "phases". Raises SparseSolveError if lapmod answers outside the graph.
    """
    n = len(p)
    rows, cols = np.divmod(keys, n)
    reduced = np.maximum(_edge_costs(p, q, rows, cols, metric) - u[rows] - v[cols], 0.0)
    indptr = np.searchsorted(rows, np.arange(n + 1))
    facts = {} if facts is None else facts
    if n >= PHASES_MIN_N:
        x, du, dv, rest, phases = shortest_path_phases(indptr, cols, reduced, MAX_PHASES)
        facts["phases"] = phases
        if (x >= 0).all():
            facts["solver"] = "phases"
            return x, u + du, v + dv
        u, v, reduced = u + du, v + dv, rest
    facts["solver"] = "phases, then lapmod" if n >= PHASES_MIN_N else "lapmod"
    x, _ = lapmod(n, reduced, indptr, cols, return_cost=False)
    x = np.asarray(x, dtype=np.int64)
    if not _contains(keys, np.arange(n) * n + x):
        raise SparseSolveError("lapmod returned a pair outside the candidate graph")
    du, dv, _ = matching_duals(rows, cols, reduced, x, eps=PRICE_TOL * 1e-3, max_passes=max_passes)
    return x, u + du, v + dv


def solver_name(n: int) -> str:
    """How ``solve_on_graph`` solves a graph of n rows, for the methods' descriptions."""
    return "shortest-path phases" if n >= PHASES_MIN_N else "lap.lapmod"


def _sorted_unique(keys: np.ndarray) -> np.ndarray:
    keys = np.sort(keys)
    return keys[np.concatenate([[True], keys[1:] != keys[:-1]])] if len(keys) else keys


def _contains(sorted_keys: np.ndarray, keys: np.ndarray) -> bool:
    pos = np.searchsorted(sorted_keys, keys)
    pos = np.minimum(pos, len(sorted_keys) - 1)
    return bool((sorted_keys[pos] == keys).all())
