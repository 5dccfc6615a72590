"""Compiled forward kinematics of a :class:`calib.chain.Chain` (numba).

Per parameter set the chain is collapsed into constant rigid transforms between the joint
ops (``K_0 J_0(q0) K_1 J_1(q1) ... K_n``), so each tip costs one sin/cos pair per revolute
joint and a few 3x3 products. The numpy reference in :mod:`calib.chain` is the oracle in the
tests.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .chain import Chain

_PARALLEL_MIN_TIPS = 20_000


@nb.njit(cache=True, inline="always")
def _apply(kind, axis, v, R, t):
    """(R, t) <- (R, t) * E(kind, axis, v)."""
    if kind == 1:
        for r in range(3):
            t[r] += R[r, axis] * v
    else:
        i = (axis + 1) % 3
        j = (axis + 2) % 3
        c = np.cos(v)
        s = np.sin(v)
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


@nb.njit(cache=True, inline="always")
def _tip(Kb, jk, ja, jmb, q, out):
    nj = jk.shape[0]
    p0 = Kb[nj, 0, 3]
    p1 = Kb[nj, 1, 3]
    p2 = Kb[nj, 2, 3]
    for j in range(nj - 1, -1, -1):
        v = q[j] * jmb[j]
        a = ja[j]
        if jk[j] == 1:
            if a == 0:
                p0 += v
            elif a == 1:
                p1 += v
            else:
                p2 += v
        else:
            c = np.cos(v)
            s = np.sin(v)
            if a == 2:
                x = c * p0 - s * p1
                p1 = s * p0 + c * p1
                p0 = x
            elif a == 0:
                y = c * p1 - s * p2
                p2 = s * p1 + c * p2
                p1 = y
            else:
                z = c * p2 - s * p0
                p0 = s * p2 + c * p0
                p2 = z
        K = Kb[j]
        x = K[0, 0] * p0 + K[0, 1] * p1 + K[0, 2] * p2 + K[0, 3]
        y = K[1, 0] * p0 + K[1, 1] * p1 + K[1, 2] * p2 + K[1, 3]
        z = K[2, 0] * p0 + K[2, 1] * p1 + K[2, 2] * p2 + K[2, 3]
        p0, p1, p2 = x, y, z
    out[0] = p0
    out[1] = p1
    out[2] = p2


@nb.njit(cache=True)
def _tips_serial(Ks, jk, ja, jm, joints, out):
    B = Ks.shape[0]
    N = joints.shape[0]
    for b in range(B):
        for n in range(N):
            _tip(Ks[b], jk, ja, jm[b], joints[n], out[b, n])


@nb.njit(cache=True, parallel=True)
def _tips_parallel(Ks, jk, ja, jm, joints, out):
    B = Ks.shape[0]
    N = joints.shape[0]
    for f in nb.prange(B * N):
        b = f // N
        n = f - b * N
        _tip(Ks[b], jk, ja, jm[b], joints[n], out[b, n])


def collapse(chain: Chain, params: np.ndarray):
    """Constant segments of the chain for params (B, P)."""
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


def tips(chain: Chain, params: np.ndarray, joints: np.ndarray,
         parallel: bool | None = None) -> np.ndarray:
    """Probe centres (..., N, 3) [m] for params (..., P) and joints (N, n_joints)."""
    params = np.asarray(params, dtype=np.float64)
    batch = params.shape[:-1]
    joints = np.ascontiguousarray(joints, dtype=np.float64)
    if joints.ndim != 2 or joints.shape[1] != chain.n_joints:
        raise ValueError(f"joints must have shape (N, {chain.n_joints}), got {joints.shape}")
    Ks, jk, ja, jm = collapse(chain, params)
    out = np.empty((Ks.shape[0], joints.shape[0], 3))
    if parallel is None:
        parallel = out.shape[0] * out.shape[1] >= _PARALLEL_MIN_TIPS
    (_tips_parallel if parallel else _tips_serial)(Ks, jk, ja, jm, joints, out)
    return out.reshape(*batch, joints.shape[0], 3)
