"""Compiled kinematics of the nominal arm for the planner (numba): FK, IK, clearance.

The nominal arm is plain arrays (:class:`armcal.sim.chain.planner.PlannerArm`): per joint its
origin (translation ``xyz`` (n, 3), rotation ``rot`` (n, 3, 3), the URDF convention), unit
axis ``axes`` (n, 3) in its own frame, ``prism`` (n,) (1: prismatic), the tool point ``tool``
(3,) and the stylus direction ``sty`` (3,) in the last joint's frame. SI throughout.

:func:`solve` is the planner's IK for one start: Gauss-Newton with minimum-norm (damped) steps
on the task "probe centre on the target, stylus along ``d``" (3 + 2 rows; with
``use_dir = False`` the position only), so that what the task leaves free (the arm's
redundancy) stays near the start; the start is where the planner's randomness enters.
:func:`segment_points` gives the points along the links and the stylus for the clearance
checks, :func:`self_clear` the distances between non-adjacent link segments.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..collision import _distance

#: angular task rows are weighted by this length [m] (balances them against positions)
ANGLE_WEIGHT = 0.5
#: largest joint step per iteration [rad or m]
MAX_STEP = 0.5
#: damping of the minimum-norm step (relative to the task's units squared)
DAMPING = 1e-12


@nb.njit(cache=True, inline="always")
def _axis_rot(w, q, out):
    """Rodrigues: out (3, 3) = rotation by q about unit w."""
    c, s = np.cos(q), np.sin(q)
    t = 1.0 - c
    x, y, z = w[0], w[1], w[2]
    out[0, 0] = c + t * x * x
    out[0, 1] = t * x * y - s * z
    out[0, 2] = t * x * z + s * y
    out[1, 0] = t * x * y + s * z
    out[1, 1] = c + t * y * y
    out[1, 2] = t * y * z - s * x
    out[2, 0] = t * x * z - s * y
    out[2, 1] = t * y * z + s * x
    out[2, 2] = c + t * z * z


@nb.njit(cache=True, inline="always")
def _matvec(R, v, out):
    for a in range(3):
        out[a] = R[a, 0] * v[0] + R[a, 1] * v[1] + R[a, 2] * v[2]


@nb.njit(cache=True, inline="always")
def _matmul_into(A, B, out):
    for a in range(3):
        for b in range(3):
            out[a, b] = A[a, 0] * B[0, b] + A[a, 1] * B[1, b] + A[a, 2] * B[2, b]


@nb.njit(cache=True)
def frames(q, xyz, rot, axes, prism, tool, sty, origins, waxes):
    """FK at q (n,): fills origins (n, 3) and world axes waxes (n, 3) of every joint (after
    its motion); returns (tool point (3,), stylus direction (3,))."""
    n = q.shape[0]
    R = np.eye(3)
    T = np.empty((3, 3))
    M = np.empty((3, 3))
    v = np.empty(3)
    o = np.zeros(3)
    for j in range(n):
        _matvec(R, xyz[j], v)
        o[0] += v[0]
        o[1] += v[1]
        o[2] += v[2]
        _matmul_into(R, rot[j], T)
        _matvec(T, axes[j], v)
        if prism[j]:
            R[:, :] = T
            o[0] += v[0] * q[j]
            o[1] += v[1] * q[j]
            o[2] += v[2] * q[j]
        else:
            _axis_rot(axes[j], q[j], M)
            _matmul_into(T, M, R)
        origins[j, 0], origins[j, 1], origins[j, 2] = o[0], o[1], o[2]
        waxes[j, 0], waxes[j, 1], waxes[j, 2] = v[0], v[1], v[2]
    p = np.empty(3)
    u = np.empty(3)
    _matvec(R, tool, p)
    _matvec(R, sty, u)
    p[0] += o[0]
    p[1] += o[1]
    p[2] += o[2]
    return p, u


@nb.njit(cache=True)
def _task(q, xyz, rot, axes, prism, tool, sty, target, d, use_dir, origins, waxes, J, e):
    """Fills the task Jacobian J (6, n) and error e (6,) at q; returns |position error|."""
    p, u = frames(q, xyz, rot, axes, prism, tool, sty, origins, waxes)
    n = q.shape[0]
    for j in range(n):
        w0, w1, w2 = waxes[j, 0], waxes[j, 1], waxes[j, 2]
        if prism[j]:
            J[0, j], J[1, j], J[2, j] = w0, w1, w2
            J[3, j] = J[4, j] = J[5, j] = 0.0
            continue
        r0, r1, r2 = p[0] - origins[j, 0], p[1] - origins[j, 1], p[2] - origins[j, 2]
        J[0, j] = w1 * r2 - w2 * r1
        J[1, j] = w2 * r0 - w0 * r2
        J[2, j] = w0 * r1 - w1 * r0
        if use_dir:  # the part of w along u does not turn the stylus
            wu = w0 * u[0] + w1 * u[1] + w2 * u[2]
            J[3, j] = ANGLE_WEIGHT * (w0 - wu * u[0])
            J[4, j] = ANGLE_WEIGHT * (w1 - wu * u[1])
            J[5, j] = ANGLE_WEIGHT * (w2 - wu * u[2])
        else:
            J[3, j] = J[4, j] = J[5, j] = 0.0
    e[0], e[1], e[2] = target[0] - p[0], target[1] - p[1], target[2] - p[2]
    if use_dir:  # rotation taking u to d (first order): u x d
        e[3] = ANGLE_WEIGHT * (u[1] * d[2] - u[2] * d[1])
        e[4] = ANGLE_WEIGHT * (u[2] * d[0] - u[0] * d[2])
        e[5] = ANGLE_WEIGHT * (u[0] * d[1] - u[1] * d[0])
    else:
        e[3] = e[4] = e[5] = 0.0
    return np.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2)


@nb.njit(cache=True)
def _cholesky_solve(A, b, m):
    """x with A x = b for the leading m x m block of SPD A (in place on A's copy)."""
    L = np.zeros((m, m))
    for i in range(m):
        for k in range(i + 1):
            s = A[i, k]
            for t in range(k):
                s -= L[i, t] * L[k, t]
            if i == k:
                L[i, i] = np.sqrt(max(s, 1e-300))
            else:
                L[i, k] = s / L[k, k]
    y = np.empty(m)
    for i in range(m):
        s = b[i]
        for t in range(i):
            s -= L[i, t] * y[t]
        y[i] = s / L[i, i]
    x = np.empty(m)
    for i in range(m - 1, -1, -1):
        s = y[i]
        for t in range(i + 1, m):
            s -= L[t, i] * x[t]
        x[i] = s / L[i, i]
    return x


@nb.njit(cache=True)
def solve(q0, xyz, rot, axes, prism, tool, sty, target, d, use_dir, iterations, tol,
          lo, hi):
    """IK from q0 (n,) (module docstring), every step projected into [lo, hi] (n,) (joints
    whose range is a full turn: pass -inf, inf). Returns (q (n,), position error [m],
    direction error |u x d|, smallest singular value of the task Jacobian [m/rad])."""
    n = q0.shape[0]
    q = q0.copy()
    origins, waxes = np.empty((n, 3)), np.empty((n, 3))
    J, e = np.empty((6, n)), np.empty(6)
    A = np.empty((6, 6))
    m = 6 if use_dir else 3
    for _ in range(iterations):
        ep = _task(q, xyz, rot, axes, prism, tool, sty, target, d, use_dir, origins, waxes,
                   J, e)
        er = np.sqrt(e[3] ** 2 + e[4] ** 2 + e[5] ** 2) / ANGLE_WEIGHT
        if ep < tol and er < 1e3 * tol:
            break
        for a in range(m):
            for b in range(m):
                s = DAMPING if a == b else 0.0
                for k in range(n):
                    s += J[a, k] * J[b, k]
                A[a, b] = s
        y = _cholesky_solve(A, e, m)
        big = 0.0
        dq = np.zeros(n)
        for k in range(n):
            s = 0.0
            for a in range(m):
                s += J[a, k] * y[a]
            dq[k] = s
            big = max(big, abs(s))
        f = MAX_STEP / big if big > MAX_STEP else 1.0
        for k in range(n):
            q[k] = min(max(q[k] + f * dq[k], lo[k]), hi[k])
    ep = _task(q, xyz, rot, axes, prism, tool, sty, target, d, use_dir, origins, waxes, J, e)
    er = np.sqrt(e[3] ** 2 + e[4] ** 2 + e[5] ** 2) / ANGLE_WEIGHT
    ev = np.linalg.eigvalsh(J[:m] @ J[:m].T)  # ascending; the stylus rows have rank 2
    return q, ep, er, np.sqrt(max(ev[1] if use_dir else ev[0], 0.0))


@nb.njit(cache=True)
def segment_points(q, xyz, rot, axes, prism, tool, sty, base, counts, stylus, ball, out):
    """Points along the arm at q into out (M, 3): per segment s (the base: world origin ->
    joint 0; link j: joint j -> joint j + 1 or the tool point; the stylus: ``stylus`` [m]
    back from the tool point to ``ball`` [m] from it) ``counts[s]`` points from its start to
    its end. Also returns the segment ends (n + 2, 2, 3)."""
    n = q.shape[0]
    origins, waxes = np.empty((n, 3)), np.empty((n, 3))
    p, u = frames(q, xyz, rot, axes, prism, tool, sty, origins, waxes)
    ends = np.empty((n + 2, 2, 3))
    ends[0, 0] = base
    ends[0, 1] = origins[0]
    for j in range(n):
        ends[j + 1, 0] = origins[j]
        ends[j + 1, 1] = origins[j + 1] if j + 1 < n else p - stylus * u
    ends[n + 1, 0] = p - stylus * u
    ends[n + 1, 1] = p - ball * u
    m = 0
    for s in range(n + 2):
        k = counts[s]
        for i in range(k):
            t = i / (k - 1) if k > 1 else 0.0
            out[m] = ends[s, 0] + t * (ends[s, 1] - ends[s, 0])
            m += 1
    return ends


@nb.njit(cache=True, inline="always")
def _clamp01(x):
    return min(max(x, 0.0), 1.0)


@nb.njit(cache=True)
def segment_distance(a0, a1, b0, b1):
    """Shortest distance between segments a0-a1 and b0-b1 [m]."""
    da, db, r = a1 - a0, b1 - b0, a0 - b0
    aa, bb, ab = da @ da, db @ db, da @ db
    ar, br = da @ r, db @ r
    den = aa * bb - ab * ab
    s = _clamp01((ab * br - bb * ar) / den) if den > 1e-18 * max(aa * bb, 1e-30) else 0.0
    t = (ab * s + br) / bb if bb > 0 else 0.0
    if t < 0.0:
        t, s = 0.0, (_clamp01(-ar / aa) if aa > 0 else 0.0)
    elif t > 1.0:
        t, s = 1.0, (_clamp01((ab - ar) / aa) if aa > 0 else 0.0)
    c = r + s * da - t * db
    return np.sqrt(c @ c)


@nb.njit(cache=True)
def self_clear(ends, radii, pairs, clearance):
    """True when every listed pair (P, 2) of segments of ``ends`` (S, 2, 3) keeps its
    radii (S,) plus ``clearance`` [m] apart."""
    for k in range(pairs.shape[0]):
        a, b = pairs[k, 0], pairs[k, 1]
        if segment_distance(ends[a, 0], ends[a, 1], ends[b, 0], ends[b, 1]) < \
                radii[a] + radii[b] + clearance:
            return False
    return True


@nb.njit(cache=True)
def _wrap_and_check(q, lo, hi, wrap, margin):
    """Revolute joints whose range spans a full turn wrapped into [-pi, pi); True when every
    joint is inside its range less its margin."""
    for k in range(q.shape[0]):
        if wrap[k]:
            q[k] = (q[k] + np.pi) % (2.0 * np.pi) - np.pi
        if not (lo[k] + margin[k] <= q[k] <= hi[k] - margin[k]):
            return False
    return True


@nb.njit(cache=True)
def _obstacles_clear(pts, counts, check, radii, need, spheres, capsules, table_z):
    m = 0
    for s in range(counts.shape[0]):
        for _ in range(counts[s]):
            if check[s]:
                dist = _distance(pts[m, 0], pts[m, 1], pts[m, 2], spheres, capsules, table_z)
                if not dist - radii[s] >= need[s]:
                    return False
            m += 1
    return True


@nb.njit(cache=True)
def feasible(starts, xyz, rot, axes, prism, tool, sty, target, d, use_dir, lo, hi, wrap,
             margin, min_sv, iterations, counts, check, radii, need, pairs, self_clearance,
             stylus, ball, base, spheres, capsules, table_z, keep):
    """Up to ``keep`` feasible configurations (m, n) from the starts (K, n), tried in order:
    IK converged (position 1e-10 m, stylus 1e-8), inside the ranges less the margins, the
    task Jacobian's smallest singular value >= ``min_sv`` (away from singularities), every
    checked segment's points clear of the obstacles, non-adjacent segments (``pairs``) clear
    of each other."""
    K, n = starts.shape
    out = np.empty((keep, n))
    pts = np.empty((counts.sum(), 3))
    m = 0
    plo, phi = np.empty(n), np.empty(n)
    for k in range(n):
        plo[k] = -np.inf if wrap[k] else lo[k] + margin[k]
        phi[k] = np.inf if wrap[k] else hi[k] - margin[k]
    for k in range(K):
        q, ep, er, sv = solve(starts[k], xyz, rot, axes, prism, tool, sty, target, d,
                              use_dir, iterations, 1e-13, plo, phi)
        if not (ep < 1e-10 and (er < 1e-8 or not use_dir)) or sv < min_sv:
            continue
        if not _wrap_and_check(q, lo, hi, wrap, margin):
            continue
        ends = segment_points(q, xyz, rot, axes, prism, tool, sty, base, counts, stylus, ball,
                              pts)
        if not _obstacles_clear(pts, counts, check, radii, need, spheres, capsules, table_z):
            continue
        if not self_clear(ends, radii, pairs, self_clearance):
            continue
        out[m] = q
        m += 1
        if m == keep:
            break
    return out[:m]
