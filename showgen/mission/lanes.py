"""The autopilot model of ``kinematics``, vectorised across drones ("lanes").

Every function here computes, for arrays of legs at once, exactly what its scalar
counterpart in ``kinematics`` computes for one leg: the same IEEE operations in the same
order, so the results are bit-identical (``tests/test_mission_lanes.py`` holds them to it).
That is what lets the fleet builder (``fleet``) produce the very items the per-drone builder
produces, thousands of times faster.

``solve_speed`` runs scipy's Brent root finder (``scipy.optimize.brentq``, Brent 1973 as
scipy implements it) step for step on every lane at once: the same bracketing, inverse
quadratic / secant step and bisection rules, so each lane stops on the same float.
"""

from __future__ import annotations

import numpy as np

from .kinematics import MIN_SPEED_MS

#: Pieces shorter than this are skipped (as in ``kinematics.leg_profile``).
_TINY = 1e-12
#: scipy.optimize.brentq's default iteration cap.
BRENTQ_MAXITER = 100


def _f(x: np.ndarray | float) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def leg_profile(
    u: np.ndarray, v: np.ndarray, length: np.ndarray, accel: np.ndarray, b_end_sq: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``kinematics.leg_profile`` for M legs at once.

    Returns (ds, va, vb, time_s, exit speed): ds, va, vb are (M, 4) pieces in order, a piece
    whose ds is 0 is absent (the scalar version leaves it out); time_s and exit are (M,).
    """
    u, v, big_l, accel, b_end_sq = np.broadcast_arrays(
        _f(u), _f(v), _f(length), _f(accel), _f(b_end_sq)
    )
    a2 = 2.0 * accel
    u2, v2 = u * u, v * v
    with np.errstate(divide="ignore", invalid="ignore"):
        s_f = np.where(a2 > 0, np.abs(v2 - u2) / np.where(a2 > 0, a2, 1.0), 0.0)
    slope_f = np.where(v2 > u2, a2, -a2)
    top = b_end_sq + a2 * big_l
    s_mid = np.where(s_f < big_l, s_f, big_l)
    g0 = u2 - top
    g1 = (u2 + slope_f * s_mid) - (top - a2 * s_mid)
    has1 = (s_mid > 0.0) & (g0 * g1 < 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        p1 = np.where(has1, s_mid * g0 / np.where(has1, g0 - g1, 1.0), 0.0)
    has2 = (s_mid > 0.0) & (s_mid < big_l)
    h0 = v2 - (top - a2 * s_mid)
    h1 = v2 - b_end_sq
    has3 = (s_mid < big_l) & (h0 * h1 < 0.0)  # also from s_mid = 0 (kinematics.leg_profile)
    with np.errstate(divide="ignore", invalid="ignore"):
        p3 = np.where(has3, s_mid + (big_l - s_mid) * h0 / np.where(has3, h0 - h1, 1.0), 0.0)
    # the points 0, [p1], [s_mid], [p3], L and their speeds
    pts = [np.zeros_like(big_l), p1, s_mid, p3, big_l]
    valid = [np.ones(big_l.shape, bool), has1, has2, has3, np.ones(big_l.shape, bool)]
    speeds = []
    for s in pts:
        f = np.where(s >= s_f, v2, u2 + slope_f * s)
        b = top - a2 * s
        m = np.where(f < b, f, b)
        speeds.append(np.sqrt(np.where(m > 0.0, m, 0.0)))
    prev_s, prev_v = pts[0], speeds[0]
    total = np.zeros_like(big_l)
    ds_out = np.zeros(big_l.shape + (4,))
    va_out = np.zeros(big_l.shape + (4,))
    vb_out = np.zeros(big_l.shape + (4,))
    for j in range(1, 5):
        ds = pts[j] - prev_s
        use = valid[j] & (ds > _TINY)
        va, vb = prev_v, speeds[j]
        den = va + vb
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = np.where(den > 0.0, 2.0 * ds / np.where(den > 0.0, den, 1.0), np.inf)
        total = np.where(use, total + dt, total)
        ds_out[..., j - 1] = np.where(use, ds, 0.0)
        va_out[..., j - 1] = va
        vb_out[..., j - 1] = vb
        prev_s = np.where(valid[j], pts[j], prev_s)
        prev_v = np.where(valid[j], speeds[j], prev_v)
    exit_v = speeds[4]
    # entered too fast to brake at the limit: one even braking piece (kinematics.leg_profile)
    drop = u2 > top
    if drop.any():
        vb = np.sqrt(np.where(b_end_sq > 0.0, b_end_sq, 0.0))
        one = drop & (big_l > 1e-12)
        ds_out[drop] = 0.0
        ds_out[..., 0] = np.where(one, big_l, ds_out[..., 0])
        va_out[..., 0] = np.where(drop, u, va_out[..., 0])
        vb_out[..., 0] = np.where(drop, vb, vb_out[..., 0])
        with np.errstate(divide="ignore", invalid="ignore"):
            t_even = 2.0 * big_l / (u + vb)
        total = np.where(one, t_even, np.where(drop, 0.0, total))
        exit_v = np.where(drop, vb, exit_v)
    return ds_out, va_out, vb_out, total, exit_v


def leg_time(
    u: np.ndarray, v: np.ndarray, length: np.ndarray, accel: np.ndarray, b_end_sq: np.ndarray
) -> np.ndarray:
    """``leg_profile``'s time only (the speed solver's inner loop): the same operations on
    the same values, without the pieces, so the same floats in about half the time."""
    u, v, big_l, accel, b_end_sq = np.broadcast_arrays(
        _f(u), _f(v), _f(length), _f(accel), _f(b_end_sq)
    )
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        a2 = 2.0 * accel
        u2 = u * u
        v2 = v * v
        pos = a2 > 0
        s_f = np.abs(v2 - u2) / a2
        if not pos.all():
            s_f[~pos] = 0.0
        slope_f = np.where(v2 > u2, a2, -a2)
        top = b_end_sq + a2 * big_l
        s_mid = np.where(s_f < big_l, s_f, big_l)
        am = a2 * s_mid
        rest = top - am
        g0 = u2 - top
        g1 = (u2 + slope_f * s_mid) - rest
        mid_pos = s_mid > 0.0
        has1 = mid_pos & (g0 * g1 < 0.0)
        p1 = s_mid * g0 / (g0 - g1)
        lt = s_mid < big_l
        has2 = mid_pos & lt
        h0 = v2 - rest
        h1 = v2 - b_end_sq
        has3 = lt & (h0 * h1 < 0.0)
        p3 = s_mid + (big_l - s_mid) * h0 / (h0 - h1)

        def speed(s: np.ndarray) -> np.ndarray:
            f = np.where(s >= s_f, v2, u2 + slope_f * s)
            b = top - a2 * s
            m = np.where(f < b, f, b)
            m[~(m > 0.0)] = 0.0
            return np.sqrt(m)

        zero = np.zeros_like(big_l)
        prev_s, prev_v = zero, speed(zero)
        total = zero.copy()
        for pt, valid in ((p1, has1), (s_mid, has2), (p3, has3), (big_l, None)):
            sp = speed(pt)
            ds = pt - prev_s
            den = prev_v + sp
            dt = 2.0 * ds / den
            dt[~(den > 0.0)] = np.inf
            use = ds > _TINY
            if valid is not None:
                use &= valid
                prev_s = np.where(valid, pt, prev_s)
                prev_v = np.where(valid, sp, prev_v)
            total = np.where(use, total + dt, total)
        drop = u2 > top
        if drop.any():
            vb = np.sqrt(np.where(b_end_sq > 0.0, b_end_sq, 0.0))
            t_even = 2.0 * big_l / (u + vb)
            total = np.where(drop & (big_l > 1e-12), t_even, np.where(drop, 0.0, total))
    return total


def _brentq(
    fn, xa: np.ndarray, xb: np.ndarray, fa: np.ndarray, fb: np.ndarray, xtol: float, rtol: float
) -> np.ndarray:
    """scipy's brentq on every lane; ``fn(x, idx)`` evaluates lanes ``idx`` at ``x``.

    ``fa``/``fb`` are f at the bracket ends, of opposite signs on every lane.
    """
    xpre, xcur = xa.copy(), xb.copy()
    fpre, fcur = fa.copy(), fb.copy()
    xblk = np.zeros_like(xa)
    fblk = np.zeros_like(xa)
    spre = np.zeros_like(xa)
    scur = np.zeros_like(xa)
    out = np.full_like(xa, np.nan)
    # brentq returns an end of the bracket where f is exactly 0
    done = (fpre == 0) | (fcur == 0)
    out[fpre == 0] = xpre[fpre == 0]
    m = (fpre != 0) & (fcur == 0)
    out[m] = xcur[m]
    act = np.flatnonzero(~done)
    for _ in range(BRENTQ_MAXITER):
        if len(act) == 0:
            break
        xp, xc, xk = xpre[act], xcur[act], xblk[act]
        fp, fc, fk = fpre[act], fcur[act], fblk[act]
        sp, sc = spre[act], scur[act]
        flip = fp * fc < 0
        xk = np.where(flip, xp, xk)
        fk = np.where(flip, fp, fk)
        sp = np.where(flip, xc - xp, sp)
        sc = np.where(flip, xc - xp, sc)
        swap = np.abs(fk) < np.abs(fc)
        xp, xc, xk = np.where(swap, xc, xp), np.where(swap, xk, xc), np.where(swap, xc, xk)
        fp, fc, fk = np.where(swap, fc, fp), np.where(swap, fk, fc), np.where(swap, fc, fk)
        delta = (xtol + rtol * np.abs(xc)) / 2
        sbis = (xk - xc) / 2
        conv = (fc == 0) | (np.abs(sbis) < delta)
        out[act[conv]] = xc[conv]
        try_step = (np.abs(sp) > delta) & (np.abs(fc) < np.abs(fp)) & ~conv
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            interp = -fc * (xc - xp) / (fc - fp)
            dpre = (fp - fc) / (xp - xc)
            dblk = (fk - fc) / (xk - xc)
            extra = -fc * (fk * dblk - fp * dpre) / (dblk * dpre * (fk - fp))
        stry = np.where(xp == xk, interp, extra)
        good = try_step & (2 * np.abs(stry) < np.minimum(np.abs(sp), 3 * np.abs(sbis) - delta))
        sp_new = np.where(good, sc, sbis)
        sc_new = np.where(good, stry, sbis)
        xp, fp = xc, fc
        step = np.where(np.abs(sc_new) > delta, sc_new, np.where(sbis > 0, delta, -delta))
        xc = xc + step
        keep = ~conv
        act = act[keep]
        xpre[act], xcur[act], xblk[act] = xp[keep], xc[keep], xk[keep]
        fpre[act], fblk[act] = fp[keep], fk[keep]
        spre[act], scur[act] = sp_new[keep], sc_new[keep]
        if len(act):
            fcur[act] = fn(xcur[act], act)
    if len(act):
        raise RuntimeError(f"speed solve did not converge on {len(act)} legs")
    return out


def solve_speed(
    u: np.ndarray,
    target_s: np.ndarray,
    length: np.ndarray,
    accel: np.ndarray,
    b_end_sq: np.ndarray,
    v_max: np.ndarray,
    v_min: np.ndarray | float = MIN_SPEED_MS,
) -> np.ndarray:
    """``kinematics.solve_speed`` for M legs at once (bit-identical results)."""
    u, target_s, length, accel, b_end_sq, v_max, v_min = (
        a.copy()
        for a in np.broadcast_arrays(
            _f(u), _f(target_s), _f(length), _f(accel), _f(b_end_sq), _f(v_max), _f(v_min)
        )
    )
    v_lo = np.minimum(v_min, v_max)
    t_hi = leg_time(u, v_max, length, accel, b_end_sq)
    t_lo = leg_time(u, v_lo, length, accel, b_end_sq)
    out = np.where(t_hi >= target_s, v_max, np.where(t_lo <= target_s, v_lo, np.nan))
    idx = np.flatnonzero(np.isnan(out))
    if len(idx):

        def fn(x: np.ndarray, lanes: np.ndarray) -> np.ndarray:
            j = idx[lanes]
            return leg_time(u[j], x, length[j], accel[j], b_end_sq[j]) - target_s[j]

        fa = t_lo[idx] - target_s[idx]
        fb = t_hi[idx] - target_s[idx]
        out[idx] = _brentq(fn, v_lo[idx], v_max[idx], fa, fb, 1e-10, 1e-12)
    return out
