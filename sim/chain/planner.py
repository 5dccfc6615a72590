"""Configurations of any serial arm for a probe target, spread over its redundancy.

A 6- or 7-axis arm reaches one probe-centre position in a continuum of postures. The planner
chooses one the way an operator would: the stylus within the scenario's largest shank angle
of the surface normal, in a direction drawn at random (polar angle uniform in
[0, max shank], azimuth uniform), and the posture drawn over what that leaves free -- IK with
minimum-norm steps (:func:`armcal.sim.chain.kernels.solve`) from starts drawn uniformly in the
joint ranges, so every elbow and wrist posture that solves the task is reachable. A start is
kept when its posture is feasible: inside the joint ranges less the planner's margins, away
from singularities (the task Jacobian's smallest singular value >= :data:`MIN_SV`), every
link, the stylus and the probe clear of the artifacts and the table by the planner's
clearance, and non-adjacent links clear of each other (self-collision: links as capsules of
their tube's radius). The first feasible posture is taken (the starts being random, it is a
random one of those that solve the task). The true, compliant arm is then solved from it
(:mod:`armcal.sim.chain.statics`).

Link 0 (the base column the first joint turns, for every built-in arm) and the fixed base
are not checked against the table or the artifacts (they stand on the table).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armcal.calib.kinematics.arm import matrix_from_rpy
from armcal.models.builder import ProbeSpec
from armcal.models.chain.builder import link_ends, stylus_direction
from armcal.models.chain.physics import ChainArm

from . import kernels

#: smallest accepted singular value of the planner's task Jacobian [m/rad]
MIN_SV = 0.01
#: feasible postures found per search (the first of random starts is a random posture)
KEEP = 1
#: Gauss-Newton iterations per start
ITERATIONS = 30
#: spacing of the clearance points along a link [m]
POINT_SPACING = 0.03
#: radius of a link without a tube, for collisions [m]
BARE_RADIUS = 0.03
#: clearance between non-adjacent links (self-collision) [m]
SELF_GAP = 0.002


@dataclass(frozen=True, eq=False)
class PlannerArm:
    """The nominal arm as the planner's kernels take it (:mod:`armcal.sim.chain.kernels`)."""

    xyz: np.ndarray
    rot: np.ndarray
    axes: np.ndarray
    prism: np.ndarray
    tool: np.ndarray
    sty: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    wrap: np.ndarray
    counts: np.ndarray  # (n + 2,) points per segment: base, links 0..n-1, stylus
    check: np.ndarray  # (n + 2,) segment checked against the obstacles
    radii: np.ndarray  # (n + 2,) [m]
    pairs: np.ndarray  # (P, 2) non-adjacent segments
    stylus_length: float
    ball_radius: float

    @staticmethod
    def from_chain(chain: ChainArm, probe: ProbeSpec) -> PlannerArm:
        arm = chain.arm
        n = arm.n_joints
        ranges = arm.ranges
        lengths = [float(np.linalg.norm(arm.joints[0].xyz))]
        lengths += [float(np.linalg.norm(e)) for e in link_ends(arm)]
        lengths[-1] = max(lengths[-1] - probe.stylus_length, 0.0)
        lengths.append(probe.stylus_length - probe.ball_radius)
        counts = np.array([max(2, int(np.ceil(L / POINT_SPACING)) + 1) for L in lengths])
        tube_r = [lp.tube.outer_diameter / 2 if lp.tube is not None else BARE_RADIUS
                  for lp in chain.links]
        radii = np.array([tube_r[0], *tube_r, probe.stylus_radius])
        check = np.ones(n + 2, bool)
        check[:2] = False
        return PlannerArm(
            np.array([j.xyz for j in arm.joints]), np.array([matrix_from_rpy(j.rpy)
                                                             for j in arm.joints]),
            np.array([j.axis for j in arm.joints]),
            np.array([k == "prismatic" for k in arm.joint_kinds], np.int64),
            np.array(arm.tool_xyz, float), stylus_direction(arm), ranges[:, 0].copy(),
            ranges[:, 1].copy(),
            np.array([k == "revolute" and r[1] - r[0] >= 2 * np.pi - 1e-9
                      for k, r in zip(arm.joint_kinds, ranges, strict=True)]),
            counts, check, radii, _pairs(lengths, radii, SELF_GAP), probe.stylus_length,
            probe.ball_radius)

    def margins(self, joint_margin: float, column_margin: float) -> np.ndarray:
        """(n,) range margins: a full-turn revolute joint none, else the planner's."""
        return np.where(self.wrap, 0.0, np.where(self.prism.astype(bool), column_margin,
                                                 joint_margin))

    def tips(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(tool point (3,), stylus direction u (3,)) at joints q (n,)."""
        n = len(q)
        return kernels.frames(np.asarray(q, float), self.xyz, self.rot, self.axes, self.prism,
                              self.tool, self.sty, np.empty((n, 3)), np.empty((n, 3)))


def _pairs(lengths: list[float], radii: np.ndarray, gap: float) -> np.ndarray:
    """The segment pairs checked for self-collision: of the segments of non-zero length, those
    that are not neighbours and whose links in between are longer than their radii plus
    ``gap`` (closer ones meet at a joint's housing by design)."""
    real = [s for s, L in enumerate(lengths) if L > 1e-6]
    out = []
    for a in range(len(real)):
        for b in range(a + 2, len(real)):
            between = sum(lengths[s] for s in range(real[a] + 1, real[b]))
            if between > radii[real[a]] + radii[real[b]] + gap:
                out.append((real[a], real[b]))
    return np.array(out, np.int64).reshape(-1, 2)


def stylus_directions(normal, max_shank: float, count: int, rng) -> np.ndarray:
    """(count, 3) stylus directions u (shank -> tip) within ``max_shank`` [rad] of
    ``-normal``: polar angle uniform in [0, max_shank], azimuth uniform (about any pair of
    axes normal to it)."""
    theta = rng.uniform(0.0, max_shank, count)
    phi = rng.uniform(0.0, 2 * np.pi, count)
    z = -np.asarray(normal, float)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = a - (a @ z) * z
    x /= np.linalg.norm(x)
    y = np.array([z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2],
                  z[0] * x[1] - z[1] * x[0]])
    st = np.sin(theta)
    return (np.outer(st * np.cos(phi), x) + np.outer(st * np.sin(phi), y)
            + np.outer(np.cos(theta), z))


def candidates(arm: PlannerArm, target, normal, obstacles, rng, *, n_starts: int,
               max_shank: float, clearance: float, stylus_clearance: float,
               column_margin: float, joint_margin: float, attempts: int = 16) -> np.ndarray:
    """Feasible nominal configurations (K, n) for a probe-centre ``target`` (3,) [m] whose
    outward surface normal is ``normal`` (3,) (module docstring): per attempt a stylus
    direction and ``n_starts`` starts drawn from ``rng``; empty when no attempt finds one."""
    target = np.asarray(target, float)
    n = len(arm.lo)
    need = np.full(len(arm.radii), clearance)
    need[-1] = stylus_clearance
    margin = arm.margins(joint_margin, column_margin)
    for d in stylus_directions(normal, max_shank, attempts, rng):
        starts = rng.uniform(arm.lo + margin, arm.hi - margin, (n_starts, n))
        q = kernels.feasible(starts, arm.xyz, arm.rot, arm.axes, arm.prism, arm.tool,
                             arm.sty, target, d, True, arm.lo, arm.hi, arm.wrap, margin,
                             MIN_SV, ITERATIONS, arm.counts, arm.check, arm.radii, need,
                             arm.pairs, SELF_GAP, arm.stylus_length, arm.ball_radius,
                             np.zeros(3), obstacles.spheres, obstacles.capsules,
                             float(obstacles.table_z), KEEP)
        if len(q):
            return q
    return np.zeros((0, n))
