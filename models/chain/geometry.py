"""True geometry of a simulated arm read from a file: its nominal chain plus injected errors.

Per joint ``j`` (URDF convention, :mod:`armcal.calib.kinematics.arm`): the origin moves by
``dxyz_j`` [m] and turns by ``drpy_j`` [rad] (added to its roll, pitch, yaw); the joint's
zero moves by ``zero_j`` (a revolute joint's reading 0 is the true angle ``zero_j``: the
origin's rotation becomes ``R(rpy_j + drpy_j) Rot(axis_j, zero_j)``; a prismatic joint's
origin moves by ``zero_j`` along its axis); the tool point moves by ``dtool`` [m]. All of
that is again an :class:`ArmDescription` -- the true arm -- whose general ``rpy`` model
(:func:`armcal.calib.kinematics.general.make_rpy`) has the same parameters as the nominal's,
so its nominal parameter vector is the exact truth of ``rpy``. A prismatic joint's scale
error (travel = (1 + scale) reading) is not geometry: it is the encoder term's
``encoder.<joint>.scale``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.kinematics.arm import (
    ArmDescription,
    axis_rotation,
    matrix_from_rpy,
    rpy_from_matrix,
)


@dataclass(frozen=True)
class ChainErrors:
    """Injected errors (SI): xyz (n, 3) [m], rpy (n, 3) [rad], zeros (n,) [rad or m],
    scales (n,) (prismatic joints; 0 elsewhere), tool (3,) [m]."""

    xyz: np.ndarray
    rpy: np.ndarray
    zeros: np.ndarray
    scales: np.ndarray
    tool: np.ndarray

    @staticmethod
    def none(n: int) -> ChainErrors:
        return ChainErrors(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.zeros(n),
                           np.zeros(3))

    @property
    def geometry_only(self) -> bool:
        """True when no prismatic scale error is injected (the rpy model is then exact)."""
        return not np.any(self.scales)


def true_arm(arm: ArmDescription, errors: ChainErrors) -> ArmDescription:
    """The true arm: ``arm`` with ``errors`` applied (module docstring); name and identity
    kept, so that files of the truth name the nominal arm."""
    joints = []
    for j, js in enumerate(arm.joints):
        R = matrix_from_rpy(js.rpy + errors.rpy[j])
        xyz = js.xyz + errors.xyz[j]
        if js.kind == "revolute":
            R = R @ axis_rotation(js.axis, np.array([errors.zeros[j]]))[0]
        else:
            xyz = xyz + R @ js.axis * errors.zeros[j]
        joints.append(replace(js, xyz=xyz, rpy=rpy_from_matrix(R)))
    return replace(arm, joints=tuple(joints), tool_xyz=arm.tool_xyz + errors.tool)


def _draw(errors, rng: np.random.Generator, shape) -> np.ndarray:
    if errors.distribution == "normal":
        return rng.standard_normal(shape)
    return rng.uniform(-1.0, 1.0, shape)


def joint_index(arm: ArmDescription, key: str, where: str) -> int:
    """The chain index of a joint named ``key`` (a name, or an index 0..n-1)."""
    if key in arm.joint_names:
        return arm.joint_names.index(key)
    if key.isdigit() and int(key) < arm.n_joints:
        return int(key)
    raise ArmcalError(f"{where}.{key}: no such joint; expected a name of "
                      f"{', '.join(arm.joint_names)} or an index 0..{arm.n_joints - 1}")


def draw_chain_errors(arm: ArmDescription, errors, rng: np.random.Generator,
                      where: str) -> ChainErrors:
    """Errors of an :class:`armcal.scenarios.schema.ErrorsConfig` on ``arm`` (random draws
    from ``rng`` in this order: xyz (n, 3), rpy (n, 3), zeros (n,), scales (n,), tool (3,))."""
    n = arm.n_joints
    prismatic = np.array([k == "prismatic" for k in arm.joint_kinds])
    if errors.column_tilt_deg or errors.tilt_x_deg or errors.tilt_y_deg:
        raise ArmcalError(f"{where}: errors: column tilt is the paper arm's; on an arm file an "
                          "axis' direction is its origin's rotation (angle_deg)")
    if errors.frames or any(errors.zeros_deg) or errors.column_zero_mm_value or errors.scale_ppm:
        raise ArmcalError(f"{where}: errors: frames, zeros_deg, column_zero_mm_value and "
                          "scale_ppm are the paper arm's; use [errors.joints.<joint>] and "
                          "errors.tool_mm")
    out = ChainErrors.none(n)
    if errors.mode == "random":
        xyz = errors.length_mm * 1e-3 * _draw(errors, rng, (n, 3))
        rpy = np.radians(errors.angle_deg) * _draw(errors, rng, (n, 3))
        z = _draw(errors, rng, n)
        zeros = np.where(prismatic, errors.column_zero_mm * 1e-3, np.radians(errors.zero_deg)) * z
        scales = np.where(prismatic, errors.column_scale_ppm * 1e-6, 0.0) * _draw(errors, rng, n)
        tool = errors.length_mm * 1e-3 * _draw(errors, rng, 3)
        out = ChainErrors(xyz, rpy, zeros, scales, tool)
    elif errors.mode == "explicit":
        out = _explicit(arm, errors, prismatic, f"{where}: errors.joints")
    elif errors.joints:
        raise ArmcalError(f"{where}: errors.joints: needs mode = \"explicit\"")
    return out


def _explicit(arm: ArmDescription, errors, prismatic: np.ndarray, where: str) -> ChainErrors:
    e = ChainErrors.none(arm.n_joints)
    xyz, rpy, zeros, scales = e.xyz, e.rpy, e.zeros, e.scales
    seen = set()
    for je in errors.joints:
        j = joint_index(arm, je.joint, where)
        if j in seen:
            raise ArmcalError(f"{where}.{je.joint}: joint {arm.joint_names[j]} given twice")
        seen.add(j)
        if (je.zero_deg and prismatic[j]) or ((je.zero_mm or je.scale_ppm) and not prismatic[j]):
            raise ArmcalError(f"{where}.{je.joint}: zero_deg is for a revolute joint, zero_mm "
                              f"and scale_ppm for a prismatic one ({arm.joint_kinds[j]})")
        xyz[j] = np.array(je.xyz_mm) * 1e-3
        rpy[j] = np.radians(je.rpy_deg)
        zeros[j] = je.zero_mm * 1e-3 if prismatic[j] else np.radians(je.zero_deg)
        scales[j] = je.scale_ppm * 1e-6
    return ChainErrors(xyz, rpy, zeros, scales, np.array(errors.tool_mm) * 1e-3)
