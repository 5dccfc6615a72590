"""The kinematic models of a 1P3R arm: RPY, rpy+, DH, MDH and POE.

Each model is a named parameter list plus a :class:`calib.kinematics.chain.Chain`. The joint vector
is
q = (d0, theta1, theta2, theta3): d0 the column travel [m], thetas the revolute joints [rad].
The probe centre is the origin of the last frame. Nominal values are *not* here: they are
data (``models/``, or a user's calibration file).

RPY (the paper, with the docs/conventions.md convention), per joint i = 0..3::

    T_i = Rz(alpha_i) Ry(beta_i) Rx(gamma_i) Trans(dx_i, dy_i, dz_i),
    alpha_i += theta_i (i = 1..3),  dz_0 += d0

rpy+ adds to joint 0 the column's travel direction relative to joint 1's axis (two tilts)
and the column's scale: the travel is ``(1 + scale) * d0 * Rx(tilt_x) Ry(tilt_y) e_z`` in
frame 0 (whose z is joint 1's axis). With zero tilts and scale it equals RPY.

DH (standard), per joint: ``Rz(theta_i [+ q_i]) Tz(d_i [+ d0 for i=0]) Tx(a_i) Rx(alpha_i)``.
MDH (Hayati): DH followed by ``Ry(beta_i)``, the rotation that keeps parallel axes (joints 1
and 2; the column and joint 1 are coaxial) continuous.

POE (product of exponentials, zero-reference, all screws in the base frame)::

    P = exp(S0 d0) exp(S1 theta1) exp(S2 theta2) exp(S3 theta3) p_tool

Revolute screw i: unit axis ``w_i = Rx(a_i) Ry(b_i) e_z`` through point ``(x_i, y_i, z_i)``;
prismatic screw: direction ``(1 + scale) Rx(a_0) Ry(b_0) e_z``. Joint zero offsets are absorbed
by the screws (complete). The axis parameterisation is singular only for an axis along +-x.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import fk
from .chain import Chain, Op, rot, trans
from .parameters import Parameter

N_JOINTS = 4
#: the 1P3R arm's joints (names in files, kinds)
PAPER_JOINT_NAMES = ("d0", "theta1", "theta2", "theta3")
PAPER_JOINT_KINDS = ("prismatic", "revolute", "revolute", "revolute")


class ParameterTable:
    """What a model derives from its ``parameters`` (a tuple of :class:`Parameter`) and
    ``name``: names, count, Jacobian column units and the shape check of its inputs."""

    @property
    def n_params(self) -> int:
        return len(self.parameters)

    @property
    def n_joints(self) -> int:
        return self.chain.n_joints

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.parameters]

    @property
    def column_scales(self) -> np.ndarray:
        """SI size of one Jacobian column unit per parameter (1 mrad, 1 mm, 1e-3)."""
        return np.array([p.column_scale for p in self.parameters])

    def index(self, name: str) -> int:
        return self.names.index(name)

    def _check(self, params, joints):
        params = np.asarray(params, dtype=float)
        joints = np.asarray(joints, dtype=float)
        if params.shape[-1:] != (self.n_params,):
            raise ValueError(
                f"{self.name}: params must have shape (..., {self.n_params}), got {params.shape}"
            )
        if joints.ndim != 2 or joints.shape[1] != self.chain.n_joints:
            raise ValueError(f"joints must have shape (N, {self.chain.n_joints}), got "
                             f"{joints.shape}")
        return params, joints


@dataclass(frozen=True)
class KinematicModel(ParameterTable):
    """A kinematic model: named parameters and the chain that maps them to the probe."""

    name: str
    parameters: tuple[Parameter, ...]
    chain: Chain
    description: str = ""
    #: the joints (chain order): names as in files and CLI, kinds revolute | prismatic
    joint_names: tuple[str, ...] = PAPER_JOINT_NAMES
    joint_kinds: tuple[str, ...] = PAPER_JOINT_KINDS
    #: a model of a general arm (:mod:`calib.kinematics.general`): the arm, the names of its
    #: parameter objects in files (joint names, then "tool"), its nominal parameters (SI);
    #: None for the built-in 1P3R models (a list of 4 joint objects, nominal from data)
    arm: object = field(default=None, compare=False)
    groups: tuple[str, ...] | None = None
    nominal_params: np.ndarray | None = field(default=None, compare=False, repr=False)

    #: a geometric model has no error terms (see :mod:`calib.terms.model` for models with terms)
    terms = ()
    harmonics = 0
    compliance = False
    elastic = False
    loads = None

    @property
    def base(self) -> KinematicModel:
        return self

    @property
    def n_base(self) -> int:
        return len(self.parameters)

    def nominal(self, base_params: np.ndarray) -> np.ndarray:
        return np.array(base_params, dtype=float)

    def with_loads(self, loads) -> KinematicModel:
        """A geometric model ignores loads (it has no compliance term)."""
        return self

    def tips(self, params, joints) -> np.ndarray:
        """Probe centres, shape (..., N, 3) [m] (:func:`calib.kinematics.fk.tips`: the compiled
        kernel or its numpy twin, the same bit for bit).

        params: (..., P) SI; joints: (N, 4) = (d0 [m], theta1..3 [rad]).
        """
        params, joints = self._check(params, joints)
        return fk.tips(self.chain, params, joints)

    def tips_reference(self, params, joints) -> np.ndarray:
        """Same as :meth:`tips`, numpy reference implementation."""
        params, joints = self._check(params, joints)
        return self.chain.tips(params, joints)

    def jacobian_params(self, params, joints):
        """(tips (..., N, 3), dP/dp (..., N, 3, P)) [m], [m per SI unit]."""
        params, joints = self._check(params, joints)
        return self.chain.jacobian_params(params, joints)

    def jacobian_joints(self, params, joints):
        """(tips (..., N, 3), dP/dq (..., N, 3, 4))."""
        params, joints = self._check(params, joints)
        return self.chain.jacobian_joints(params, joints)


# ---------------------------------------------------------------------------- builders
class _Builder:
    def __init__(self):
        self.params: list[Parameter] = []
        self.ops: list[Op] = []

    def p(self, name: str, joint: int, key: str, kind: str) -> int:
        self.params.append(Parameter(name, joint, key, kind))
        return len(self.params) - 1

    def build(self, name: str, description: str) -> KinematicModel:
        chain = Chain(tuple(self.ops), len(self.params), N_JOINTS)
        return KinematicModel(name, tuple(self.params), chain, description)


def _rpy_joint(b: _Builder, i: int, plus: bool = False) -> None:
    ia = b.p(f"alpha_{i}", i, "alpha_rad", "angle")
    ib = b.p(f"beta_{i}", i, "beta_rad", "angle")
    ig = b.p(f"gamma_{i}", i, "gamma_rad", "angle")
    ix = b.p(f"dx_{i}", i, "dx_mm", "length")
    iy = b.p(f"dy_{i}", i, "dy_mm", "length")
    iz = b.p(f"dz_{i}", i, "dz_mm", "length")
    b.ops += [
        rot("z", (ia, 1.0), joint=i if i > 0 else -1),
        rot("y", (ib, 1.0)),
        rot("x", (ig, 1.0)),
        trans("x", (ix, 1.0)),
        trans("y", (iy, 1.0)),
    ]
    if i == 0 and plus:
        tx = b.p("tilt_x_0", 0, "tilt_x_rad", "angle")
        ty = b.p("tilt_y_0", 0, "tilt_y_rad", "angle")
        sc = b.p("scale_0", 0, "scale_ppm", "ratio")
        b.ops += [
            trans("z", (iz, 1.0)),
            rot("x", (tx, 1.0)),
            rot("y", (ty, 1.0)),
            trans("z", joint=0, scale=sc),
            rot("y", (ty, -1.0)),
            rot("x", (tx, -1.0)),
        ]
    else:
        b.ops.append(trans("z", (iz, 1.0), joint=0 if i == 0 else -1))


def make_rpy() -> KinematicModel:
    b = _Builder()
    for i in range(N_JOINTS):
        _rpy_joint(b, i)
    return b.build("rpy", "Zhao et al. RPY model, 6 parameters per joint (24)")


def make_rpy_plus() -> KinematicModel:
    b = _Builder()
    for i in range(N_JOINTS):
        _rpy_joint(b, i, plus=True)
    return b.build("rpy+", "RPY plus column travel tilt (2) and column scale (1): 27")


def _dh(modified: bool) -> KinematicModel:
    b = _Builder()
    for i in range(N_JOINTS):
        it = b.p(f"theta_{i}", i, "theta_rad", "angle")
        idd = b.p(f"d_{i}", i, "d_mm", "length")
        ia = b.p(f"a_{i}", i, "a_mm", "length")
        ial = b.p(f"alpha_{i}", i, "alpha_rad", "angle")
        b.ops += [
            rot("z", (it, 1.0), joint=i if i > 0 else -1),
            trans("z", (idd, 1.0), joint=0 if i == 0 else -1),
            trans("x", (ia, 1.0)),
            rot("x", (ial, 1.0)),
        ]
        if modified:
            ib = b.p(f"beta_{i}", i, "beta_rad", "angle")
            b.ops.append(rot("y", (ib, 1.0)))
    if modified:
        return b.build("mdh", "Hayati modified DH (DH + Ry(beta) per joint): 20")
    return b.build("dh", "standard Denavit-Hartenberg: 16")


def make_poe() -> KinematicModel:
    b = _Builder()
    a0 = b.p("axis_a_0", 0, "axis_a_rad", "angle")
    b0 = b.p("axis_b_0", 0, "axis_b_rad", "angle")
    s0 = b.p("scale_0", 0, "scale_ppm", "ratio")
    b.ops += [
        rot("x", (a0, 1.0)),
        rot("y", (b0, 1.0)),
        trans("z", joint=0, scale=s0),
        rot("y", (b0, -1.0)),
        rot("x", (a0, -1.0)),
    ]
    for i in range(1, N_JOINTS):
        ia = b.p(f"axis_a_{i}", i, "axis_a_rad", "angle")
        ib = b.p(f"axis_b_{i}", i, "axis_b_rad", "angle")
        ix = b.p(f"x_{i}", i, "x_mm", "length")
        iy = b.p(f"y_{i}", i, "y_mm", "length")
        iz = b.p(f"z_{i}", i, "z_mm", "length")
        b.ops += [
            trans("x", (ix, 1.0)),
            trans("y", (iy, 1.0)),
            trans("z", (iz, 1.0)),
            rot("x", (ia, 1.0)),
            rot("y", (ib, 1.0)),
            rot("z", joint=i),
            rot("y", (ib, -1.0)),
            rot("x", (ia, -1.0)),
            trans("x", (ix, -1.0)),
            trans("y", (iy, -1.0)),
            trans("z", (iz, -1.0)),
        ]
    for ax in "xyz":
        it = b.p(f"tool_{ax}", 3, f"tool_{ax}_mm", "length")
        b.ops.append(trans(ax, (it, 1.0)))
    return b.build("poe", "product of exponentials, zero reference, base-frame screws: 21")


MODELS: dict[str, KinematicModel] = {
    m.name: m for m in (make_rpy(), make_rpy_plus(), _dh(False), _dh(True), make_poe())
}

