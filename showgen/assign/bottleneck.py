"""Bottleneck assignment: minimise the longest flight, then sum d^2 among those that reach it.

The longest flight t* is the smallest threshold t at which the pairs no longer than t hold
a perfect matching (a unit max flow, scipy's Dinic). The proof that
no shorter threshold works is a Hall set: starts S whose goals within the next shorter
length t' number fewer than |S|.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_flow
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist


def max_matching(n: int, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Maximum matching of the bipartite graph (row -> column, -1 when unmatched).

    As a unit-capacity max flow, source -> starts -> goals -> sink, with scipy's Dinic
    (``maximum_flow``): on these geometric graphs it is ~100x faster than scipy's
    ``maximum_bipartite_matching``, which stalls (measured: 1 s against 0.01 s at 1,500).
    """
    src = np.concatenate([np.zeros(n, dtype=np.int64), 1 + rows, n + 1 + np.arange(n)])
    dst = np.concatenate([1 + np.arange(n), n + 1 + cols, np.full(n, 2 * n + 1)])
    net = csr_matrix((np.ones(len(src), dtype=np.int32), (src, dst)), shape=(2 * n + 2, 2 * n + 2))
    net.sum_duplicates()
    flow = maximum_flow(net, 0, 2 * n + 1, method="dinic").flow.tocoo()
    used = (
        (flow.data > 0) & (flow.row >= 1) & (flow.row <= n) & (flow.col > n) & (flow.col <= 2 * n)
    )
    match = np.full(n, -1, dtype=np.int64)
    match[flow.row[used] - 1] = flow.col[used] - n - 1
    return match


def perfect_matching(n: int, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """``max_matching`` (kept name): -1 marks the starts left unmatched."""
    return max_matching(n, rows, cols)


def hall_set(
    n: int, indptr: np.ndarray, indices: np.ndarray, match: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Rows reachable by alternating paths from the unmatched rows, and their neighbours.

    For a maximum matching these rows S have exactly |S| - (unmatched rows) neighbours:
    the proof (Hall) that no perfect matching exists in this graph.
    """
    owner = np.full(n, -1, dtype=np.int64)
    hit = match >= 0
    owner[match[hit]] = np.nonzero(hit)[0]
    in_s = match < 0
    in_t = np.zeros(n, dtype=bool)
    frontier = np.nonzero(in_s)[0]
    while frontier.size:
        starts, ends = indptr[frontier], indptr[frontier + 1]
        lens = ends - starts
        idx = np.repeat(ends - np.cumsum(lens), lens) + np.arange(lens.sum())
        cols = np.unique(indices[idx])
        cols = cols[~in_t[cols]]
        in_t[cols] = True
        nxt = owner[cols]
        nxt = nxt[(nxt >= 0) & ~in_s[nxt]]
        in_s[nxt] = True
        frontier = nxt
    return np.nonzero(in_s)[0], np.nonzero(in_t)[0]


def dense_bottleneck(dist: np.ndarray) -> tuple[float, np.ndarray, dict]:
    """Exact bottleneck threshold of the dense distance matrix (m).

    Returns (t_star_m, a perfect matching within t_star, proof dict with the Hall set at
    the next shorter length).
    """
    n = dist.shape[0]
    lo_bound = max(dist.min(axis=1).max(), dist.min(axis=0).max())
    values = np.unique(dist[dist >= lo_bound])
    lo, hi = -1, len(values) - 1  # values[lo] infeasible (or none), values[hi] feasible
    best = None
    while hi - lo > 1:
        mid = (lo + hi) // 2
        r, c = np.nonzero(dist <= values[mid])
        m = perfect_matching(n, r, c)
        if (m >= 0).all():
            hi, best = mid, m
        else:
            lo = mid
    if best is None:
        r, c = np.nonzero(dist <= values[hi])
        best = perfect_matching(n, r, c)
    proof: dict = {"longest_m": float(values[hi])}
    below = float(values[lo]) if lo >= 0 else float(np.nextafter(lo_bound, -np.inf))
    g = csr_matrix(dist <= below)
    m = max_matching(n, *np.nonzero(dist <= below))
    s, t = hall_set(n, g.indptr, g.indices, m)
    proof.update(
        {
            "shorter_threshold_m": below,
            "hall_starts": int(len(s)),
            "hall_goals_within": int(len(t)),
            "proven": bool(len(t) < len(s)),
        }
    )
    return float(values[hi]), best, proof


EDGE_BUDGET = 6_000_000  # candidate pairs the threshold search may hold


def _lengths(start: np.ndarray, goal: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    d = start[rows] - goal[cols]
    return np.sqrt(np.einsum("ij,ij->i", d, d))


class _ThresholdGraph:
    """A growing sparse subset of the pairs, searched for perfect matchings at thresholds."""

    def __init__(self, start: np.ndarray, goal: np.ndarray, keys: np.ndarray) -> None:
        self.start, self.goal, self.n = start, goal, len(start)
        self.keys = np.unique(keys)
        rows, cols = np.divmod(self.keys, self.n)
        self.length = _lengths(start, goal, rows, cols)
        self.added = 0

    def add(self, keys: np.ndarray) -> None:
        keys = np.setdiff1d(np.unique(keys), self.keys, assume_unique=True)
        if keys.size == 0:
            return
        rows, cols = np.divmod(keys, self.n)
        merged = np.concatenate([self.keys, keys])
        order = np.argsort(merged, kind="stable")
        self.keys = merged[order]
        self.length = np.concatenate([self.length, _lengths(self.start, self.goal, rows, cols)])[
            order
        ]
        self.added += len(keys)

    def feasible(self, t: float, max_rounds: int = 12) -> tuple[bool | None, np.ndarray | dict]:
        """Is there a perfect matching among all pairs no longer than t (m)?

        Exact: a maximum matching on the sparse pairs within t, then, while it is not
        perfect, the Hall set S of its unmatched starts (with neighbours T, |T| < |S|) is
        checked against every goal outside T with a KD-tree; goals within t of S join the
        graph, or, if there are none, S proves that no perfect matching exists.
        Returns (True, matching), (False, proof dict), or (None, {}) when ``max_rounds``
        graph extensions or ``EDGE_BUDGET`` pairs did not settle it.
        """
        n = self.n
        for _ in range(max_rounds):
            ok = self.length <= t
            rows, cols = np.divmod(self.keys[ok], n)
            g = csr_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n, n))
            m = max_matching(n, rows, cols)
            if (m >= 0).all():
                return True, m
            s, tset = hall_set(n, g.indptr, g.indices, m)
            outside = np.setdiff1d(np.arange(n), tset, assume_unique=True)
            reach = t * (1 + 1e-12)
            k = min(4, len(outside))
            dist, idx = cKDTree(self.goal[outside]).query(
                self.start[s], k=k, distance_upper_bound=reach
            )
            dist, idx = dist.reshape(len(s), k), idx.reshape(len(s), k)
            hit = np.isfinite(dist)
            if not hit.any():  # every goal within t of S is in T, and |T| < |S|
                return False, {
                    "threshold_m": float(t),
                    "hall_starts": int(len(s)),
                    "hall_goals_within": int(len(tset)),
                    "proven": bool(len(tset) < len(s)),
                }
            r = np.repeat(s, k).reshape(len(s), k)[hit]
            new = [r * n + outside[idx[hit]]]
            # unmatched goals within t of S close augmenting paths at once
            matched = np.zeros(n, dtype=bool)
            matched[m[m >= 0]] = True
            free_goals = np.nonzero(~matched)[0]
            k2 = min(8, len(s))
            dist, idx = cKDTree(self.start[s]).query(
                self.goal[free_goals], k=k2, distance_upper_bound=reach
            )
            dist, idx = dist.reshape(len(free_goals), k2), idx.reshape(len(free_goals), k2)
            hit = np.isfinite(dist)
            cols_hit = np.repeat(free_goals, k2).reshape(len(free_goals), k2)[hit]
            new.append(s[idx[hit]] * n + cols_hit)
            self.add(np.concatenate(new))
            if len(self.keys) > EDGE_BUDGET:
                break
        return None, {}


def sparse_bottleneck(
    start: np.ndarray,
    goal: np.ndarray,
    matching: np.ndarray,
    k: int = 12,
    max_tests: int | None = None,
    max_rounds: int | None = None,
) -> tuple[float, np.ndarray, dict]:
    """Exact bottleneck (min longest flight, m) without the dense distance matrix.

    ``matching`` is any perfect matching (the squared optimum): its longest flight is the
    first upper bound. Candidate pairs: it, and for every start the k goals nearest to its
    partner and to itself. Thresholds are bisected over the candidates' lengths and, where
    none remain between the bounds, over the real line; a KD-tree count of all pairs
    (cKDTree.count_neighbors) proves when no pair length lies strictly between the longest
    infeasible threshold and the best feasible one. Returns (t_star_m, matching, proof):
    proof["exact"] is False if ``max_tests`` ran out (then t_star is an upper bound and
    proof["lower_bound_m"] a proven lower one; also when a threshold test ran out of its
    ``max_rounds`` graph extensions, after which the search stays above it). The search gallops down from the upper
    bound (near it, few flights need rerouting), then bisects.
    """
    n = len(start)
    big = n > 5000  # the effort the search may spend (each test is a max flow)
    max_tests = max_tests if max_tests is not None else (14 if big else 60)
    max_rounds = max_rounds if max_rounds is not None else (4 if big else 12)
    tree_g, tree_s = cKDTree(goal), cKDTree(start)
    k = min(k, n)
    near_partner = tree_g.query(goal[matching], k=k)[1].reshape(n, k)
    near_self = tree_g.query(start, k=k)[1].reshape(n, k)
    rows = np.repeat(np.arange(n), k)
    keys = np.concatenate(
        [np.arange(n) * n + matching, rows * n + near_partner.ravel(), rows * n + near_self.ravel()]
    )
    graph = _ThresholdGraph(start, goal, keys)
    best = np.asarray(matching, dtype=np.int64)
    hi = float(_lengths(start, goal, np.arange(n), best).max())
    nn_s = tree_g.query(start, k=1)[0]
    nn_g = tree_s.query(goal, k=1)[0]
    lo = float(max(nn_s.max(), nn_g.max()))  # t* >= lo: someone has nothing nearer
    proof: dict = {
        "threshold_m": float(np.nextafter(lo, -np.inf)),
        "reason": "a start or goal has no partner nearer than the lower bound",
        "proven": True,
    }
    lo = float(np.nextafter(lo, -np.inf))  # proven infeasible
    tests = 0
    floor = lo  # the search floor: proven infeasible, or given up on (unknown)
    step: float | None = (hi - lo) / 64.0
    exact = False
    while tests < max_tests:
        between = graph.length[(graph.length > floor) & (graph.length < hi)]
        if step is not None:  # galloping down from the upper bound, the cheap side
            mid = hi - step
            step *= 2.0
            if mid <= floor:
                step, mid = None, None
        else:
            mid = None
        if mid is None:
            if between.size:
                mid = float(np.median(np.unique(between)))
            else:
                r = np.array([floor * (1 + 1e-12), hi * (1 - 1e-12)])
                counts = tree_s.count_neighbors(tree_g, r)
                if counts[1] - counts[0] <= 0:  # no pair length strictly between
                    exact = floor == lo
                    break
                mid = 0.5 * (floor + hi)
        tests += 1
        ok, res = graph.feasible(mid, max_rounds)
        if ok:
            best = res
            hi = float(_lengths(start, goal, np.arange(n), best).max())
        elif ok is False:
            lo = floor = mid
            proof = res
            step = None
        else:
            floor = mid  # unknown: no proof below here; search above
            step = None
    return (
        hi,
        best,
        {
            "longest_m": hi,
            "exact": exact,
            "lower_bound_m": lo,
            "threshold_tests": tests,
            "pairs_added": graph.added,
            "candidate_pairs": int(len(graph.keys)),
            "shorter_threshold_m": float(proof.get("threshold_m", lo)),
            "hall_starts": proof.get("hall_starts"),
            "hall_goals_within": proof.get("hall_goals_within"),
            "proven": bool(proof.get("proven", False)),
            "reason": proof.get(
                "reason", "Hall set: fewer goals within the threshold than these starts"
            ),
        },
    )


def masked_best(
    start: np.ndarray, goal: np.ndarray, rows: np.ndarray, v: np.ndarray, max_m: float, k: int
) -> np.ndarray:
    """Pairs i * n + j: for each start i in ``rows``, the k goals j with the lowest
    |start_i - goal_j|^2 - v_j among those at most ``max_m`` away (chunked, exhaustive)."""
    n = len(goal)
    k = min(k, n)
    step = max(1, 2_000_000 // max(n, 1))
    out = []
    for s in range(0, len(rows), step):
        r = rows[s : s + step]
        c = cdist(start[r], goal, "sqeuclidean")
        c[c > max_m * max_m] = np.inf
        c -= v[None, :]
        best = np.argpartition(c, k - 1, axis=1)[:, :k]
        fine = np.isfinite(np.take_along_axis(c, best, axis=1))
        out.append((np.repeat(r, k).reshape(len(r), k) * n + best)[fine])
    return np.concatenate(out) if out else np.zeros(0, dtype=np.int64)
