"""The compiled FK kernels of :mod:`calib.kinematics.fastfk`, written in numpy, bit for bit.

A one-shot command (``armcal calibrate`` of one file) spends far longer loading numba and its
cached machine code (about 1.2 s here) than in forward kinematics (a few ms). These twins
perform the same IEEE-754 operations in the same order as the compiled kernels -- sums left to
right, the same :func:`sincos` polynomial, products without fused multiply-add -- only
vectorised over individuals and touches instead of looped, so every element is computed by the
same scalar expression and the results are equal bit for bit (``tests/test_fk_backends.py``
checks it on random chains). :mod:`calib.kinematics.fk` chooses between them.

Shapes as in :mod:`calib.kinematics.fastfk`: params (B, P) [SI], joints (N, n_joints) [m, rad],
tips (B, N, 3) [m].
"""

from __future__ import annotations

import numpy as np

from . import trig_constants as tc
from .chain import ROT, TRANS, Chain

#: rows of the fast path's segment array (as :data:`calib.kinematics.fastfk.N_SEG`)
N_SEG = 52
_T_LAST = 48
_M0 = 51

_FAST: dict[int, tuple[Chain, bool]] = {}


def is_fast(chain: Chain) -> bool:
    """True if ``chain`` is 1P3R with unscaled revolute joints (the fast kernels apply)."""
    hit = _FAST.get(id(chain))
    if hit is not None and hit[0] is chain:
        return hit[1]
    ok = chain.n_joints == 4
    if ok:
        pk = chain.packed
        kinds = [int(pk["kind"][pk["joint"] == j][0]) for j in range(4)]
        scaled = [int(pk["scale"][pk["joint"] == j][0]) >= 0 for j in range(1, 4)]
        ok = kinds == [TRANS, ROT, ROT, ROT] and not any(scaled)
    _FAST[id(chain)] = (chain, ok)  # keeps the chain alive: its id is not reused
    return ok


def sincos(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sin x, cos x) elementwise, the arithmetic of :func:`calib.kinematics.trig.sincos`."""
    k, sr, cr = tc.reduced(x)
    q = k.astype(np.int64) & 3
    odd = (q & 1) == 1
    s = np.where(odd, cr, sr)
    c = np.where(odd, sr, cr)
    s = np.where((q & 2) == 2, -s, s)
    c = np.where(((q + 1) & 2) == 2, -c, c)
    return s, c


def _op_value(pk, k: int, params_t: np.ndarray) -> np.ndarray:
    """Value (B,) of op k: its constant plus its parameter terms, summed in the kernels' order."""
    v = np.full(params_t.shape[1], pk["const"][k])
    for m in range(pk["tidx"].shape[1]):
        pi = pk["tidx"][k, m]
        if pi >= 0:
            v = v + pk["tcoef"][k, m] * params_t[pi]
    return v


def _rotate_columns(R: np.ndarray, i: int, j: int, v: np.ndarray) -> None:
    """R[:, :, i], R[:, :, j] <- the columns rotated by v (B,) (R (B, 3, 3), in place)."""
    s, c = sincos(v)
    s, c = s[:, None], c[:, None]
    x = R[:, :, i].copy()
    y = R[:, :, j].copy()
    R[:, :, i] = c * x + s * y
    R[:, :, j] = -s * x + c * y


def collapse_segments(pk, params_t: np.ndarray) -> np.ndarray:
    """Fast-path segments (N_SEG, B) of params_t (P, B): :func:`fastfk.collapse_into`."""
    B = params_t.shape[1]
    R = np.broadcast_to(np.eye(3), (B, 3, 3)).copy()
    t = np.zeros((B, 3))
    segs = np.empty((N_SEG, B))
    seg = 0
    for k in range(pk["kind"].shape[0]):
        v = _op_value(pk, k, params_t)
        a = int(pk["axis"][k])
        i, j = (a + 1) % 3, (a + 2) % 3
        if pk["kind"][k] == 1:
            t = t + R[:, :, a] * v[:, None]
        else:
            _rotate_columns(R, i, j, v)
        if pk["joint"][k] >= 0:
            block = np.stack([R[:, :, i], R[:, :, j], R[:, :, a], t], axis=2)  # (B, 3, 4)
            segs[12 * seg:12 * seg + 12] = block.reshape(B, 12).T
            if pk["joint"][k] == 0:
                sc = pk["scale"][k]
                segs[_M0] = 1.0 + params_t[sc] if sc >= 0 else 1.0
            R = np.zeros((B, 3, 3))
            R[:, 0, i] = R[:, 1, j] = R[:, 2, a] = 1.0  # C_a^T
            t = np.zeros((B, 3))
            seg += 1
    segs[_T_LAST:_T_LAST + 3] = t.T
    return segs


def _affine(segs: np.ndarray, o: int, p0, p1, p2):
    """[R | t] p with the 12 entries of segs from row o (each (B, 1)), p (B, N) or (B, 1)."""
    k = segs[o:o + 12, :, None]
    x = k[0] * p0 + k[1] * p1 + k[2] * p2 + k[3]
    y = k[4] * p0 + k[5] * p1 + k[6] * p2 + k[7]
    z = k[8] * p0 + k[9] * p1 + k[10] * p2 + k[11]
    return x, y, z


def tips_fast(segs: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """Tips (B, N, 3) of fast-path segments (N_SEG, B) at joints (N, 4): :func:`tip_from`."""
    s, c = sincos(joints[:, 1:].T)  # (3, N)
    d0 = joints[:, 0]
    k = segs[:, :, None]  # (N_SEG, B, 1)
    p0, p1, p2 = k[_T_LAST], k[_T_LAST + 1], k[_T_LAST + 2]
    for jj, o in ((2, 36), (1, 24), (0, 12)):
        x = c[jj] * p0 - s[jj] * p1
        p1 = s[jj] * p0 + c[jj] * p1
        p0, p1, p2 = _affine(segs, o, x, p1, p2)
    p2 = p2 + d0 * k[_M0]
    x, y, z = _affine(segs, 0, p0, p1, p2)
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def collapse(pk, params: np.ndarray, n_joints: int):
    """Generic segments of params (B, P): Ks (B, nj+1, 3, 4), joint kinds and axes (nj,),
    joint multipliers (B, nj) -- :func:`fastfk.collapse`."""
    B = params.shape[0]
    params_t = params.T
    Ks = np.empty((B, n_joints + 1, 3, 4))
    jk = np.empty(n_joints, dtype=np.int64)
    ja = np.empty(n_joints, dtype=np.int64)
    jm = np.empty((B, n_joints))
    R = np.broadcast_to(np.eye(3), (B, 3, 3)).copy()
    t = np.zeros((B, 3))
    seg = 0
    for k in range(pk["kind"].shape[0]):
        v = _op_value(pk, k, params_t)
        a = int(pk["axis"][k])
        if pk["kind"][k] == 1:
            t = t + R[:, :, a] * v[:, None]
        else:
            _rotate_columns(R, (a + 1) % 3, (a + 2) % 3, v)
        if pk["joint"][k] >= 0:
            Ks[:, seg, :, :3] = R
            Ks[:, seg, :, 3] = t
            jk[seg], ja[seg] = pk["kind"][k], a
            sc = pk["scale"][k]
            jm[:, seg] = 1.0 + params[:, sc] if sc >= 0 else 1.0
            R = np.broadcast_to(np.eye(3), (B, 3, 3)).copy()
            t = np.zeros((B, 3))
            seg += 1
    Ks[:, seg, :, :3] = R
    Ks[:, seg, :, 3] = t
    return Ks, jk, ja, jm


def tips_general(Ks, jk, ja, jm, joints: np.ndarray) -> np.ndarray:
    """Tips (B, N, 3) of any chain from its collapse (:func:`collapse`): the joints from the
    tool inwards, as :func:`fastfk._rows_block`."""
    B, N = Ks.shape[0], joints.shape[0]
    P = [np.broadcast_to(Ks[:, -1, r, 3][:, None], (B, N)) for r in range(3)]
    for j in range(jk.shape[0] - 1, -1, -1):
        g = jm[:, j][:, None]
        q = joints[:, j][None, :]
        a = int(ja[j])
        if jk[j] == 1:
            P[a] = P[a] + g * q
        else:
            s, c = sincos(g * q)
            i, k = (a + 1) % 3, (a + 2) % 3
            x = c * P[i] - s * P[k]
            P[k] = s * P[i] + c * P[k]
            P[i] = x
        K = Ks[:, j, :, :, None]  # (B, 3, 4, 1)
        x, y, z = P
        P = [K[:, r, 0] * x + K[:, r, 1] * y + K[:, r, 2] * z + K[:, r, 3] for r in range(3)]
    return np.stack(np.broadcast_arrays(*P), axis=-1)
