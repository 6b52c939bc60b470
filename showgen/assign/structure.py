"""Exact structure of the squared-distance assignment: normalisation, dimension, the 1-D sort.

For c_ij = |p_i - q_j|^2 the optimal assignment only depends on the inner products
p~_i . q~_j of the centred sets (translation drops out, the squared norms are row and
column constants), and uniform scaling of either set does not change it. The inner
product only sees the coordinates the two point clouds share: with A, B orthonormal
bases of the spans of the centred sets and K = A^T B = U S W^T,
p~ . q~ = (sqrt(S) U^T A^T p~) . (sqrt(S) W^T B^T q~), an exact reduction to rank(K)
dimensions. A flat launch grid (z constant) to a vertical display plane has rank 1: the
optimum is a sort along the display's horizontal axis, with a closed-form dual.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RANK_REL_TOL = 1e-10  # singular values below this fraction of the largest count as zero


@dataclass(frozen=True)
class SquaredFrame:
    """A squared-cost instance rewritten exactly in its shared, normalised coordinates.

    ``p``, ``q`` are (N, rank), centred and of unit RMS norm; for every pair
    |start_i - goal_j|^2 = a_i + b_j + scale * (|p_i - q_j|^2 - |p_i|^2 - |q_j|^2),
    so the same assignment is optimal for both costs (exactly when the dropped singular
    values are zero; ``dropped`` is the largest one dropped, relative to the largest kept).
    """

    p: np.ndarray
    q: np.ndarray
    rank: int
    scale: float  # m^2: centred start . centred goal = scale * (p . q)
    a: np.ndarray  # (N,) m^2 row constants
    b: np.ndarray  # (N,) m^2 column constants
    dropped: float

    def original_duals(self, u_hat: np.ndarray, v_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Duals of |p - q|^2 in this frame -> duals of the original cost in m^2."""
        u = self.a + self.scale * (u_hat - np.einsum("ij,ij->i", self.p, self.p))
        v = self.b + self.scale * (v_hat - np.einsum("ij,ij->i", self.q, self.q))
        return u, v


def _basis(x: np.ndarray) -> tuple[np.ndarray, float]:
    """Orthonormal basis (d, r) of the span of the rows of x, and the largest dropped ratio."""
    if len(x) == 0:
        return np.zeros((x.shape[1], 0)), 0.0
    _, s, vt = np.linalg.svd(x, full_matrices=False)
    if s.size == 0 or s[0] == 0.0:
        return np.zeros((x.shape[1], 0)), 0.0
    keep = s > RANK_REL_TOL * s[0]
    dropped = float(s[~keep].max() / s[0]) if (~keep).any() else 0.0
    return vt[keep].T, dropped


def squared_frame(start: np.ndarray, goal: np.ndarray, reduce: bool = True) -> SquaredFrame:
    """Centre, reduce to the shared coordinates (if ``reduce``) and normalise both sets."""
    mu_p, mu_q = start.mean(axis=0), goal.mean(axis=0)
    pc, qc = start - mu_p, goal - mu_q
    delta = mu_p - mu_q
    a = np.einsum("ij,ij->i", pc + delta, pc + delta)
    b = np.einsum("ij,ij->i", qc, qc) - 2.0 * qc @ delta
    if reduce:
        basis_p, dp = _basis(pc)
        basis_q, dq = _basis(qc)
        k = basis_p.T @ basis_q
        if k.size == 0:
            rank, dk = 0, 0.0
        else:
            uk, sk, wkt = np.linalg.svd(k, full_matrices=False)
            keep = sk > RANK_REL_TOL * max(sk[0], 1e-300)
            rank = int(keep.sum())
            dk = float(sk[~keep].max() / sk[0]) if (~keep).any() and sk[0] > 0 else 0.0
        if rank == 0:
            z = np.zeros((len(start), 0))
            return SquaredFrame(z, z.copy(), 0, 0.0, a, b, max(dp, dq, dk))
        root = np.sqrt(sk[:rank])
        p = (pc @ basis_p @ uk[:, :rank]) * root
        q = (qc @ basis_q @ wkt[:rank].T) * root
        dropped = max(dp, dq, dk)
    else:
        p, q, dropped = pc, qc, 0.0
    sp = float(np.sqrt(np.mean(np.einsum("ij,ij->i", p, p))))
    sq = float(np.sqrt(np.mean(np.einsum("ij,ij->i", q, q))))
    if sp == 0.0 or sq == 0.0:
        z = np.zeros((len(start), 0))
        return SquaredFrame(z, z.copy(), 0, 0.0, a, b, dropped)
    return SquaredFrame(p / sp, q / sq, p.shape[1], sp * sq, a, b, dropped)


def sort_assignment(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact 1-D squared-cost assignment (x_i - y_j)^2: match in sorted order.

    Returns (assignment, u, v) with the closed-form dual of the sorted (Monge) problem:
    with both sorted, v_k = y_k^2 - 2 sum_{m<=k} x_m (y_m - y_{m-1}) and u_k = c_kk - v_k;
    then u_i + v_j <= (x_i - y_j)^2 for every pair, with equality on the matched ones.
    """
    ox = np.argsort(x, kind="stable")
    oy = np.argsort(y, kind="stable")
    xs, ys = x[ox], y[oy]
    dy = np.diff(ys, prepend=ys[:1])
    g_v = -np.cumsum(xs * dy)  # dual of the inner-product cost -x_i y_j
    g_u = -xs * ys - g_v
    assignment = np.empty(len(x), dtype=np.int64)
    assignment[ox] = oy
    u = np.empty(len(x))
    v = np.empty(len(y))
    u[ox] = xs * xs + 2.0 * g_u
    v[oy] = ys * ys + 2.0 * g_v
    return assignment, u, v
