"""Joint elasticity: each revolute joint deflects by a gain times the gravity torque on it.

The dominant non-geometric error of a collaborative robot (harmonic drives, torque sensors):
under gravity joint j turns by ``dtheta_j = k_j tau_j`` beyond its reading, with ``tau_j`` the
gravity torque about joint j's axis of every link it carries::

    tau_j = w_j . ( sum_{l >= j} m_l (c_l - o_j) ) x g

(``w_j``, ``o_j``: joint j's world axis and origin; ``m_l``, ``c_l``: link l's mass and world
centre of mass; ``g``: gravity, base frame). The joint op's value becomes ``reading +
dtheta_j``: a basis term (:mod:`calib.kinematics.chain`), the parameters stay affine.

With the masses known (every link has one): one parameter per revolute joint, the gain
``k_j`` [rad/(N m)], basis ``tau_j(q)`` [N m].

With the masses unknown, the torque is still linear in what is unknown: writing each link's
offset to the next (``o_{l+1} - o_l = R_l t_{l+1}``) in the sum gives
``tau_j = w_j . (sum_{L >= j} R_L H_L) x g`` with ``H_L = h_L + t_{L+1} sum_{l > L} m_l``
(h_L the link's first moment) a constant 3-vector per link, shared by every joint. The
product ``k_j H_L`` is not affine, so it is lumped: per revolute joint j and link L >= j,
three parameters ``p_jLa = k_j |g| H_La`` [rad], basis ``w_j . ((R_L e_a) x g/|g|)``. The rank
rule (:mod:`calib.linalg.subspace`) then finds what the data carry (e.g. nothing for a
vertical first axis, whose torque is zero).

**Three-axis joint compliance** (the term ``elastic3``, masses known): a joint and its
bearings also give about the two axes perpendicular to the joint axis (bearing tilt, the
link's bending at the joint). The gravity moment of the subchain beyond joint j about joint
j's origin, ``M_j = (sum_{l >= j} m_l (c_l - o_j)) x g``, is split in joint j's frame (after
its motion): along the axis it turns the joint (``k_j``, as above); along the two
perpendicular unit vectors ``e_a``, ``e_b`` of the frame (x and y for a z axis; else the
first two columns of the rotation taking z to the axis) it tilts everything beyond by
small rotations ``t_ja (R_j e_a . M_j)`` and ``t_jb (R_j e_b . M_j)`` about those axes
through the joint's origin. Per revolute joint three gains ``k_j``, ``t_ja``, ``t_jb``
[rad/(N m)], basis columns ``w_j . M_j``, ``R_j e_a . M_j``, ``R_j e_b . M_j`` [N m].

The lever arms are the arm's *nominal* geometry (:meth:`calib.kinematics.arm.ArmDescription.
joint_frames` at the readings): a geometric error of a millimetre changes a torque by about
0.1 %, a second-order effect on a deflection of tens of microradians.

Shapes: joints (N, n) SI; basis (N, n_columns); its joint derivative (N, n_columns, n).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics.arm import ArmDescription, rotation_taking


@dataclass(frozen=True)
class ElasticColumn:
    """One basis column: joint j's op; ``link`` L (lumped) or -1 (known masses: the
    torque); ``axis`` a (lumped: the link-frame direction e_a); ``bend`` 0 / 1 (elastic3:
    the moment along e_a / e_b of the joint frame) or -1 (the torque about the axis)."""

    joint: int
    link: int
    axis: int
    bend: int = -1


def bending_axes(axis) -> np.ndarray:
    """(3, 2): the unit vectors e_a, e_b of a joint's frame perpendicular to its unit
    ``axis``: the other two coordinate axes (in order) when the axis is +-x, +-y or +-z, else
    the first two columns of the rotation taking z to the axis."""
    w = np.asarray(axis, dtype=float)
    k = int(np.argmax(np.abs(w)))
    if abs(abs(w[k]) - 1.0) < 1e-12:
        return np.eye(3)[:, [i for i in range(3) if i != k]]
    return rotation_taking(np.array([0.0, 0.0, 1.0]), w)[:, :2]


def elastic_columns(arm: ArmDescription, three_axis: bool = False) -> tuple[ElasticColumn, ...]:
    """The columns of :func:`elastic_basis`, in order: per revolute joint j, its torque
    (masses known; ``three_axis``: then its moments along e_a, e_b) or its links L >= j times
    x, y, z (lumped)."""
    out = []
    for j, js in enumerate(arm.joints):
        if js.kind != "revolute":
            continue
        if arm.has_masses:
            out.append(ElasticColumn(j, -1, -1))
            if three_axis:
                out += [ElasticColumn(j, -1, -1, 0), ElasticColumn(j, -1, -1, 1)]
        else:
            out += [ElasticColumn(j, L, a) for L in range(j, arm.n_joints) for a in range(3)]
    return tuple(out)


def _cross(a, b):
    return np.cross(a, b)


def _motion_of(arm: ArmDescription, R, o, w, k: int, x, attached_to: int, point: bool):
    """d x / d q_k (N, 3) of a world vector (point: a point) x (N, 3) fixed in link
    ``attached_to``: zero unless joint k moves that link (k <= attached_to)."""
    if k > attached_to:
        return np.zeros_like(x)
    if arm.joints[k].kind == "prismatic":
        return w[k] if point else np.zeros_like(x)
    return _cross(w[k], x - o[k]) if point else _cross(w[k], x)


def elastic_basis(arm: ArmDescription, joints: np.ndarray, derivative: bool = False,
                  three_axis: bool = False):
    """(B (N, m), dB (N, m, n) or None): the columns of :func:`elastic_columns` at ``joints``
    (N, n) with the arm's nominal lever arms."""
    q = np.asarray(joints, dtype=float)
    R, o, _ = arm.joint_frames(q)  # (n, N, 3, 3), (n, N, 3)
    w = np.einsum("jnab,jb->jna", R, np.array([js.axis for js in arm.joints]))
    g = np.asarray(arm.gravity, dtype=float)
    cols = elastic_columns(arm, three_axis)
    N, n = len(q), arm.n_joints
    B = np.zeros((N, len(cols)))
    dB = np.zeros((N, len(cols), n)) if derivative else None
    if arm.has_masses:
        com = np.array([R[j] @ js.com + o[j] for j, js in enumerate(arm.joints)])  # (n, N, 3)
        mass = np.array([js.mass for js in arm.joints])
    for c, col in enumerate(cols):
        j = col.joint
        if col.link < 0:  # the torque (or a bending moment) of the known masses
            moment = sum(mass[L] * (com[L] - o[j]) for L in range(j, n))
            # the direction the moment is taken along, and the link it is fixed in: the
            # axis moves with the joints before j, e_a / e_b with joint j too
            if col.bend < 0:
                u, fixed_in = w[j], j - 1
            else:
                e = bending_axes(arm.joints[j].axis)[:, col.bend]
                u, fixed_in = R[j] @ e, j
            B[:, c] = np.einsum("na,na->n", u, _cross(moment, g))
            if derivative:
                for k in range(n):
                    dw = _motion_of(arm, R, o, w, k, u, fixed_in, False)
                    dm = sum(mass[L] * (_motion_of(arm, R, o, w, k, com[L], L, True)
                                        - _motion_of(arm, R, o, w, k, o[j], j - 1, True))
                             for L in range(j, n))
                    dB[:, c, k] = (np.einsum("na,na->n", dw, _cross(moment, g))
                                   + np.einsum("na,na->n", u, _cross(dm, g)))
            continue
        gh = g / np.linalg.norm(g)
        v = R[col.link][:, :, col.axis]  # (N, 3): link L's axis e_a in the world
        B[:, c] = np.einsum("na,na->n", w[j], _cross(v, gh))
        if derivative:
            for k in range(n):
                dw = _motion_of(arm, R, o, w, k, w[j], j - 1, False)
                dv = _motion_of(arm, R, o, w, k, v, col.link, False)
                dB[:, c, k] = (np.einsum("na,na->n", dw, _cross(v, gh))
                               + np.einsum("na,na->n", w[j], _cross(dv, gh)))
    return B, dB
