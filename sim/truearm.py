"""The true arm of a simulated world, for scoring: true probe centres for any joints."""

from __future__ import annotations

import numpy as np

from armcal.calib.analysis.floor import WORKSPACE_MARGIN, workspace_joints
from armcal.scenarios.schema import Scenario

from .statics import ArmSolver
from .world import World, build_world


class TrueArm:
    """The true arm of a world, for scoring: true probe centres for any joints.

    ``tip(joints_true)`` takes ideal (error-free) readings (N, 4); ``tip_from_measured``
    first removes the encoders' systematic errors (not their noise). ``force`` (3,) or
    (N, 3) [N] is a load at the probe centre (default: gravity only). With a thermal drift
    the arm is at the session's mean temperature (``thermal.offset_k``).
    """

    def __init__(self, world: World):
        self.world = world
        self.solver = ArmSolver(world.spec().compile())
        self.scale = 1.0 + world.geometry.scale
        if world.thermal is not None:
            s = world.thermal.scales(world.thermal.offset)
            self.solver.set_length_scales(s)
            self.scale *= s[0]

    def approach(self, joints_true, normals) -> np.ndarray:
        """(N, 4) joint change per metre of probe travel along ``-normals`` (N, 3) at the
        (gravity-loaded) poses of ideal readings ``joints_true`` (N, 4)."""
        q = np.atleast_2d(np.asarray(joints_true, float))
        out = np.empty((len(q), 4))
        for i, (qi, n) in enumerate(zip(q, np.atleast_2d(normals), strict=True)):
            qq = qi.copy()
            qq[0] *= self.scale
            eq = self.solver.equilibrium(qq)
            out[i] = self.solver.approach(eq.joints, eq.compliance, n)
        return out

    def tip(self, joints_true, force=None) -> np.ndarray:
        q = np.atleast_2d(np.asarray(joints_true, float))
        f = np.zeros((len(q), 3)) if force is None else np.broadcast_to(force, (len(q), 3))
        out = np.empty((len(q), 3))
        for i, (qi, fi) in enumerate(zip(q, f, strict=True)):
            qq = qi.copy()
            qq[0] *= self.scale
            out[i] = self.solver.equilibrium(qq, fi).tip
        return out

    def rigid_tip(self, joints_true) -> np.ndarray:
        q = np.atleast_2d(np.asarray(joints_true, float)).copy()
        q[:, 0] *= self.scale
        return np.array([self.solver.rigid_tip(qi) for qi in q])

    def tip_from_measured(self, measured, force=None) -> np.ndarray:
        return self.tip(self.world.encoders.true_from_reading(measured), force)

    def random_joints(self, n: int, rng: np.random.Generator,
                      margin: float = WORKSPACE_MARGIN) -> np.ndarray:
        """(n, 4) random ideal joint readings inside the joint ranges: the one workspace
        sampler, :func:`armcal.calib.analysis.floor.workspace_joints`."""
        return workspace_joints(self.world.arm.joint_ranges, n, rng, margin)


def true_tips(scenario: Scenario, seed: int | None, measured_joints, force=None) -> np.ndarray:
    """True probe centres (N, 3) [m] for measured joints (N, 4), encoder systematics removed."""
    return TrueArm(build_world(scenario, seed)).tip_from_measured(measured_joints, force)
