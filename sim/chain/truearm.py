"""The true arm of a chain world, for scoring: true probe centres for any joints."""

from __future__ import annotations

import numpy as np

from .statics import ChainSolver
from .world import ChainWorld


class ChainTrueArm:
    """True probe centres of a chain world's arm (the paper arm's: :class:`armcal.sim.TrueArm`).

    ``tip(joints_true)`` takes ideal (error-free) readings (N, n); ``tip_from_measured``
    first removes the encoders' systematic errors (not their noise). ``force`` (3,) or
    (N, 3) [N] is a load at the probe centre (default: gravity only)."""

    def __init__(self, world: ChainWorld):
        self.world = world
        self.solver = ChainSolver(world.spec().compile(), world.arm.joint_names)
        self.scales = world.travel_scales

    def tip(self, joints_true, force=None) -> np.ndarray:
        q = np.atleast_2d(np.asarray(joints_true, float))
        f = np.zeros((len(q), 3)) if force is None else np.broadcast_to(force, (len(q), 3))
        return np.array([self.solver.equilibrium(qi * self.scales, fi).tip
                         for qi, fi in zip(q, f, strict=True)])

    def rigid_tip(self, joints_true) -> np.ndarray:
        q = np.atleast_2d(np.asarray(joints_true, float))
        return np.array([self.solver.rigid_tip(qi * self.scales) for qi in q])

    def tip_from_measured(self, measured, force=None) -> np.ndarray:
        return self.tip(self.world.encoders.true_from_reading(measured), force)
