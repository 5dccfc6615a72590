"""The paper's f for a whole population in one compiled call (numba).

For B parameter sets at fixed touches: collapse every chain (:mod:`calib.kinematics.fastfk`), probe
centres with the joint terms computed once, then per individual the best sphere centres
(algebraic Kasa start, then Gauss-Newton on the geometric distances; a shared radius by Schur
complement), the fixed points (mean of their tips) and the calibrated lengths at those
centres; f = RMS of all those residuals.

Work per individual: its tips are computed with the loop over touches vectorised (the joint
terms -- cos, sin of the touches' angles -- once for the whole population), then its fits run
on one thread: each sphere's tips, relative to their mean, are copied once into a contiguous
block, so that every Gauss-Newton pass computes its per-touch terms (distance, unit vector,
residual: the square roots and divisions) in a vectorised loop, then sums them in touch
order with every sum in registers. Each individual's result depends only on its own
parameters (not on B or its position), and the arithmetic is the scalar algorithm's.

:class:`PopulationEvaluator` holds the problem's fixed arrays and the work arrays;
:class:`calib.solvers.population.PopulationObjective` uses it, so every population method sees the
same f bit for bit.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..kinematics import fastfk
from ..kinematics.fastfk import N_SEG

#: the per-individual sphere fit (passes, tol): at most 8 Gauss-Newton passes after the
#: algebraic start, a lane stopping once its next step would change f by < 1e-16 relative
#: (f within a few 1e-16 of the converged fit; benchmarks/sphere_fit_passes.py measures it)
FIT = (8, 1e-16)
#: the fit as it was before (4 steps and a final evaluation, no convergence test)
FIT_FIXED_4 = (5, -1.0)


# ------------------------------------------------------------------------------- helpers
@nb.njit(cache=True, inline="always")
def _solve3(a00, a01, a02, a11, a12, a22, r0, r1, r2):
    """x = A^-1 r for symmetric A (cofactors); (0, 0, 0) if singular."""
    c00 = a11 * a22 - a12 * a12
    c01 = a12 * a02 - a01 * a22
    c02 = a01 * a12 - a11 * a02
    det = a00 * c00 + a01 * c01 + a02 * c02
    if det == 0.0 or not np.isfinite(det):
        return 0.0, 0.0, 0.0
    c10 = a02 * a12 - a01 * a22
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c20 = a01 * a12 - a02 * a11
    c21 = a02 * a01 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    return ((c00 * r0 + c10 * r1 + c20 * r2) / det,
            (c01 * r0 + c11 * r1 + c21 * r2) / det,
            (c02 * r0 + c12 * r1 + c22 * r2) / det)


@nb.njit(cache=True)
def _solve4(A, x):
    """In place: x <- A^-1 x for a 4x4 A (Gaussian elimination, partial pivoting; A is
    destroyed); x <- 0 if singular."""
    for c in range(4):
        p = c
        for r in range(c + 1, 4):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if A[p, c] == 0.0:
            x[:] = 0.0
            return
        if p != c:
            for k in range(4):
                A[c, k], A[p, k] = A[p, k], A[c, k]
            x[c], x[p] = x[p], x[c]
        for r in range(c + 1, 4):
            f = A[r, c] / A[c, c]
            for k in range(c, 4):
                A[r, k] -= f * A[c, k]
            x[r] -= f * x[c]
    for c in range(3, -1, -1):
        s = x[c]
        for k in range(c + 1, 4):
            s -= A[c, k] * x[k]
        x[c] = s / A[c, c]


# -------------------------------------------------------------------------- sphere fits
# The fits index the caller's arrays (T[b, row, a], cen[b, k, a], ...) instead of taking
# sub-array views: a view costs reference-count updates, which at ~40 touches per sphere were
# a large part of an individual's fit.
@nb.njit(cache=True)
def _kasa(T, b, srows, i0, i1, k, mean, M, x4, X):
    """Sphere k of individual b, touches T[b, srows[i0:i1]]: mean[k] and the algebraic (Kasa)
    centre relative to the mean, |x|^2 = 2 c.x + e. Returns (c0, c1, c2, sqrt(e + |c|^2));
    X[k] (3, >= n) gets the tips relative to the mean, contiguous (the passes read them)."""
    n = i1 - i0
    s0 = s1 = s2 = 0.0
    for ii in range(i0, i1):
        row = srows[ii]
        s0 += T[b, row, 0]
        s1 += T[b, row, 1]
        s2 += T[b, row, 2]
    m0, m1, m2 = s0 / n, s1 / n, s2 / n
    mean[k, 0], mean[k, 1], mean[k, 2] = m0, m1, m2
    for ii in range(n):
        row = srows[i0 + ii]
        X[k, 0, ii] = T[b, row, 0] - m0
        X[k, 1, ii] = T[b, row, 1] - m1
        X[k, 2, ii] = T[b, row, 2] - m2
    a00 = a01 = a02 = a11 = a12 = a22 = a0 = a1 = a2 = v0 = v1 = v2 = v3 = 0.0
    for ii in range(n):
        x0 = X[k, 0, ii]
        x1 = X[k, 1, ii]
        x2 = X[k, 2, ii]
        y0, y1, y2 = 2.0 * x0, 2.0 * x1, 2.0 * x2
        rhs = x0 * x0 + x1 * x1 + x2 * x2
        a00 += y0 * y0
        a01 += y0 * y1
        a02 += y0 * y2
        a11 += y1 * y1
        a12 += y1 * y2
        a22 += y2 * y2
        a0 += y0
        a1 += y1
        a2 += y2
        v0 += y0 * rhs
        v1 += y1 * rhs
        v2 += y2 * rhs
        v3 += rhs
    M[0, 0], M[0, 1], M[0, 2], M[0, 3] = a00, a01, a02, a0
    M[1, 0], M[1, 1], M[1, 2], M[1, 3] = a01, a11, a12, a1
    M[2, 0], M[2, 1], M[2, 2], M[2, 3] = a02, a12, a22, a2
    M[3, 0], M[3, 1], M[3, 2], M[3, 3] = a0, a1, a2, float(n)
    x4[0], x4[1], x4[2], x4[3] = v0, v1, v2, v3
    _solve4(M, x4)
    rk2 = x4[3] + x4[0] ** 2 + x4[1] ** 2 + x4[2] ** 2
    return x4[0], x4[1], x4[2], np.sqrt(max(rk2, 0.0))


@nb.njit(cache=True)
def _normal_equations(X, k, n, cen, b, rk, g, W):
    """At centre cen[b, k] (relative to the mean) of sphere k whose n touches, relative to
    the mean, are X[k, :, :n]: g[k] = (A00 A01 A02 A11 A12 A22, sum n, sum n res, sum res^2,
    sum res) with n the unit vector from the centre to each touch. Two loops: the per-touch
    terms (vectorised: sqrt and division for many touches at once) into W (4, n), then the
    sums in touch order."""
    c0, c1, c2 = cen[b, k, 0], cen[b, k, 1], cen[b, k, 2]
    for ii in range(n):
        d0 = X[k, 0, ii] - c0
        d1 = X[k, 1, ii] - c1
        d2 = X[k, 2, ii] - c2
        dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        inv = 1.0 / max(dist, 1e-300)
        W[0, ii] = d0 * inv
        W[1, ii] = d1 * inv
        W[2, ii] = d2 * inv
        W[3, ii] = dist - rk
    a00 = a01 = a02 = a11 = a12 = a22 = b0 = b1 = b2 = h0 = h1 = h2 = ss = hr = 0.0
    for ii in range(n):
        n0, n1, n2, res = W[0, ii], W[1, ii], W[2, ii], W[3, ii]
        a00 += n0 * n0
        a01 += n0 * n1
        a02 += n0 * n2
        a11 += n1 * n1
        a12 += n1 * n2
        a22 += n2 * n2
        b0 += n0
        b1 += n1
        b2 += n2
        h0 += n0 * res
        h1 += n1 * res
        h2 += n2 * res
        ss += res * res
        hr += res
    g[k, 0], g[k, 1], g[k, 2], g[k, 3], g[k, 4], g[k, 5] = a00, a01, a02, a11, a12, a22
    g[k, 6], g[k, 7], g[k, 8], g[k, 9], g[k, 10] = b0, b1, b2, h0, h1
    g[k, 11], g[k, 12], g[k, 13] = h2, ss, hr


@nb.njit(cache=True, inline="always")
def _solve_g(g, k, r0, r1, r2):
    """:func:`_solve3` with the normal matrix of sphere k (g[k, 0:6]) and right side r."""
    return _solve3(g[k, 0], g[k, 1], g[k, 2], g[k, 3], g[k, 4], g[k, 5], r0, r1, r2)


@nb.njit(cache=True)
def _radius_step(g, S, nsum, hr):
    """The shared radius's Gauss-Newton step (Schur complement of the centre blocks)."""
    schur = nsum
    rhs = hr
    for k in range(S):
        ab0, ab1, ab2 = _solve_g(g, k, g[k, 6], g[k, 7], g[k, 8])
        ah0, ah1, ah2 = _solve_g(g, k, g[k, 9], g[k, 10], g[k, 11])
        schur -= g[k, 6] * ab0 + g[k, 7] * ab1 + g[k, 8] * ab2
        rhs -= g[k, 6] * ah0 + g[k, 7] * ah1 + g[k, 8] * ah2
    return rhs / schur if schur > 0 else 0.0


@nb.njit(cache=True)
def _fit_one(T, b, srows, sstarts, radii, fit_radius, fit, cen, work):
    """Best centres cen[b] (S, 3) (absolute) and radius of individual b's tips T[b] (N, 3);
    returns (sum of squared sphere residuals, radius used (the shared one if fitted)).

    Algebraic start, then at most ``passes`` Gauss-Newton passes, each evaluating the
    residuals at the current centres; the fit stops at the pass whose step would change f by
    less than ``tol`` relative (sum_k n_k |dc_k|^2 <= 2 tol ss bounds that change;
    ``tol < 0``: always ``passes`` passes, i.e. passes - 1 steps and a final evaluation).
    """
    passes, tol = fit
    mean, g, M, x4, X, W = work
    S = radii.shape[0]
    nsum = float(sstarts[S] - sstarts[0])
    rsum = 0.0
    for k in range(S):
        c0, c1, c2, rk = _kasa(T, b, srows, sstarts[k], sstarts[k + 1], k, mean, M, x4, X)
        cen[b, k, 0], cen[b, k, 1], cen[b, k, 2] = c0, c1, c2
        rsum += rk * (sstarts[k + 1] - sstarts[k])
    r = rsum / nsum if fit_radius else 0.0
    ss = 0.0
    for it in range(passes):
        ss = 0.0
        hr = 0.0
        for k in range(S):
            _normal_equations(X, k, sstarts[k + 1] - sstarts[k], cen, b,
                              r if fit_radius else radii[k], g, W)
            ss += g[k, 12]
            hr += g[k, 13]
        dr = _radius_step(g, S, nsum, hr) if fit_radius else 0.0
        move = nsum * dr * dr
        for k in range(S):
            ah0, ah1, ah2 = _solve_g(g, k, g[k, 9], g[k, 10], g[k, 11])
            if fit_radius:
                ab0, ab1, ab2 = _solve_g(g, k, g[k, 6], g[k, 7], g[k, 8])
                ah0, ah1, ah2 = ah0 - ab0 * dr, ah1 - ab1 * dr, ah2 - ab2 * dr
            g[k, 9], g[k, 10], g[k, 11] = ah0, ah1, ah2  # the step
            move += (sstarts[k + 1] - sstarts[k]) * (ah0 * ah0 + ah1 * ah1 + ah2 * ah2)
        if it == passes - 1 or move <= 2.0 * tol * ss:
            break
        for k in range(S):
            cen[b, k, 0] += g[k, 9]
            cen[b, k, 1] += g[k, 10]
            cen[b, k, 2] += g[k, 11]
        r += dr
    for k in range(S):
        for a in range(3):
            cen[b, k, a] += mean[k, a]
    return ss, r


@nb.njit(cache=True)
def _points_lengths(T, b, prows, pstarts, lpairs, lvals, cen, pts):
    """Fixed points of individual b (mean of their tips, into pts[b] (Q, 3)) and calibrated
    lengths between its absolute centres cen[b] (S, 3) and points (an end k >= S is point
    k - S): the sum of their squared residuals."""
    ss = 0.0
    for q in range(pstarts.shape[0] - 1):
        i0, i1 = pstarts[q], pstarts[q + 1]
        for a in range(3):
            s = 0.0
            for ii in range(i0, i1):
                s += T[b, prows[ii], a]
            pts[b, q, a] = s / (i1 - i0)
            for ii in range(i0, i1):
                e = T[b, prows[ii], a] - pts[b, q, a]
                ss += e * e
    S = cen.shape[1]
    for m in range(lvals.shape[0]):
        ka, kb = lpairs[m, 0], lpairs[m, 1]
        if ka < S and kb < S:
            e0 = cen[b, ka, 0] - cen[b, kb, 0]
            e1 = cen[b, ka, 1] - cen[b, kb, 1]
            e2 = cen[b, ka, 2] - cen[b, kb, 2]
        else:
            xa = cen[b, ka] if ka < S else pts[b, ka - S]
            xb = cen[b, kb] if kb < S else pts[b, kb - S]
            e0 = xa[0] - xb[0]
            e1 = xa[1] - xb[1]
            e2 = xa[2] - xb[2]
        e = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2) - lvals[m]
        ss += e * e
    return ss


@nb.njit(cache=True)
def fit_population(tips, spheres, points, n_res, fit, cen, rad, pts, f):
    """Per individual b of tips (B, N, 3): centres cen (B, S, 3), radii rad (B, S), fixed
    points pts (B, Q, 3) and f (B,) [m] (RMS of every residual; inf if not finite)."""
    srows, sstarts, radii, fit_radius = spheres
    prows, pstarts, lpairs, lvals = points
    S = radii.shape[0]
    nmax = 0
    for k in range(S):
        nmax = max(nmax, sstarts[k + 1] - sstarts[k])
    work = (np.empty((S, 3)), np.empty((S, 14)), np.empty((4, 4)), np.empty(4),
            np.empty((S, 3, nmax)), np.empty((4, nmax)))
    for b in range(tips.shape[0]):
        ss, r = 0.0, 0.0
        if S:
            ss, r = _fit_one(tips, b, srows, sstarts, radii, fit_radius, fit, cen, work)
        for k in range(S):
            rad[b, k] = r if fit_radius else radii[k]
        ss += _points_lengths(tips, b, prows, pstarts, lpairs, lvals, cen, pts)
        fb = np.sqrt(ss / n_res)
        f[b] = fb if np.isfinite(fb) else np.inf


@nb.njit(cache=True)
def evaluate(chain, params_t, terms, spheres, points, n_res, fit, segs, tips, cen, rad, pts,
             f):
    """f of every individual: collapse, tips from the joint terms, fits (one call).

    chain: the packed chain arrays (kind, axis, const, tidx, tcoef, joint, scale);
    params_t (P, B) [SI]; terms: joint terms (c (3, N), s (3, N), d0 (N,));
    spheres: (rows, starts, radii, fit_radius) with the sphere touches' rows sorted by label,
    label k in rows[starts[k]:starts[k+1]]; points: (rows, starts, length_pairs (L, 2),
    length_values (L,)); n_res: residual count (the RMS denominator); fit: (passes, tol) of
    the sphere fit (:func:`_fit_one`). Out: segs (N_SEG, B), tips (B, N, 3), cen (B, S, 3),
    rad (B, S), pts (B, Q, 3), f (B,).
    """
    kind, axis, const, tidx, tcoef, joint, scale = chain
    fastfk.collapse_into(kind, axis, const, tidx, tcoef, joint, scale, params_t, segs)
    fastfk.tips_from_terms(segs, terms[0], terms[1], terms[2], tips)
    fit_population(tips, spheres, points, n_res, fit, cen, rad, pts, f)


class PopulationEvaluator:
    """The compiled f of one Problem for populations of up to ``capacity`` individuals.

    problem: a :class:`calib.problem.residuals.Problem` (chains without a fast FK kernel get their
    tips from ``model.tips`` and the same compiled fits); ``evaluate(params)`` for params
    (B, P) [SI] returns f (B,), centres (B, S, 3), radii (B, S), points (B, Q, 3) [m].
    """

    def __init__(self, problem, capacity: int, fit: tuple = FIT):
        p = problem
        self.problem = p
        self.fast = fastfk.is_fast(p.model.chain)
        pk = p.model.chain.packed
        self.chain = tuple(pk[k] for k in ("kind", "axis", "const", "tidx", "tcoef", "joint",
                                           "scale"))
        joints = np.ascontiguousarray(p.data.joints, dtype=float)
        N = joints.shape[0]
        self.terms = (np.empty((3, N)), np.empty((3, N)), np.empty(N))
        if self.fast:
            fastfk.joint_terms_into(joints, *self.terms)
        order = np.argsort(p.sphere_of_row, kind="stable")
        S, Q = len(p.sphere_labels), len(p.point_labels)
        scounts = np.bincount(p.sphere_of_row, minlength=S)
        self.spheres = (np.ascontiguousarray(p.sphere_rows[order], dtype=np.int64),
                        np.concatenate([[0], np.cumsum(scounts)]).astype(np.int64),
                        np.ascontiguousarray(p.radii, dtype=float), bool(p.fit_radius))
        porder = np.argsort(p.point_of_row, kind="stable")
        pcounts = np.bincount(p.point_of_row, minlength=Q)
        self.points = (np.ascontiguousarray(p.point_rows[porder], dtype=np.int64),
                       np.concatenate([[0], np.cumsum(pcounts)]).astype(np.int64),
                       np.ascontiguousarray(p.length_pairs, dtype=np.int64).reshape(-1, 2),
                       np.ascontiguousarray(p.length_values, dtype=float))
        self.n_res = float(p.n_residuals)
        self.fit = (int(fit[0]), float(fit[1]))
        self.capacity = C = int(capacity)
        self.tips = np.empty((C, N, 3))
        self.cen = np.empty((C, S, 3))
        self.rad = np.empty((C, S))
        self.pts = np.empty((C, Q, 3))
        self.f = np.empty(C)

    def evaluate(self, params: np.ndarray):
        """(f (B,), centres (B, S, 3), radii (B, S), points (B, Q, 3)) for params (B, P);
        views of the evaluator's buffers, valid until the next call."""
        B = params.shape[0]
        if B > self.capacity:
            raise ValueError(f"population of {B} exceeds the evaluator's {self.capacity}")
        tips, cen, rad, pts, f = (self.tips[:B], self.cen[:B], self.rad[:B], self.pts[:B],
                                  self.f[:B])
        if self.fast:
            params_t = np.ascontiguousarray(params.T, dtype=np.float64)
            # every array C-contiguous, as the compiled GA passes them (one compiled version)
            evaluate(self.chain, params_t, self.terms, self.spheres, self.points, self.n_res,
                     self.fit, np.empty((N_SEG, B)), tips, cen, rad, pts, f)
        else:
            tips[:] = self.problem.model.tips(params, self.problem.data.joints)
            fit_population(tips, self.spheres, self.points, self.n_res, self.fit, cen, rad,
                           pts, f)
        return f, cen, rad, pts
