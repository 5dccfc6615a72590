"""Static equilibrium and IK of the true (compliant) arm of any chain, in MuJoCo.

As the 1P3R arm's solver (:mod:`armcal.sim.statics`, whose equilibrium this reuses): the
encoder joints are held, the compliance dofs (link bending, joint elasticity) settle under
gravity and the probing force at the probe centre by ``q_c = (J_c^T F - g_c) / k_c``. The
touch's IK moves every encoder joint by minimum-norm Newton steps ``dq = J^+ e`` from the
planner's nominal configuration, so the true arm's posture stays the operator's.
"""

from __future__ import annotations

import numpy as np

from ..statics import ArmSolver, Equilibrium, NotConverged


class ChainSolver(ArmSolver):
    """The solver of an arm whose encoder joints are ``joints`` (chain order)."""

    def touch(self, target, force, joints0, tol=1e-13, max_iter=40) -> Equilibrium:
        """Encoder joints (n,) that put the loaded, deflected probe centre on ``target``
        (3,) [m], starting at ``joints0`` (n,)."""
        target = np.asarray(target, float)
        force = np.asarray(force, float)
        q = np.array(joints0, float)
        qc = np.zeros(self.n_compliance)
        lo, hi = self.lo, self.hi
        e = np.zeros(3)
        for it in range(1, max_iter + 1):  # noqa: B007 (it is reported)
            self._pose(q, qc)
            f = self._forces(force)
            e = target - self.d.site_xpos[self.site]
            J = self._jac[:, self.v_idx]
            dq = J.T @ np.linalg.solve(J @ J.T, e)
            dc = 0.0
            if f is not None:
                new = f / self.k
                dc = np.max(np.abs(new - qc))
                qc = new
            q += dq
            if np.max(np.abs(dq)) > 1.0 or np.any(q < lo) or np.any(q > hi):
                raise NotConverged("IK left the joint ranges")
            if np.linalg.norm(e) < tol and dc < 1e-15 + 1e-3 * tol:
                break
        else:
            raise NotConverged(f"IK did not converge (residual {np.linalg.norm(e):.3g} m)")
        self._pose(q, qc)
        return Equilibrium(q, qc, self.d.site_xpos[self.site].copy(), it)

    def site_frame(self, joints, qc) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation (3, 3)) of the probe site at ``joints`` with compliance
        dofs ``qc``."""
        self._pose(np.asarray(joints, float), qc)
        return (self.d.site_xpos[self.site].copy(),
                self.d.site_xmat[self.site].reshape(3, 3).copy())
