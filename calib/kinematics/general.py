"""The kinematic models of any serial arm (:class:`calib.kinematics.arm.ArmDescription`).

Each model is a :class:`calib.kinematics.models.KinematicModel`: a product of elementary ops
(:mod:`calib.kinematics.chain`) whose values are affine in named parameters, here with the
arm's nominal values as its ``nominal_params`` (parameters are absolute, as in the 1P3R
models). Parameter names are ``<joint>.<name>`` and ``tool.<name>``; in files they sit in one
object per joint (and ``tool``), keys with units (``x_mm``, ``roll_rad``).

``rpy`` (the URDF convention), per joint j::

    Tx(x) Ty(y) Tz(z) Rz(yaw) Ry(pitch) Rx(roll)  A_j Motion(q_j) A_j^T

with ``A_j`` a constant rotation taking the op's axis to the joint's axis (none when the axis
is +x, +y or +z), then the tool point ``Tx Ty Tz``: 6 per joint + 3.

``dh`` (standard Denavit-Hartenberg): a constant base frame (z along joint 0's axis), then per
joint ``Rz(theta [+ q]) Tz(d [+ q]) Tx(a) Rx(alpha)`` with the nominal from the common normals
of consecutive nominal axes (parallel axes: the normal through the previous origin;
intersecting: a = 0), the last joint's row at zero, then the tool point: 4 per joint + 3.

``mdh`` (Hayati): as ``dh``, but where consecutive axes are parallel or within
:data:`MDH_PARALLEL_DEG` of it the row is ``Rz(theta [+ q]) Tz(d) Tx(a) Rx(alpha) Ry(beta)``
with Hayati's nominal (the next frame where the next axis meets the plane normal to this one
through this frame's origin: d = 0, and no far-away common normal).

``poe`` (product of exponentials, zero reference, base-frame screws)::

    P = exp(S_0 q_0) ... exp(S_{n-1} q_{n-1}) p_tool,
    exp(S_j q) = T(p_j) N_j Rx(a_j) Ry(b_j) Motion(q) Ry(-b_j) Rx(-a_j) N_j^T T(-p_j)

with ``N_j`` the constant rotation taking z to the nominal axis, (a_j, b_j) the axis' tilts
from it (nominal 0), p_j a point on the axis (a prismatic joint: direction only, and a
scale): 5 per revolute joint (3 + 1 scale for a prismatic one) + 3.

Which parameters the data determine is left to the rank rule (:mod:`calib.linalg.subspace`):
every model here is complete and over-parameterised.
"""

from __future__ import annotations

import math

import numpy as np

from .arm import ArmDescription, rot_x, rot_y, rot_z, rotation_taking, rpy_from_matrix
from .chain import Chain, Op, rot, trans
from .models import KinematicModel
from .parameters import Parameter

GENERAL_MODELS = ("rpy", "dh", "mdh", "poe")
#: consecutive axes within this angle of parallel get Hayati's row in ``mdh``
MDH_PARALLEL_DEG = 10.0
#: sin of the angle below which two axes count as exactly parallel (DH's common normal)
PARALLEL_SIN = 1e-9
#: shorter common normals count as zero (intersecting axes) [m]
ZERO_LENGTH = 1e-12
_AXIS_TOL = 1e-12


class _Builder:
    """Parameters with nominal values, and ops."""

    def __init__(self, arm: ArmDescription):
        self.arm = arm
        self.groups = (*arm.joint_names, "tool")
        self.params: list[Parameter] = []
        self.nominal: list[float] = []
        self.ops: list[Op] = []

    def p(self, group: int, short: str, kind: str, nominal: float) -> int:
        unit = {"angle": "rad", "length": "mm", "ratio": "ppm"}[kind]
        self.params.append(Parameter(f"{self.groups[group]}.{short}", group,
                                     f"{short}_{unit}", kind))
        self.nominal.append(float(nominal))
        return len(self.params) - 1

    def const_rotation(self, R: np.ndarray, inverse: bool = False) -> None:
        """Ops of the constant rotation R (or R^T): Rz Ry Rx of its roll-pitch-yaw."""
        r, p, y = rpy_from_matrix(R)
        seq = [("z", y), ("y", p), ("x", r)]
        if inverse:
            seq = [(a, -v) for a, v in reversed(seq)]
        self.ops += [rot(a, const=v) for a, v in seq if v != 0.0]

    def const_translation(self, t: np.ndarray) -> None:
        self.ops += [trans(a, const=float(v)) for a, v in zip("xyz", t, strict=True) if v != 0.0]

    def tool(self, point: np.ndarray) -> None:
        n = len(self.groups) - 1
        for a, v in zip("xyz", point, strict=True):
            self.ops.append(trans(a, (self.p(n, a, "length", v), 1.0)))

    def build(self, name: str, description: str) -> KinematicModel:
        arm = self.arm
        chain = Chain(tuple(self.ops), len(self.params), arm.n_joints)
        nominal = np.array(self.nominal)
        nominal.setflags(write=False)
        return KinematicModel(name, tuple(self.params), chain, description, arm.joint_names,
                              arm.joint_kinds, arm, self.groups, nominal)


def _motion(b: _Builder, j: int, axis_index: int, scale: int = -1) -> Op:
    kind = b.arm.joints[j].kind
    a = "xyz"[axis_index]
    return trans(a, joint=j, scale=scale) if kind == "prismatic" else rot(a, joint=j)


def _aligned_axis(w: np.ndarray) -> int | None:
    """k when w is +e_k (to 1e-12), else None."""
    for k in range(3):
        if abs(w[k] - 1.0) < _AXIS_TOL and np.all(np.abs(np.delete(w, k)) < _AXIS_TOL):
            return k
    return None


def axis_alignment(w: np.ndarray) -> tuple[int, np.ndarray]:
    """(local axis index of the motion op, R with R e_index = w) of a joint with unit axis
    w: the axis itself when it is +x, +y or +z (R = I), else z and the rotation taking z to
    w (what :func:`make_rpy` inserts around the motion and what the exports undo)."""
    k = _aligned_axis(w)
    if k is not None:
        return k, np.eye(3)
    return 2, rotation_taking(np.array([0.0, 0.0, 1.0]), w)


# ---------------------------------------------------------------------------------- RPY
def make_rpy(arm: ArmDescription) -> KinematicModel:
    b = _Builder(arm)
    for j, js in enumerate(arm.joints):
        for a, v in zip("xyz", js.xyz, strict=True):
            b.ops.append(trans(a, (b.p(j, a, "length", v), 1.0)))
        roll, pitch, yaw = js.rpy
        iy, ip, ir = (b.p(j, "yaw", "angle", yaw), b.p(j, "pitch", "angle", pitch),
                      b.p(j, "roll", "angle", roll))
        b.ops += [rot("z", (iy, 1.0)), rot("y", (ip, 1.0)), rot("x", (ir, 1.0))]
        k, A = axis_alignment(js.axis)
        if k == 2 and not np.array_equal(A, np.eye(3)):
            b.const_rotation(A)
        b.ops.append(_motion(b, j, k))
        if k == 2 and not np.array_equal(A, np.eye(3)):
            b.const_rotation(A, inverse=True)
    b.tool(arm.tool_xyz)
    n = arm.n_joints
    return b.build("rpy", f"URDF-convention frame errors, 6 per joint + tool 3 ({6 * n + 3})")


# ----------------------------------------------------------------------------- DH / MDH
def _world_axes(arm: ArmDescription):
    """Nominal joint axes at q = 0: unit directions (n, 3), points on them (n, 3), tool (3,)."""
    R, o, tip = arm.joint_frames(np.zeros((1, arm.n_joints)))
    w = np.array([R[j, 0] @ js.axis for j, js in enumerate(arm.joints)])
    return w / np.linalg.norm(w, axis=1)[:, None], o[:, 0], tip[0]


def _base_frame(w0: np.ndarray, p0: np.ndarray) -> np.ndarray:
    """The DH base frame (4, 4): z along joint 0's axis, origin the foot of the world
    origin on it, x the world x (or y) made normal to z."""
    z = w0
    o = p0 - (p0 @ z) * z
    e = np.eye(3)[0] if abs(z[0]) < 0.9 else np.eye(3)[1]
    x = e - (e @ z) * z
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = o
    return T


def _angle_about(u, v, axis) -> float:
    """Signed angle from u to v about ``axis`` (all (3,), u and v normal to the axis)."""
    return math.atan2(float(np.cross(u, v) @ axis), float(u @ v))


def _dh_row(T: np.ndarray, p: np.ndarray, w: np.ndarray):
    """(theta, d, a, alpha) of the DH row from frame T (z = this joint's axis) to the next
    axis (point p, direction w): its common normal."""
    O, X, Z = T[:3, 3], T[:3, 0], T[:3, 2]
    c = np.cross(Z, w)
    s = float(np.linalg.norm(c))
    if s < PARALLEL_SIN:  # parallel: the normal through O
        foot1, foot2 = O, p + float((O - p) @ w) * w
    else:
        d0 = p - O
        foot1 = O + float(np.cross(d0, w) @ c) / s**2 * Z
        foot2 = p + float(np.cross(d0, Z) @ c) / s**2 * w
    v = foot2 - foot1
    a = float(np.linalg.norm(v))
    if a > ZERO_LENGTH:
        Xn = v / a
    elif s >= PARALLEL_SIN:
        Xn, a = c / s, 0.0
    else:
        Xn, a = X, 0.0
    Xn = Xn - (Xn @ Z) * Z
    Xn /= np.linalg.norm(Xn)
    return _angle_about(X, Xn, Z), float((foot1 - O) @ Z), a, _angle_about(Z, w, Xn)


def _hayati_row(T: np.ndarray, p: np.ndarray, w: np.ndarray):
    """(theta, a, alpha, beta) of Hayati's row (d = 0) from frame T to the next axis (p, w)
    for near-parallel axes: the next origin is where that axis meets the plane normal to z
    through T's origin."""
    O, X, Z = T[:3, 3], T[:3, 0], T[:3, 2]
    t = float((O - p) @ Z) / float(w @ Z)
    v = p + t * w - O
    a = float(np.linalg.norm(v))
    Xn = v / a if a > ZERO_LENGTH else X
    if a <= ZERO_LENGTH:
        a = 0.0
    theta = _angle_about(X, Xn, Z)
    Yn = np.cross(Z, Xn)
    ux, uy, uz = float(w @ Xn), float(w @ Yn), float(w @ Z)
    return theta, a, math.atan2(-uy, uz), math.asin(max(-1.0, min(1.0, ux)))


def _row_transform(theta, d, a, alpha, beta=0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rot_z(theta) @ rot_x(alpha) @ rot_y(beta)
    T[:3, 3] = rot_z(theta) @ np.array([a, 0.0, d])
    return T


def _dh(arm: ArmDescription, modified: bool) -> KinematicModel:
    b = _Builder(arm)
    w, p, tip = _world_axes(arm)
    T = _base_frame(w[0], p[0])
    b.const_translation(T[:3, 3])
    b.const_rotation(T[:3, :3])
    n = arm.n_joints
    for j in range(n):
        hayati = False
        if j == n - 1:
            theta = d = a = alpha = beta = 0.0
        else:
            cos_angle = abs(float(w[j + 1] @ T[:3, 2]))
            hayati = modified and cos_angle >= math.cos(math.radians(MDH_PARALLEL_DEG))
            if hayati:
                theta, a, alpha, beta = _hayati_row(T, p[j + 1], w[j + 1])
                d = 0.0
            else:
                theta, d, a, alpha = _dh_row(T, p[j + 1], w[j + 1])
                beta = 0.0
        prismatic = arm.joints[j].kind == "prismatic"
        it, idd = b.p(j, "theta", "angle", theta), b.p(j, "d", "length", d)
        ia, ial = b.p(j, "a", "length", a), b.p(j, "alpha", "angle", alpha)
        b.ops += [rot("z", (it, 1.0), joint=-1 if prismatic else j),
                  trans("z", (idd, 1.0), joint=j if prismatic else -1),
                  trans("x", (ia, 1.0)), rot("x", (ial, 1.0))]
        if hayati:
            b.ops.append(rot("y", (b.p(j, "beta", "angle", beta), 1.0)))
        T = T @ _row_transform(theta, d, a, alpha, beta)
    b.tool(T[:3, :3].T @ (tip - T[:3, 3]))
    if modified:
        return b.build("mdh", "Hayati modified DH (beta where consecutive axes are parallel "
                              f"within {MDH_PARALLEL_DEG:g} deg) + tool 3")
    return b.build("dh", f"standard Denavit-Hartenberg, 4 per joint + tool 3 ({4 * n + 3})")


# ----------------------------------------------------------------------------------- POE
def make_poe(arm: ArmDescription) -> KinematicModel:
    b = _Builder(arm)
    w, p, tip = _world_axes(arm)
    for j, js in enumerate(arm.joints):
        N = rotation_taking(np.array([0.0, 0.0, 1.0]), w[j])
        prismatic = js.kind == "prismatic"
        pts = [] if prismatic else [b.p(j, a, "length", v) for a, v in zip("xyz", p[j],
                                                                         strict=True)]
        ia, ib = b.p(j, "axis_a", "angle", 0.0), b.p(j, "axis_b", "angle", 0.0)
        sc = b.p(j, "scale", "ratio", 0.0) if prismatic else -1
        b.ops += [trans(a, (i, 1.0)) for a, i in zip("xyz", pts, strict=False)]
        b.const_rotation(N)
        b.ops += [rot("x", (ia, 1.0)), rot("y", (ib, 1.0)), _motion(b, j, 2, sc),
                  rot("y", (ib, -1.0)), rot("x", (ia, -1.0))]
        b.const_rotation(N, inverse=True)
        b.ops += [trans(a, (i, -1.0)) for a, i in zip("xyz", pts, strict=False)]
    b.tool(tip)
    return b.build("poe", "product of exponentials, zero reference, base-frame screws + tool 3")


_MAKERS = {"rpy": make_rpy, "dh": lambda arm: _dh(arm, False),
           "mdh": lambda arm: _dh(arm, True), "poe": make_poe}
_CACHE: dict = {}


def general_model(arm: ArmDescription, name: str) -> KinematicModel:
    """The geometric model ``name`` (one of :data:`GENERAL_MODELS`) of ``arm`` (cached per
    arm object)."""
    key = (id(arm), name)
    hit = _CACHE.get(key)
    if hit is None or hit[0] is not arm:
        hit = _CACHE[key] = (arm, _MAKERS[name](arm))  # keeps the arm: its id is not reused
    return hit[1]


def motion_frames(model: KinematicModel) -> list[tuple[int, np.ndarray]]:
    """Per joint of a general model: (local axis index of its motion op, R with R e_index =
    the arm's axis) -- what re-expresses a collapsed chain's segments as URDF joint origins
    with the arm's own axes (:mod:`armcal.models.arms.export`)."""
    out = []
    for j, js in enumerate(model.arm.joints):
        k = next(o.axis for o in model.chain.ops if o.joint == j)
        out.append((k, rotation_taking(np.eye(3)[k], js.axis)))
    return out
