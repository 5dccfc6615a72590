"""Compiled forward kinematics of a :class:`calib.kinematics.chain.Chain` (numba).

Per parameter set the chain is *collapsed* into constant rigid transforms between the joint
ops, ``K_0 J_0(q0) K_1 J_1(q1) ... K_n``. Each joint op is turned into one about (or along)
its frame's z axis by absorbing the axis permutation into the neighbouring segments
(``E_a(v) = C_a E_z(v) C_a^T``, exact), so one tip is::

    p = t_n;  for j = n-1 .. 0:  p <- K_j (Rz(c_j, s_j) (p + d_j e_z))

with ``(c_j, s_j) = (cos q_j, sin q_j)`` for a revolute joint and ``d_j = (1 + scale) q_j``
for a prismatic one. These joint terms do not depend on the parameters: for a population
(many parameter sets, the same touches) they are computed once (:func:`joint_terms_into`).

Fast path: a 1P3R chain (joint 0 prismatic, joints 1..3 revolute without a scale), which every
model of :mod:`calib.kinematics.models` is. Layout: segments ``(N_SEG, B)`` (12 entries per joint
segment, row-major ``[R | t]``, then the last translation and the prismatic joint's
multiplier), joint terms ``(3, N)``; per individual the loop over touches vectorises (the
segment entries are loop-invariant scalars, :func:`seg_tuple`), in blocks of touches that stay
in L1. One formula (:func:`tip_from`) serves every path, so a batched call equals a loop of
single calls bit for bit. sin/cos are :func:`calib.kinematics.trig.sincos` (vectorisable, within 1
ulp of the C library).

Any other chain (a general arm of :mod:`calib.kinematics.general`: any number of joints,
revolute or prismatic about any local axis) uses the general kernel at the end of this
module: the same collapse, then per block of touches the joints from the tool inwards, each
step a loop over the block's touches that vectorises (joints transposed to (n, N) so each
joint's values are contiguous). The numpy reference in :mod:`calib.kinematics.chain` is the
oracle in the tests.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .chain import Chain
from .fk_numpy import is_fast
from .trig import sincos

#: rows of the segment array: 4 joint segments x 12, last translation (3), d0 multiplier (1)
N_SEG = 52
_T_LAST = 48
_M0 = 51


# ------------------------------------------------------------------------------- collapse
@nb.njit(cache=True)
def collapse_into(kind, axis, const, tidx, tcoef, joint, scale, params_t, segs):
    """Segments (N_SEG, B) of params_t (P, B), vectorised over the individuals.

    The joint ops are normalised to z: at a joint with axis a the segment ends as
    ``[R C_a | t]`` (C_a's columns e_i, e_j, e_a; i, j = a+1, a+2 mod 3) and the next one
    starts from ``C_a^T``. Per lane the arithmetic is that of a scalar loop over the ops.
    """
    nops = kind.shape[0]
    B = params_t.shape[1]
    R = np.zeros((3, 3, B))
    t = np.zeros((3, B))
    v = np.empty(B)
    for r in range(3):
        R[r, r, :] = 1.0
    seg = 0
    for k in range(nops):
        for b in range(B):
            v[b] = const[k]
        for m in range(tidx.shape[1]):
            if tidx[k, m] >= 0:
                pi = tidx[k, m]
                cf = tcoef[k, m]
                for b in range(B):
                    v[b] += cf * params_t[pi, b]
        a = axis[k]
        i = (a + 1) % 3
        j = (a + 2) % 3
        if kind[k] == 1:
            for r in range(3):
                for b in range(B):
                    t[r, b] += R[r, a, b] * v[b]
        else:
            for b in range(B):
                s, c = sincos(v[b])
                for r in range(3):
                    x = R[r, i, b]
                    y = R[r, j, b]
                    R[r, i, b] = c * x + s * y
                    R[r, j, b] = -s * x + c * y
        if joint[k] >= 0:
            base = 12 * seg
            for r in range(3):
                for b in range(B):
                    segs[base + 4 * r + 0, b] = R[r, i, b]
                    segs[base + 4 * r + 1, b] = R[r, j, b]
                    segs[base + 4 * r + 2, b] = R[r, a, b]
                    segs[base + 4 * r + 3, b] = t[r, b]
            if joint[k] == 0:
                for b in range(B):
                    segs[_M0, b] = 1.0 + params_t[scale[k], b] if scale[k] >= 0 else 1.0
            R[:, :, :] = 0.0
            t[:, :] = 0.0
            for b in range(B):  # C_a^T
                R[0, i, b] = 1.0
                R[1, j, b] = 1.0
                R[2, a, b] = 1.0
            seg += 1
    for r in range(3):
        for b in range(B):
            segs[_T_LAST + r, b] = t[r, b]


def collapse_segments(chain: Chain, params: np.ndarray) -> np.ndarray:
    """Segments (N_SEG, B) of a fast chain for params (B, P) [SI]."""
    pk = chain.packed
    params_t = np.ascontiguousarray(np.asarray(params, dtype=np.float64).reshape(
        -1, chain.n_params).T)
    segs = np.empty((N_SEG, params_t.shape[1]))
    collapse_into(pk["kind"], pk["axis"], pk["const"], pk["tidx"], pk["tcoef"], pk["joint"],
                  pk["scale"], params_t, segs)
    return segs


# ----------------------------------------------------------------------------- tip kernels
@nb.njit(cache=True, inline="always")
def seg_tuple(segs, b):
    """The N_SEG segment entries of individual b as a tuple (loop-invariant scalars)."""
    return (segs[0, b], segs[1, b], segs[2, b], segs[3, b], segs[4, b], segs[5, b],
            segs[6, b], segs[7, b], segs[8, b], segs[9, b], segs[10, b], segs[11, b],
            segs[12, b], segs[13, b], segs[14, b], segs[15, b], segs[16, b], segs[17, b],
            segs[18, b], segs[19, b], segs[20, b], segs[21, b], segs[22, b], segs[23, b],
            segs[24, b], segs[25, b], segs[26, b], segs[27, b], segs[28, b], segs[29, b],
            segs[30, b], segs[31, b], segs[32, b], segs[33, b], segs[34, b], segs[35, b],
            segs[36, b], segs[37, b], segs[38, b], segs[39, b], segs[40, b], segs[41, b],
            segs[42, b], segs[43, b], segs[44, b], segs[45, b], segs[46, b], segs[47, b],
            segs[48, b], segs[49, b], segs[50, b], segs[51, b])


@nb.njit(cache=True, inline="always")
def _affine(k, o, p0, p1, p2):
    """[R | t] p with the 12 entries of k from offset o."""
    x = k[o] * p0 + k[o + 1] * p1 + k[o + 2] * p2 + k[o + 3]
    y = k[o + 4] * p0 + k[o + 5] * p1 + k[o + 6] * p2 + k[o + 7]
    z = k[o + 8] * p0 + k[o + 9] * p1 + k[o + 10] * p2 + k[o + 11]
    return x, y, z


@nb.njit(cache=True, inline="always")
def tip_from(k, c1, c2, c3, s1, s2, s3, d0):
    """Probe centre (x, y, z) from segments k (:func:`seg_tuple`) and one touch's joint
    terms: c_j, s_j = cos, sin theta_j; d0 the column travel [m]. The one formula of every
    fast kernel."""
    p0, p1, p2 = k[_T_LAST], k[_T_LAST + 1], k[_T_LAST + 2]
    x = c3 * p0 - s3 * p1
    p1 = s3 * p0 + c3 * p1
    p0, p1, p2 = _affine(k, 36, x, p1, p2)
    x = c2 * p0 - s2 * p1
    p1 = s2 * p0 + c2 * p1
    p0, p1, p2 = _affine(k, 24, x, p1, p2)
    x = c1 * p0 - s1 * p1
    p1 = s1 * p0 + c1 * p1
    p0, p1, p2 = _affine(k, 12, x, p1, p2)
    p2 += d0 * k[_M0]
    return _affine(k, 0, p0, p1, p2)


@nb.njit(cache=True)
def joint_terms_into(joints, c, s, d0):
    """c, s (3, N) = cos, sin of theta1..3 and d0 (N,) of joints (N, 4) (vectorised)."""
    N = joints.shape[0]
    for n in range(N):
        d0[n] = joints[n, 0]
    for j in range(3):
        cj = c[j]
        sj = s[j]
        for n in range(N):
            sj[n], cj[n] = sincos(joints[n, j + 1])


_BLOCK = 256  # touches per block: joint terms and tips stay in L1


@nb.njit(cache=True, inline="always")
def _tips_rows(segs, c, s, d0, m, out, n0, buf):
    """out[b, n0 + i] for i < m from the joint terms c, s (3, >= m), d0 (>= m): per
    individual, the loop over touches vectorises (buf (3, >= m) holds it)."""
    for b in range(segs.shape[1]):
        k = seg_tuple(segs, b)
        for i in range(m):
            x, y, z = tip_from(k, c[0, i], c[1, i], c[2, i], s[0, i], s[1, i], s[2, i], d0[i])
            buf[0, i] = x
            buf[1, i] = y
            buf[2, i] = z
        ob = out[b, n0:n0 + m]
        for i in range(m):
            ob[i, 0] = buf[0, i]
            ob[i, 1] = buf[1, i]
            ob[i, 2] = buf[2, i]


@nb.njit(cache=True)
def tips_from_terms(segs, c, s, d0, out):
    """out (B, N, 3): tips of segs (N_SEG, B) from precomputed joint terms c, s (3, N) and
    d0 (N,) (:func:`joint_terms_into`)."""
    buf = np.empty((3, d0.shape[0]))
    _tips_rows(segs, c, s, d0, d0.shape[0], out, 0, buf)


@nb.njit(cache=True, inline="always")
def _tips_block(segs, joints, out, n0, m, c, s, d0, buf):
    """Tips of every individual at touches n0 .. n0+m-1 into out (B, N, 3)."""
    joint_terms_into(joints[n0:n0 + m], c, s, d0)
    _tips_rows(segs, c, s, d0, m, out, n0, buf)


@nb.njit(cache=True)
def tips_blocked(segs, joints, out):
    """out (B, N, 3): tips of segs (N_SEG, B) at joints (N, 4), one thread. Per block of
    touches the joint terms are computed once for all individuals; the loops over touches
    vectorise."""
    N = joints.shape[0]
    c = np.empty((3, _BLOCK))
    s = np.empty((3, _BLOCK))
    d0 = np.empty(_BLOCK)
    buf = np.empty((3, _BLOCK))
    for n0 in range(0, N, _BLOCK):
        _tips_block(segs, joints, out, n0, min(_BLOCK, N - n0), c, s, d0, buf)


@nb.njit(cache=True, parallel=True)
def _tips_blocked_parallel(segs, joints, out):
    """:func:`tips_blocked` with the blocks of touches spread over numba's threads."""
    N = joints.shape[0]
    nblk = (N + _BLOCK - 1) // _BLOCK
    for ib in nb.prange(nblk):
        n0 = ib * _BLOCK
        c = np.empty((3, _BLOCK))
        s = np.empty((3, _BLOCK))
        d0 = np.empty(_BLOCK)
        buf = np.empty((3, _BLOCK))
        _tips_block(segs, joints, out, n0, min(_BLOCK, N - n0), c, s, d0, buf)


# ------------------------------------------------------------------------------ public API
def tips(chain: Chain, params: np.ndarray, joints: np.ndarray,
         parallel: bool | None = None) -> np.ndarray:
    """Probe centres (..., N, 3) [m] for params (..., P) and joints (N, n_joints).

    parallel: spread blocks of touches over numba's threads (default False: one thread, which
    on a shared machine is usually faster); the result is the same bit for bit.
    """
    params = np.asarray(params, dtype=np.float64)
    batch = params.shape[:-1]
    joints = np.ascontiguousarray(joints, dtype=np.float64)
    if joints.ndim != 2 or joints.shape[1] != chain.n_joints:
        raise ValueError(f"joints must have shape (N, {chain.n_joints}), got {joints.shape}")
    if not is_fast(chain):
        return _generic_tips(chain, params, joints, parallel).reshape(*batch, len(joints), 3)
    segs = collapse_segments(chain, params)
    B, N = segs.shape[1], joints.shape[0]
    out = np.empty((B, N, 3))
    (_tips_blocked_parallel if parallel else tips_blocked)(segs, joints, out)
    return out.reshape(*batch, N, 3)


# ------------------------------------------------------------- generic chains (fallback)
@nb.njit(cache=True, inline="always")
def _apply(kind, axis, v, R, t):
    """(R, t) <- (R, t) * E(kind, axis, v)."""
    if kind == 1:
        for r in range(3):
            t[r] += R[r, axis] * v
    else:
        i = (axis + 1) % 3
        j = (axis + 2) % 3
        s, c = sincos(v)
        for r in range(3):
            a = R[r, i]
            b = R[r, j]
            R[r, i] = c * a + s * b
            R[r, j] = -s * a + c * b


@nb.njit(cache=True)
def _collapse(kind, axis, const, tidx, tcoef, joint, scale, params, Ks, jk, ja, jm):
    """Fill Ks (B, nj+1, 3, 4), jk/ja (nj,), jm (B, nj) for params (B, P)."""
    nops = kind.shape[0]
    B = params.shape[0]
    R = np.empty((3, 3))
    t = np.empty(3)
    for b in range(B):
        R[:, :] = 0.0
        R[0, 0] = 1.0
        R[1, 1] = 1.0
        R[2, 2] = 1.0
        t[:] = 0.0
        seg = 0
        for k in range(nops):
            v = const[k]
            for m in range(tidx.shape[1]):
                if tidx[k, m] >= 0:
                    v += tcoef[k, m] * params[b, tidx[k, m]]
            _apply(kind[k], axis[k], v, R, t)
            if joint[k] >= 0:
                Ks[b, seg, :, :3] = R
                Ks[b, seg, :, 3] = t
                jk[seg] = kind[k]
                ja[seg] = axis[k]
                jm[b, seg] = 1.0 + params[b, scale[k]] if scale[k] >= 0 else 1.0
                R[:, :] = 0.0
                R[0, 0] = 1.0
                R[1, 1] = 1.0
                R[2, 2] = 1.0
                t[:] = 0.0
                seg += 1
        Ks[b, seg, :, :3] = R
        Ks[b, seg, :, 3] = t


def collapse(chain: Chain, params: np.ndarray):
    """Constant segments of any chain for params (B, P): Ks (B, nj+1, 3, 4), joint kinds
    and axes (nj,), joint multipliers (B, nj) (the generic kernels' layout)."""
    pk = chain.packed
    params = np.ascontiguousarray(params, dtype=np.float64).reshape(-1, chain.n_params)
    B, nj = params.shape[0], chain.n_joints
    Ks = np.empty((B, nj + 1, 3, 4))
    jk = np.empty(nj, dtype=np.int64)
    ja = np.empty(nj, dtype=np.int64)
    jm = np.empty((B, nj))
    _collapse(pk["kind"], pk["axis"], pk["const"], pk["tidx"], pk["tcoef"], pk["joint"],
              pk["scale"], params, Ks, jk, ja, jm)
    return Ks, jk, ja, jm


@nb.njit(cache=True, inline="always")
def _rows_block(Ks, jk, ja, jm, b, qT, n0, m, P, c, s, out):
    """Tips of individual b at touches n0 .. n0+m-1 into out (B, N, 3): the joints from the
    tool inwards, each loop over the block's touches vectorised (P (3, >= m) the points,
    qT (nj, N) the joints, c and s (>= m) work)."""
    nj = jk.shape[0]
    Kl = Ks[b, nj]
    t0, t1, t2 = Kl[0, 3], Kl[1, 3], Kl[2, 3]
    p0, p1, p2 = P[0], P[1], P[2]
    for i in range(m):
        p0[i] = t0
        p1[i] = t1
        p2[i] = t2
    for j in range(nj - 1, -1, -1):
        g = jm[b, j]
        q = qT[j, n0:n0 + m]
        a = ja[j]
        if jk[j] == 1:
            pa = P[a]
            for i in range(m):
                pa[i] += g * q[i]
        else:
            for i in range(m):
                s[i], c[i] = sincos(g * q[i])
            pi, pj = P[(a + 1) % 3], P[(a + 2) % 3]
            for i in range(m):
                x = c[i] * pi[i] - s[i] * pj[i]
                pj[i] = s[i] * pi[i] + c[i] * pj[i]
                pi[i] = x
        K = Ks[b, j]
        k00, k01, k02, k03 = K[0, 0], K[0, 1], K[0, 2], K[0, 3]
        k10, k11, k12, k13 = K[1, 0], K[1, 1], K[1, 2], K[1, 3]
        k20, k21, k22, k23 = K[2, 0], K[2, 1], K[2, 2], K[2, 3]
        for i in range(m):
            x, y, z = p0[i], p1[i], p2[i]
            p0[i] = k00 * x + k01 * y + k02 * z + k03
            p1[i] = k10 * x + k11 * y + k12 * z + k13
            p2[i] = k20 * x + k21 * y + k22 * z + k23
    ob = out[b, n0:n0 + m]
    for i in range(m):
        ob[i, 0] = p0[i]
        ob[i, 1] = p1[i]
        ob[i, 2] = p2[i]


@nb.njit(cache=True)
def _general_blocked(Ks, jk, ja, jm, qT, out):
    """out (B, N, 3): tips of any chain, one thread, in blocks of touches."""
    N = qT.shape[1]
    P = np.empty((3, _BLOCK))
    c = np.empty(_BLOCK)
    s = np.empty(_BLOCK)
    for n0 in range(0, N, _BLOCK):
        m = min(_BLOCK, N - n0)
        for b in range(Ks.shape[0]):
            _rows_block(Ks, jk, ja, jm, b, qT, n0, m, P, c, s, out)


@nb.njit(cache=True, parallel=True)
def _general_blocked_parallel(Ks, jk, ja, jm, qT, out):
    """:func:`_general_blocked` with the blocks of touches spread over numba's threads."""
    N = qT.shape[1]
    nblk = (N + _BLOCK - 1) // _BLOCK
    for ib in nb.prange(nblk):
        n0 = ib * _BLOCK
        m = min(_BLOCK, N - n0)
        P = np.empty((3, _BLOCK))
        c = np.empty(_BLOCK)
        s = np.empty(_BLOCK)
        for b in range(Ks.shape[0]):
            _rows_block(Ks, jk, ja, jm, b, qT, n0, m, P, c, s, out)


def _generic_tips(chain, params, joints, parallel=None):
    """Tips (B, N, 3) of any chain: collapsed segments, then per block of touches the joints
    from the tool inwards with vectorised loops (:func:`_rows_block`, one formula for every
    batch size and both thread modes)."""
    Ks, jk, ja, jm = collapse(chain, params)
    qT = np.ascontiguousarray(joints.T)
    out = np.empty((Ks.shape[0], joints.shape[0], 3))
    (_general_blocked_parallel if parallel else _general_blocked)(Ks, jk, ja, jm, qT, out)
    return out
