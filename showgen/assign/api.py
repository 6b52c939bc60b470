"""Who goes where: exact, certified assignment between two point sets.

``assign(start, goal, objective)`` picks the fastest exact method the instance allows and
proves the answer with dual potentials checked over all N^2 pairs, in chunks, in the
original coordinates (``certificate``):

- squared (default): both sets centred and reduced to the coordinates they share (exact);
  one shared axis (flat launch grid -> vertical display, and back) is a sort with a
  closed-form dual; otherwise dense scipy up to ``DENSE_MAX`` drones. Above it, when one
  side is a few groups of coinciding points (the takeoff layers seen from a display plane,
  or the landing approach, their mirror: about 2 sqrt(N) groups), the G x N transportation
  problem by successive shortest paths on the groups (``transport``: ties move in bulk,
  so the degenerate optimum does not stall it); else the multiscale sparse solver
  (``multiscale``), which also groups coinciding points on its start side, solving goals
  to starts when the goals coincide more.
- distance: dense scipy up to ``DENSE_MAX``, above it the multiscale solver with
  exhaustive chunked candidate search (no normalisation: the distance optimum moves
  when one set moves).
- bottleneck: the longest flight by a threshold search with Hall-set proofs
  (``bottleneck``), then the min sum d^2 among flights no longer, certified over the
  allowed pairs. Above 5,000 drones the search has a bounded effort and may end with a
  proven interval instead of a proof: then ``exact`` is False and the certificate's
  ``bottleneck`` entry gives ``lower_bound_m`` (proven) and ``longest_m`` (achieved).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.distance import cdist

from showgen.assign.bottleneck import dense_bottleneck, masked_best, sparse_bottleneck
from showgen.assign.certificate import certify, check_certificate, pair_costs
from showgen.assign.dense import solve_dense
from showgen.assign.multiscale import (
    K_CANDIDATES,
    PointGroups,
    SparseAssignment,
    graph_row_duals,
    point_groups,
    solve_on_graph,
    solver_name,
)
from showgen.assign.structure import SquaredFrame, sort_assignment, squared_frame
from showgen.assign.transport import TransportError, solve_grouped
from showgen.assign.transport import usable as transport_usable
from showgen.errors import ShowgenError

OBJECTIVES = ("squared", "distance", "bottleneck")
DENSE_MAX = 700  # up to this many drones a dense solve is as fast as anything
MAX_PRICING_ROUNDS = 20


@dataclass(frozen=True)
class Assignment:
    """The solved assignment of one transition.

    ``assignment[i]`` is the goal slot of start i; ``cost`` the objective's value (m^2 for
    squared, m for distance, the longest flight in m for bottleneck); ``longest_m`` the
    longest straight flight; ``method`` says how it was solved and whether that is exact;
    ``certificate`` holds the optimality proof: ``checked``, ``optimal``, ``max_violation``,
    ``max_slack``, ``lower_bound``, ``gap_bound`` (proven, in the objective's units; for
    bottleneck, of the sum d^2 within the longest flight), ``tolerance``, ``u``/``v`` (the
    duals), solver facts (``rounds``, ...), and for bottleneck a ``bottleneck`` entry with
    the threshold proof.
    """

    assignment: np.ndarray  # (N,) int: start i goes to goal assignment[i]
    objective: str
    cost: float  # the objective's value at the optimum
    longest_m: float  # the longest straight flight
    solve_s: float
    method: str
    certificate: dict = field(default_factory=dict)
    exact: bool = True  # False only where ``method`` says it approximates
    sum_squared_m2: float = math.nan  # sum of squared flight lengths
    sum_distance_m: float = math.nan  # sum of flight lengths

    def certificate_summary(self) -> dict:
        """The certificate without its per-drone arrays (the duals u, v) and solver levels:
        the figures a report quotes."""
        return {k: v for k, v in self.certificate.items() if k not in ("u", "v", "levels")}


def _validate(start: np.ndarray, goal: np.ndarray, objective: str) -> tuple[np.ndarray, np.ndarray]:
    if objective not in OBJECTIVES:
        raise ShowgenError(
            f"unknown assignment objective {objective!r}: use one of {', '.join(OBJECTIVES)} "
            "(choreography.objective in show.yaml)"
        )
    s = np.asarray(start, dtype=float)
    g = np.asarray(goal, dtype=float)
    if s.ndim != 2 or g.ndim != 2 or s.shape[1] != g.shape[1] or s.shape[1] not in (1, 2, 3):
        raise ShowgenError(
            f"assignment needs two (N, 3) position arrays, got shapes {s.shape} and {g.shape}"
        )
    if len(s) != len(g):
        raise ShowgenError(
            f"assignment needs as many goals as drones: {len(s)} drones, {len(g)} goal slots; "
            "make every formation hold the fleet's drone count"
        )
    if not (np.isfinite(s).all() and np.isfinite(g).all()):
        raise ShowgenError("assignment positions must be finite numbers (found NaN or inf)")
    return s, g


def _solve_squared(
    start: np.ndarray, goal: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str, dict]:
    """Exact squared-cost assignment with duals in m^2, by the cheapest exact structure.

    Returns (assignment, u, v, method, certificate); the certificate is checked over all
    pairs in the original coordinates, whatever the method.
    """
    n = len(start)
    frame = squared_frame(start, goal)
    if frame.rank == 0:
        a, u, v = np.arange(n), frame.a, frame.b
        method = "any: one point set has no extent, every assignment costs the same (exact)"
        return a, u, v, method, check_certificate(start, goal, a, u, v, "squared")
    if frame.rank == 1:
        a, uh, vh = sort_assignment(frame.p[:, 0], frame.q[:, 0])
        u, v = frame.original_duals(uh, vh)
        cert = check_certificate(start, goal, a, u, v, "squared")
        if cert["optimal"]:
            method = (
                "sort (exact: the two sets share one axis, so sorted order along it is optimal; "
                "closed-form dual)"
            )
            return a, u, v, method, cert
        frame = squared_frame(start, goal, reduce=False)  # the reduction dropped too much
    for attempt in range(2):
        if n <= DENSE_MAX:
            a, uh, vh = solve_dense(cdist(frame.p, frame.q, "sqeuclidean"))
            u, v = frame.original_duals(uh, vh)
            cert, _ = certify(start, goal, a, u, v, "squared")
            method = (
                f"dense scipy linear_sum_assignment (exact) in {frame.rank}-D shared coordinates"
            )
        else:
            # coinciding points get grouped candidates on the start side: put the side with
            # more of them there (the transposed instance has the same optimum, duals swapped)
            start_groups, goal_groups = point_groups(frame.p), point_groups(frame.q)
            swap = len(goal_groups.counts) < len(start_groups.counts)
            grouped = _solve_transport(
                start, goal, frame, goal_groups if swap else start_groups, swap
            )
            if grouped is not None:
                return grouped
            # the certificate first, the KD-tree pricing only after it fails: the pricing
            # found violated pairs in 3 of 40 solves (5,000 - 16,000 drones) and cost
            # 0.015 s in each at 5,000 (the certificate 0.04 s)
            if swap:
                solver = SparseAssignment(frame.q, frame.p, groups=goal_groups, price=False)
                s_pts, g_pts = goal, start
            else:
                solver = SparseAssignment(frame.p, frame.q, groups=start_groups, price=False)
                s_pts, g_pts = start, goal
            checks = 0
            priced = False
            while True:
                u, v = frame.original_duals(
                    *((solver.v, solver.u) if swap else (solver.u, solver.v))
                )
                cert, violated = certify(
                    s_pts, g_pts, solver.x, *((v, u) if swap else (u, v)), "squared"
                )
                checks += 1
                if cert["optimal"] or len(violated) == 0 or checks >= MAX_PRICING_ROUNDS:
                    break
                if not priced:
                    priced = True
                    if solver.price():
                        continue
                solver.add_starts(violated)
            a = np.argsort(solver.x) if swap else solver.x
            cert = {
                **cert,
                "rounds": solver.rounds + 1,  # sparse solves at full size
                "kd_pricing_rounds": solver.kd_rounds,
                "full_checks": checks,
                "candidate_pairs": int(len(solver.keys)),
                "levels": solver.levels,
            }
            method = (
                f"multiscale sparse {solver_name(n)} in {frame.rank}-D shared coordinates"
                f"{', goals to starts' if swap else ''}, certified over all pairs (exact), "
                f"{solver.rounds + 1} sparse solve(s)"
            )
        if cert["optimal"] or attempt == 1:
            return a, u, v, method, cert
        frame = squared_frame(start, goal, reduce=False)
    raise AssertionError("unreachable")


def _solve_transport(
    start: np.ndarray,
    goal: np.ndarray,
    frame: SquaredFrame,
    groups: PointGroups,
    swap: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str, dict] | None:
    """The grouped side (starts, or goals when ``swap``) as a G x N transportation problem
    (``transport``), certified over all pairs; None when it does not apply or (rounding)
    its duals do not certify, so that the caller solves it another way."""
    n = len(start)
    if not transport_usable(groups, n):
        return None
    other = frame.p if swap else frame.q
    try:
        x, ug, vo, facts = solve_grouped(groups, other)
    except TransportError:
        return None
    if swap:
        a = np.argsort(x)
        u, v = frame.original_duals(vo, ug)
    else:
        a = x
        u, v = frame.original_duals(ug, vo)
    cert = check_certificate(start, goal, a, u, v, "squared")
    if not cert["optimal"]:
        return None
    fine = facts["levels"][-1]
    cert = {
        **cert,
        "rounds": 1,
        "groups": facts["groups"],
        "shortest_path_rounds": int(sum(lv["dijkstras"] for lv in facts["levels"])),
        "levels": facts["levels"],
    }
    method = (
        f"grouped transportation ({facts['groups']} groups of coinciding "
        f"{'goals' if swap else 'starts'} x {n}), successive shortest paths in "
        f"{frame.rank}-D shared coordinates, certified over all pairs (exact), "
        f"{fine['dijkstras']} shortest-path round(s) at full size"
    )
    return a, u, v, method, cert


def _solve_distance(
    start: np.ndarray, goal: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str, dict]:
    """Exact sum-of-distances assignment with duals in m, certified over all pairs.

    Unlike the squared cost, the distance optimum changes when one set moves, so only a
    common shift and scale (of both sets) normalise it.
    """
    n = len(start)
    if n <= DENSE_MAX:
        a, u, v = solve_dense(cdist(start, goal))
        cert = check_certificate(start, goal, a, u, v, "distance")
        return a, u, v, "dense scipy linear_sum_assignment (exact)", cert
    both = np.vstack([start, goal])
    centre = both.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.einsum("ij,ij->i", both - centre, both - centre)))) or 1.0
    solver = SparseAssignment((start - centre) / scale, (goal - centre) / scale, "euclidean")
    checks = 0
    while True:
        u, v = solver.u * scale, solver.v * scale
        cert, violated = certify(start, goal, solver.x, u, v, "distance")
        checks += 1
        if cert["optimal"] or len(violated) == 0 or checks >= MAX_PRICING_ROUNDS:
            break
        solver.add_starts(violated)
    cert = {
        **cert,
        "rounds": solver.rounds + 1,
        "full_checks": checks,
        "candidate_pairs": int(len(solver.keys)),
        "levels": solver.levels,
    }
    method = (
        f"multiscale sparse {solver_name(n)}, candidates and pricing by exhaustive chunked "
        "search, "
        f"certified over all pairs (exact), {solver.rounds + 1} sparse solve(s)"
    )
    return solver.x, u, v, method, cert


def _solve_bottleneck(
    start: np.ndarray, goal: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str, dict]:
    """Min longest flight, then min sum d^2 among flights no longer; duals of the latter (m^2)."""
    n = len(start)
    if n <= DENSE_MAX:
        d = cdist(start, goal)
        t_star, _, proof = dense_bottleneck(d)
        a, u, v = solve_dense(np.where(d <= t_star, d * d, np.inf))
        cert = check_certificate(start, goal, a, u, v, "squared", max_pair_m=t_star)
        method = "bottleneck threshold search on all pairs (exact) + dense min sum d^2 within it"
        cert = {**cert, "certifies": "min sum d^2 among flights no longer than longest_m"}
        return a, u, v, method, {**cert, "bottleneck": {**proof, "exact": True}}
    sq_a, sq_u, sq_v, _, _ = _solve_squared(start, goal)
    t_star, m_star, proof = sparse_bottleneck(start, goal, sq_a)
    limit = t_star * (1 + 1e-12)  # the pair that sets t* stays allowed after rounding
    both = np.vstack([start, goal])
    centre = both.mean(axis=0)
    sc = float(np.sqrt(np.mean(np.einsum("ij,ij->i", both - centre, both - centre)))) or 1.0
    p, q = (start - centre) / sc, (goal - centre) / sc
    v_n = sq_v / sc**2  # the squared optimum's duals: feasible for every pair, so within t* too
    keys = np.concatenate(
        [np.arange(n) * n + m_star, masked_best(p, q, np.arange(n), v_n, limit / sc, K_CANDIDATES)]
    )
    keys = np.unique(keys)
    checks = 0
    while True:
        u_n = graph_row_duals(p, q, keys, v_n, "sqeuclidean")
        a, u_n, v_n = solve_on_graph(p, q, keys, u_n, v_n, "sqeuclidean")
        u, v = u_n * sc**2, v_n * sc**2
        cert, violated = certify(start, goal, a, u, v, "squared", max_pair_m=limit)
        checks += 1
        if cert["optimal"] or len(violated) == 0 or checks >= MAX_PRICING_ROUNDS:
            break
        keys = np.union1d(keys, masked_best(p, q, violated, v_n, limit / sc, K_CANDIDATES))
    exact = "exact" if proof["exact"] else "NOT proven: upper bound, see lower_bound_m"
    method = (
        f"bottleneck threshold search, sparse + KD-tree Hall-set checks ({exact}) + "
        f"sparse {solver_name(n)} min sum d^2 within it, certified over all allowed pairs"
    )
    cert = {**cert, "certifies": "min sum d^2 among flights no longer than longest_m"}
    return a, u, v, method, {**cert, "full_checks": checks, "bottleneck": proof}


def assign(start: np.ndarray, goal: np.ndarray, objective: str = "squared") -> Assignment:
    """Assign each start to a goal, optimally for ``objective``.

    ``start``, ``goal``: (N, 3) positions in metres (show frame). ``objective``:
    "squared" (min sum of squared flight lengths, the CAPT choice), "distance" (min sum of
    lengths, the paper's) or "bottleneck" (min longest flight, then min sum of squares
    among those). Raises ShowgenError on bad input.
    """
    s, g = _validate(start, goal, objective)
    t0 = time.perf_counter()
    n = len(s)
    if n == 0:
        return Assignment(
            np.zeros(0, dtype=np.int64),
            objective,
            0.0,
            0.0,
            0.0,
            "empty",
            {"checked": True},
            True,
            0.0,
            0.0,
        )
    extra: dict = {}
    if objective == "squared":
        a, u, v, method, cert = _solve_squared(s, g)
    elif objective == "distance":
        a, u, v, method, cert = _solve_distance(s, g)
    else:
        a, u, v, method, cert = _solve_bottleneck(s, g)
    lengths = np.sqrt(pair_costs(s, g[a], "squared"))
    sum_sq = math.fsum(lengths * lengths)
    sum_d = math.fsum(lengths)
    longest = float(lengths.max())
    cost = {"squared": sum_sq, "distance": sum_d, "bottleneck": longest}[objective]
    cert = {**cert, **extra, "u": u, "v": v}
    return Assignment(
        assignment=np.asarray(a, dtype=np.int64),
        objective=objective,
        cost=cost,
        longest_m=longest,
        solve_s=time.perf_counter() - t0,
        method=method,
        certificate=cert,
        exact=bool(cert.get("optimal", False) and cert.get("bottleneck", {}).get("exact", True)),
        sum_squared_m2=sum_sq,
        sum_distance_m=sum_d,
    )
