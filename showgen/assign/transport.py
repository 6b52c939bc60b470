"""Exact assignment when one side is a few groups of coinciding points: a transportation
problem, solved by successive shortest paths on the groups.

Seen from a vertical display plane, the takeoff layers (and the landing approach, their
mirror) are about 2 sqrt(N) points, each held by a launch column's sqrt(N)/2 drones: the
N x N assignment is the G x N transportation problem "source g (a group) sends its m_g
drones, each goal takes one". Its optimum is degenerate (whole display columns tie), which
is what stalls a LAP solver on the N x N graph; here ties are what moves many drones at once.

The method (primal-dual successive shortest paths, with the goals folded into the arcs):

- Group potentials u_g; every goal j sits with a group minimising c_gj - u_g, so
  v_j = c_{s(j) j} - u_{s(j)} and u_g + v_j <= c_gj holds for every pair, always.
- Groups hold too many goals (excess) or too few (deficit). Moving goal j from g to h
  costs c_hj - c_gj; D[g, h] = min over g's goals of that, so W = D + u_g - u_h >= 0 is
  a G x G graph of reduced arc lengths (kept up to date row by row as goals move).
- Dijkstra from the excess groups to the nearest deficit group; raising u by the distances
  (capped at the deficit's) keeps every goal's choice optimal and makes the path tight.
- Along the path, move as many goals as the excess, the deficit and every arc's ties allow
  (goals whose move costs exactly D[g, h]): one Dijkstra moves a whole tied column.
- The potentials start from the same problem on a sample of the goals (every 2nd along
  the Morton curve, supplies scaled), so the full-size problem starts nearly balanced.

Each member of a group then takes one of its goals; u, v are the duals of the N x N
assignment directly (no Bellman–Ford), checked by the caller over all N^2 pairs.
"""

from __future__ import annotations

import numpy as np

from showgen.assign.multiscale import PointGroups, morton_order

TIE_TOL = 1e-12  # move costs this close (normalised units, costs ~1) count as tied
COARSE_MIN = 500  # goals at or below this: solved from zero potentials
COARSE_FACTOR = 2  # one goal in 2 on each coarser level (measured at 16,000: 4 -> 2, 5.5 -> 3.4 s)
MAX_ENTRIES = 8_000_000  # G x N costs (held twice, 64 MB each); above it not used
MAX_GROUPS = 600  # a Dijkstra is G steps of G: beyond this the sparse solver is cheaper


class TransportError(RuntimeError):
    """The shortest-path search found no path to a deficit (a bug, or non-finite costs)."""


def usable(groups: PointGroups, n: int) -> bool:
    """Whether the grouped solver fits: real groups (G well below N), G x N in memory."""
    g = len(groups.counts)
    return g * 8 <= n and g <= MAX_GROUPS and g * n <= MAX_ENTRIES


def _scaled_supplies(m: np.ndarray, total: int) -> np.ndarray:
    """Integer supplies proportional to m summing to ``total`` (largest remainder)."""
    share = m * (total / m.sum())
    base = np.floor(share).astype(np.int64)
    short = total - int(base.sum())
    if short:
        base[np.argsort(base - share, kind="stable")[:short]] += 1
    return base


class _Transport:
    """The state of one transportation solve: costs c (G, n), supplies m (G,)."""

    def __init__(self, c: np.ndarray, m: np.ndarray, u: np.ndarray) -> None:
        self.c = c
        self.ct = np.ascontiguousarray(c.T)  # (n, G): a group's goals' rows are contiguous
        self.m = m
        self.u = u.astype(float).copy()
        g = len(m)
        self.of = np.argmin(c - self.u[:, None], axis=0)  # each goal's group
        self.held = [np.nonzero(self.of == k)[0] for k in range(g)]
        self.excess = np.array([len(h) for h in self.held], dtype=np.int64) - m
        self.d = np.empty((g, g))
        for k in range(g):
            self._row(k)
        self.dijkstras = 0
        self.moved = 0

    def _row(self, k: int) -> None:
        """D[k, :] = min over k's goals of c[:, j] - c[k, j] (+inf with no goals)."""
        j = self.held[k]
        if len(j) == 0:
            self.d[k] = np.inf
        else:
            block = self.ct[j]
            self.d[k] = (block - block[:, k : k + 1]).min(axis=0)
        self.d[k, k] = 0.0

    def _shortest(self) -> tuple[np.ndarray, np.ndarray]:
        """Dijkstra over W = D + u_g - u_h from every excess group: (distances, predecessors)."""
        g = len(self.m)
        w = self.d + self.u[:, None] - self.u[None, :]
        np.maximum(w, 0.0, out=w)  # rounding: W >= 0 in exact arithmetic
        dist = np.where(self.excess > 0, 0.0, np.inf)
        pred = np.full(g, -1, dtype=np.int64)
        open_dist = dist.copy()  # +inf once done
        done = np.zeros(g, dtype=bool)
        for _ in range(g):
            k = int(np.argmin(open_dist))
            if not np.isfinite(open_dist[k]):
                break
            open_dist[k] = np.inf
            done[k] = True
            nd = dist[k] + w[k]
            better = (nd < dist) & ~done
            dist[better] = nd[better]
            open_dist[better] = nd[better]
            pred[better] = k
        return dist, pred

    def _move(self, a: int, b: int, want: int) -> int:
        """Move up to ``want`` of a's goals whose move to b costs D[a, b] (ties within
        ``TIE_TOL``); returns how many moved."""
        j = self.held[a]
        tied = np.nonzero(self.c[b, j] - self.c[a, j] <= self.d[a, b] + TIE_TOL)[0][:want]
        if len(tied) == 0:
            return 0
        go = j[tied]
        self.of[go] = b
        self.held[a] = np.delete(j, tied)
        self.held[b] = np.sort(np.concatenate([self.held[b], go]))
        return len(go)

    def _ties(self, a: int, b: int) -> int:
        j = self.held[a]
        return int(np.count_nonzero(self.c[b, j] - self.c[a, j] <= self.d[a, b] + TIE_TOL))

    def solve(self) -> None:
        """Shortest paths from the excess groups; raise u by the distances (every arc of the
        shortest-path forest is then tight, every other stays >= 0); move goals along the
        forest to every deficit it reaches; repeat until balanced."""
        while (self.excess > 0).any():
            dist, pred = self._shortest()
            self.dijkstras += 1
            deficits = np.nonzero((self.excess < 0) & np.isfinite(dist))[0]
            if len(deficits) == 0:
                raise TransportError("no path from an excess group to a deficit group")
            cap = float(dist[deficits].max())
            self.u += np.minimum(dist, cap)  # inf -> cap: arcs out of unreached groups stay >= 0
            changed: set[int] = set()
            spent: set[tuple[int, int]] = set()
            for t in deficits[np.argsort(dist[deficits], kind="stable")]:
                path = [int(t)]
                while pred[path[-1]] >= 0:
                    path.append(int(pred[path[-1]]))
                path.reverse()  # an excess group ... t
                if self.excess[path[0]] <= 0:
                    continue
                arcs = list(zip(path[:-1], path[1:], strict=True))
                amount = min(int(self.excess[path[0]]), int(-self.excess[t]))
                for a, b in arcs:
                    if (a, b) in spent:
                        amount = 0
                    if amount <= 0:
                        break
                    tied = self._ties(a, b)
                    if tied == 0:
                        spent.add((a, b))  # no goal left on this tight arc this round
                    amount = min(amount, tied)
                if amount <= 0:
                    continue
                for a, b in arcs:
                    # a path is simple: a receives before it gives, and only tied goals move on
                    moved = self._move(a, b, amount)
                    assert moved == amount
                self.excess[path[0]] -= amount
                self.excess[t] += amount
                self.moved += amount * len(arcs)
                changed.update(path)
            for k in changed:
                self._row(k)


def solve_grouped(
    groups: PointGroups, q: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Exact min sum |p_i - q_x[i]|^2 where the starts p are ``groups`` (coinciding points).

    Returns (x, u, v, facts): x[i] the goal of start i, duals with u_i + v_j <= c_ij for
    every pair and equality on x, and solver facts for the certificate.
    """
    n = len(q)
    pts, m = groups.points, groups.counts.astype(np.int64)
    order = morton_order(q)
    sizes = [n]
    while sizes[-1] // COARSE_FACTOR >= max(COARSE_MIN, 4 * len(m)):
        sizes.append(sizes[-1] // COARSE_FACTOR)
    u = np.zeros(len(m))
    facts: dict = {"groups": int(len(m)), "levels": []}
    for size in reversed(sizes):
        sample = order[:: n // size][:size] if size < n else np.arange(n)
        qs = q[sample]
        c = (
            np.einsum("ij,ij->i", pts, pts)[:, None]
            + np.einsum("ij,ij->i", qs, qs)[None, :]
            - 2.0 * pts @ qs.T
        )
        c = np.maximum(c, 0.0)
        state = _Transport(c, m if size == n else _scaled_supplies(m, size), u)
        start_excess = int(state.excess[state.excess > 0].sum())
        state.solve()
        u = state.u
        facts["levels"].append(
            {"n": size, "start_excess": start_excess, "dijkstras": state.dijkstras}
        )
    x = np.empty(n, dtype=np.int64)
    for k in range(len(m)):
        x[groups.members[groups.offsets[k] : groups.offsets[k + 1]]] = state.held[k]
    of = state.of
    v = c[of, np.arange(n)] - u[of]
    return x, u[groups.of], v, facts
