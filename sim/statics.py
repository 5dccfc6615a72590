"""Static equilibrium and inverse kinematics of the true (compliant) arm in MuJoCo.

Encoder joints are held (the operator's hand supplies their torques); the compliance dofs
settle under gravity plus the probing reaction force at the probe centre. Each iteration::

    kinematics -> probe position p, Jacobian J (3, nv), gravity forces g = qfrc_bias(qvel=0)
    q_c  <- (J_c^T F - g_c) / k_c                 (spring balance, exact for a fixed pose)
    theta <- theta + J_theta^{-1} (target - p)    (IK on theta1..3; the column d0 is fixed)

converges to machine precision in a few iterations (the compliance barely changes with the
pose). Joint vector convention: q = (travel d0 [m], theta1..3 [rad]) = MuJoCo qpos of the
joints ``d0``, ``theta1..3``.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

JOINTS = ("d0", "theta1", "theta2", "theta3")


class NotConverged(RuntimeError):
    pass


@dataclass
class Equilibrium:
    joints: np.ndarray  # (4,) encoder joints (travel, thetas)
    compliance: np.ndarray  # (nc,) compliance dof values
    tip: np.ndarray  # (3,) probe centre [m]
    iterations: int


class ArmSolver:
    """One MjModel/MjData pair with the arm's index bookkeeping. ``joints``: the names of the
    encoder joints in chain order (default the 1P3R arm's); every other joint is a
    compliance dof."""

    def __init__(self, model: mujoco.MjModel, joints: tuple[str, ...] = JOINTS):
        self.m = model
        self.d = mujoco.MjData(model)
        self.joints = tuple(joints)
        self.q_idx = np.array([model.joint(n).qposadr[0] for n in joints])
        self.v_idx = np.array([model.joint(n).dofadr[0] for n in joints])
        comp = [j for j in range(model.njnt) if model.joint(j).name not in joints]
        self.c_q = np.array([model.jnt_qposadr[j] for j in comp], dtype=int)
        self.c_v = np.array([model.jnt_dofadr[j] for j in comp], dtype=int)
        self.k = np.array([model.jnt_stiffness[j] for j in comp], dtype=float)
        self.site = model.site("probe").id
        self._jac = np.zeros((3, model.nv))
        self._bias = np.zeros(model.nv)
        self.has_gravity = bool(np.any(model.opt.gravity != 0))
        self.lo, self.hi = model.jnt_range[[model.joint(n).id for n in joints]].T.copy()

    @property
    def n_compliance(self) -> int:
        return len(self.k)

    def _pose(self, joints, qc):
        d = self.d
        d.qpos[:] = 0.0
        d.qpos[self.q_idx] = joints
        if len(qc):
            d.qpos[self.c_q] = qc
        mujoco.mj_kinematics(self.m, d)
        mujoco.mj_comPos(self.m, d)

    def _forces(self, force):
        """Compliance dof forces of gravity + probe force, and the probe Jacobian."""
        mujoco.mj_jacSite(self.m, self.d, self._jac, None, self.site)
        if not len(self.k):
            return None
        f = self._jac[:, self.c_v].T @ force
        if self.has_gravity:
            mujoco.mj_rne(self.m, self.d, 0, self._bias)
            f = f - self._bias[self.c_v]
        return f

    def rigid_tip(self, joints) -> np.ndarray:
        """Probe centre with every compliance dof at zero (the rigid arm) [m]."""
        self._pose(np.asarray(joints, float), np.zeros(self.n_compliance))
        return self.d.site_xpos[self.site].copy()

    def equilibrium(self, joints, force=None, tol=1e-14, max_iter=50) -> Equilibrium:
        """Settle the compliance at fixed encoder ``joints`` (4,) under ``force`` (3,) [N]."""
        joints = np.asarray(joints, float)
        force = np.zeros(3) if force is None else np.asarray(force, float)
        qc = np.zeros(self.n_compliance)
        for it in range(1, max_iter + 1):
            self._pose(joints, qc)
            f = self._forces(force)
            if f is None:
                return Equilibrium(joints, qc, self.d.site_xpos[self.site].copy(), it)
            new = f / self.k
            step = np.max(np.abs(new - qc))
            qc = new
            if step < tol:
                self._pose(joints, qc)
                return Equilibrium(joints, qc, self.d.site_xpos[self.site].copy(), it)
        raise NotConverged("static equilibrium did not converge")

    def touch(self, target, force, joints0, tol=1e-13, max_iter=30) -> Equilibrium:
        """Encoder joints that put the loaded, deflected probe centre on ``target`` (3,).

        The column travel joints0[0] is kept; theta1..3 start at joints0[1:].
        """
        target = np.asarray(target, float)
        force = np.asarray(force, float)
        q = np.array(joints0, float)
        qc = np.zeros(self.n_compliance)
        lo, hi = self.lo, self.hi
        for it in range(1, max_iter + 1):  # noqa: B007 (it is reported)
            self._pose(q, qc)
            f = self._forces(force)
            p = self.d.site_xpos[self.site]
            e = target - p
            dq = np.linalg.solve(self._jac[:, self.v_idx[1:]], e)
            dc = 0.0
            if f is not None:
                new = f / self.k
                dc = np.max(np.abs(new - qc))
                qc = new
            q[1:] += dq
            if np.max(np.abs(dq)) > 1.0 or np.any(q < lo) or np.any(q > hi):
                raise NotConverged("IK left the joint ranges")
            if np.linalg.norm(e) < tol and dc < 1e-15 + 1e-3 * tol:
                break
        else:
            raise NotConverged(f"IK did not converge (residual {np.linalg.norm(e):.3g} m)")
        self._pose(q, qc)
        return Equilibrium(q, qc, self.d.site_xpos[self.site].copy(), it)
