"""Kinematic chains of elementary transforms: the engine under every model.

Every model in armcal (RPY, rpy+, DH, MDH, POE) is written as a product of elementary
transforms ``E_k``: a rotation about, or a translation along, one local axis (x, y or z). The
value of each is affine in the parameters and (at most) one joint variable::

    v_k = const_k + sum_t coef_kt * p[idx_kt] + q[joint_k] * (1 + p[scale_k])

The probe centre is the image of the origin: ``P = E_1 E_2 ... E_K [0 0 0 1]^T``.

From that one description follow forward kinematics, the analytic Jacobian w.r.t. the
parameters and w.r.t. the joints (screw theory: for a rotation op with world axis w through
world point o, dP/dv = w x (P - o); for a translation op, dP/dv = w), and the fast compiled
FK in :mod:`calib.fastfk`.

Shapes: parameters ``(..., P)``; joints ``(N, 4)`` with q = (d0, theta1, theta2, theta3) in
SI units ([m], [rad]); tips ``(..., N, 3)`` in [m].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

ROT, TRANS = 0, 1
AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class Op:
    """One elementary transform. ``terms`` are (parameter index, coefficient) pairs."""

    kind: int  # ROT or TRANS
    axis: int  # 0, 1, 2
    const: float = 0.0
    terms: tuple[tuple[int, float], ...] = ()
    joint: int = -1
    scale: int = -1  # parameter index multiplying the joint value by (1 + p[scale])


def rot(axis: str, *terms: tuple[int, float], const: float = 0.0, joint: int = -1) -> Op:
    return Op(ROT, AXES[axis], const, tuple(terms), joint)


def trans(axis: str, *terms: tuple[int, float], const: float = 0.0, joint: int = -1,
          scale: int = -1) -> Op:
    return Op(TRANS, AXES[axis], const, tuple(terms), joint, scale)


@dataclass(frozen=True)
class Chain:
    """A product of elementary ops with its arrays packed for vectorised and compiled use."""

    ops: tuple[Op, ...]
    n_params: int
    n_joints: int = 4
    packed: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        k = len(self.ops)
        width = max(1, max(len(o.terms) for o in self.ops))
        tidx = np.full((k, width), -1, dtype=np.int64)
        tcoef = np.zeros((k, width))
        for i, o in enumerate(self.ops):
            for j, (pi, c) in enumerate(o.terms):
                if not 0 <= pi < self.n_params:
                    raise ValueError(f"op {i}: parameter index {pi} out of range")
                tidx[i, j], tcoef[i, j] = pi, c
        joints = [o.joint for o in self.ops if o.joint >= 0]
        if joints != list(range(self.n_joints)):
            raise ValueError("each joint must drive exactly one op, in order 0..n-1")
        packed = dict(
            kind=np.array([o.kind for o in self.ops], dtype=np.int64),
            axis=np.array([o.axis for o in self.ops], dtype=np.int64),
            const=np.array([o.const for o in self.ops], dtype=float),
            tidx=tidx,
            tcoef=tcoef,
            joint=np.array([o.joint for o in self.ops], dtype=np.int64),
            scale=np.array([o.scale for o in self.ops], dtype=np.int64),
        )
        for a in packed.values():
            a.setflags(write=False)
        object.__setattr__(self, "packed", packed)

    # ------------------------------------------------------------------ values
    def op_values(self, params: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """Values of every op: shape (K, ..., N)."""
        params = np.asarray(params, dtype=float)
        joints = np.asarray(joints, dtype=float)
        batch = params.shape[:-1]
        n = joints.shape[0]
        out = np.empty((len(self.ops), *batch, n))
        for k, o in enumerate(self.ops):
            v = np.full(batch, o.const, dtype=float)
            for pi, c in o.terms:
                v = v + c * params[..., pi]
            v = v[..., None]
            if o.joint >= 0:
                mult = 1.0 + params[..., o.scale][..., None] if o.scale >= 0 else 1.0
                v = v + joints[:, o.joint] * mult
            out[k] = np.broadcast_to(v, (*batch, n))
        return out

    # -------------------------------------------------------------- reference FK
    def frames(self, params, joints):
        """Forward pass. Returns (P, W, O): tips (..., N, 3), op world axes (K, ..., N, 3)
        and op world origins (K, ..., N, 3) (the frame *before* each op)."""
        vals = self.op_values(params, joints)
        shape = vals.shape[1:]
        R = np.broadcast_to(np.eye(3), (*shape, 3, 3)).copy()
        o = np.zeros((*shape, 3))
        K = len(self.ops)
        W = np.empty((K, *shape, 3))
        O = np.empty((K, *shape, 3))
        for k, op in enumerate(self.ops):
            a = op.axis
            W[k] = R[..., :, a]
            O[k] = o
            v = vals[k]
            if op.kind == TRANS:
                o = o + R[..., :, a] * v[..., None]
            else:
                i, j = (a + 1) % 3, (a + 2) % 3
                c, s = np.cos(v)[..., None], np.sin(v)[..., None]
                ci, cj = R[..., :, i].copy(), R[..., :, j].copy()
                R[..., :, i] = c * ci + s * cj
                R[..., :, j] = -s * ci + c * cj
        return o, W, O

    def tips(self, params, joints):
        """Probe centres (..., N, 3) in [m] (reference implementation, numpy)."""
        return self.frames(params, joints)[0]

    def _op_derivatives(self, P, W, O):
        """dP/dv_k for every op: (K, ..., N, 3)."""
        D = W.copy()
        rot_ops = self.packed["kind"] == ROT
        D[rot_ops] = np.cross(W[rot_ops], P[None] - O[rot_ops])
        return D

    def jacobian_params(self, params, joints):
        """Tips (..., N, 3) and dP/dp (..., N, 3, P)."""
        params = np.asarray(params, dtype=float)
        joints = np.asarray(joints, dtype=float)
        P, W, O = self.frames(params, joints)
        D = self._op_derivatives(P, W, O)
        J = np.zeros((*P.shape, self.n_params))
        for k, op in enumerate(self.ops):
            for pi, c in op.terms:
                J[..., pi] += c * D[k]
            if op.scale >= 0:
                J[..., op.scale] += D[k] * joints[:, op.joint][:, None]
        return P, J

    def jacobian_joints(self, params, joints):
        """Tips (..., N, 3) and dP/dq (..., N, 3, 4)."""
        params = np.asarray(params, dtype=float)
        P, W, O = self.frames(params, joints)
        D = self._op_derivatives(P, W, O)
        J = np.zeros((*P.shape, self.n_joints))
        for k, op in enumerate(self.ops):
            if op.joint >= 0:
                mult = 1.0 + params[..., op.scale][..., None, None] if op.scale >= 0 else 1.0
                J[..., op.joint] = D[k] * mult
        return P, J
