"""The MuJoCo model (``mujoco.MjSpec``) of any serial arm: true geometry, compliance, probe.

Body tree, one body per joint ``j`` of the (true) :class:`ArmDescription`::

    world
     └ <joint 0>     pos xyz_0, quat R(rpy_0); hinge/slide "<joint 0>" along axis_0
        │              [+ hinge "<joint 0>_elastic" about the same axis: joint elasticity]
        └ [<joint 0>_c1 └ <joint 0>_c2]       bending stations of link 0
           └ <joint 1>  pos xyz_1 (from the link's frame), quat R(rpy_1); ...
              └ ...      site "probe" at the tool point of the last link

so that with every compliance dof at zero the site is exactly the arm's tool point
(``ArmDescription.tips``, the URDF convention). A prismatic joint's qpos is its true travel.

Compliance (:class:`ChainCompliance`): link j (from joint j's origin to joint j+1's, or to
the tool point; length L) bends like the 1P3R arm's links (:mod:`armcal.models.builder`):
two bodies at the Gauss-Legendre stations x = L/2 (1 -/+ 1/sqrt 3), each with two bending
hinges about the normals of the link of stiffness 2EI/L (exact Euler-Bernoulli tip deflection
and slope for end loads), optionally a torsion hinge GJ/L and an axial slide EA/L at the
first station. A revolute joint with an elasticity c [rad/(N m)] gets a second hinge about
its axis of stiffness 1/c: it turns by c times the torque about its axis beyond its
encoder's reading (the encoder joint is held).

Masses: link j's mass and centre of mass from the arm file, lumped as the calibrator's
compliance term lumps them (:func:`armcal.calib.terms.compliance.link_beams`): two point
masses at the link's ends (offset as the centre of mass is from the link's line) with the same
mass and centre of mass; a link that does not bend, or whose centre of mass lies beyond its
ends, carries its mass at its centre of mass. Contacts are off: touches are geometric.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from armcal.calib.kinematics.arm import ArmDescription, matrix_from_rpy

from ..builder import (
    GAUSS,
    TIMESTEP,
    ProbeSpec,
    _normals,
    _set_inertial,
    _visual,
    add_artifacts,
    quat,
)
from ..meshes import point_mass
from .physics import ChainArm

#: radius of the spheres whose inertia a point mass gets [m] (statics do not depend on it)
POINT_RADIUS = 0.02
#: a shorter link carries no bending hinges [m] (as the calibrator's MIN_LINK_LENGTH)
MIN_LINK_LENGTH = 1e-6


@dataclass(frozen=True)
class ChainCompliance:
    """bending (n,): link j bends; elasticity (n,) [rad/(N m)] of joint j (revolute; 0: none);
    torsion / axial hinges at each bending link's first station; stiffness_scale multiplies
    every bending, torsion and axial stiffness."""

    bending: tuple[bool, ...]
    elasticity: tuple[float, ...]
    torsion: bool = False
    axial: bool = False
    stiffness_scale: float = 1.0


def link_ends(arm: ArmDescription) -> list[np.ndarray]:
    """Per joint j: the end (3,) of link j in joint j's frame [m] (joint j+1's origin, or
    the tool point for the last link)."""
    return [arm.joints[j + 1].xyz if j + 1 < arm.n_joints else arm.tool_xyz
            for j in range(arm.n_joints)]


def stylus_direction(arm: ArmDescription) -> np.ndarray:
    """Unit direction (3,) of the probe's shank in the last joint's frame: from that joint's
    origin to the tool point (the last joint's axis when they coincide)."""
    t = np.asarray(arm.tool_xyz, float)
    n = float(np.linalg.norm(t))
    return t / n if n > 1e-9 else arm.joints[-1].axis.copy()


def _spec(name: str, gravity: np.ndarray) -> mujoco.MjSpec:
    spec = mujoco.MjSpec()
    spec.modelname = name
    spec.compiler.degree = False
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.option.timestep = TIMESTEP
    spec.option.gravity = [float(v) for v in gravity]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    return spec


def _spring(body, name: str, kind: str, axis, k: float) -> None:
    """A compliance dof of stiffness ``k`` (armature and damping keep stepping stable and
    have no static effect)."""
    arm_ = k * (10 * TIMESTEP) ** 2
    body.add_joint(name=name, type=(mujoco.mjtJoint.mjJNT_HINGE if kind == "hinge"
                                    else mujoco.mjtJoint.mjJNT_SLIDE),
                   axis=[float(v) for v in axis], stiffness=[k, 0.0, 0.0], armature=arm_,
                   damping=[2 * np.sqrt(k * arm_)], group=3)


def _mass_parts(mass: float | None, com, end: np.ndarray, bends: bool) -> list:
    """[(mass, position (3,)), ...] of link j in its frame (module docstring)."""
    if not mass:
        return []
    com = np.asarray(com, float)
    L2 = float(end @ end)
    frac = float(com @ end) / L2 if L2 > 0 else 0.0
    if not bends or not 0.0 <= frac <= 1.0:
        return [(mass, com)]
    perp = com - frac * end
    return [(mass * (1.0 - frac), perp), (mass * frac, end + perp)]


def _add_joint(body, js, scale: float, elasticity: float) -> None:
    lo, hi = js.lower, js.upper
    if js.kind == "prismatic":
        lo, hi = (1 + scale) * lo, (1 + scale) * hi
    margin = 0.01 if js.kind == "revolute" else 0.001
    body.add_joint(name=js.name, type=(mujoco.mjtJoint.mjJNT_HINGE if js.kind == "revolute"
                                       else mujoco.mjtJoint.mjJNT_SLIDE),
                   axis=[float(v) for v in js.axis], limited=True,
                   range=[lo - margin, hi + margin], damping=[2.0])
    if js.kind == "revolute" and elasticity > 0:
        _spring(body, f"{js.name}_elastic", "hinge", js.axis, 1.0 / elasticity)


def _add_bending(body, name: str, u, tube, length: float, comp: ChainCompliance,
                 first: bool) -> None:
    e, g = tube.material.youngs_modulus, tube.material.shear_modulus
    s = comp.stiffness_scale
    k_bend = s * 2 * e * tube.second_moment / length
    na, nb = _normals(u)
    _spring(body, f"{name}_bend_a", "hinge", na, k_bend)
    _spring(body, f"{name}_bend_b", "hinge", nb, k_bend)
    if first and comp.torsion:
        _spring(body, f"{name}_twist", "hinge", u, s * g * tube.polar_moment / length)
    if first and comp.axial:
        _spring(body, f"{name}_axial", "slide", u, s * e * tube.area / length)


def _add_link(parent, j: int, chain: ChainArm, true: ArmDescription, scales,
              comp: ChainCompliance | None, attach: np.ndarray):
    """Joint j's body at ``attach`` (position in the parent's frame) and its stations.
    Returns (last body, the link's end in that body's frame)."""
    js = true.joints[j]
    end = link_ends(true)[j]
    length = float(np.linalg.norm(end))
    tube = chain.links[j].tube
    bends = bool(comp and comp.bending[j] and tube is not None and length > MIN_LINK_LENGTH)
    body = parent.add_body(name=js.name, pos=attach, quat=quat(matrix_from_rpy(js.rpy)))
    _add_joint(body, js, scales[j], comp.elasticity[j] if comp else 0.0)
    u = end / length if length > 0 else np.array([1.0, 0.0, 0.0])
    stations = [0.0, *(GAUSS if bends else ()), 1.0]
    parts = _mass_parts(true.joints[j].mass, true.joints[j].com, end, bends)
    cur, origin = body, np.zeros(3)
    radius = tube.outer_diameter / 2 if tube is not None else 0.02
    rgba = list(tube.material.rgba) if tube is not None else [0.7, 0.7, 0.72, 1.0]
    for s, (x0, x1) in enumerate(zip(stations[:-1], stations[1:], strict=True)):
        if s > 0:
            cur = cur.add_body(name=f"{js.name}_c{s}", pos=x0 * end - origin)
            origin = x0 * end
            _add_bending(cur, f"{js.name}_c{s}", u, tube, length, comp, first=(s == 1))
        mine = [point_mass(m, 2 * POINT_RADIUS, p - origin) for m, p in parts
                if m > 0 and _segment_of(p, end, stations) == s]
        _set_inertial(cur, mine or [point_mass(1e-6, 2 * POINT_RADIUS, [0.0, 0.0, 0.0])])
        _visual(cur, x0 * end - origin, x1 * end - origin, radius, rgba)
    return cur, end - origin


def _segment_of(p: np.ndarray, end: np.ndarray, stations: list[float]) -> int:
    """The segment (between consecutive stations) a point's projection on the link is in."""
    L2 = float(end @ end)
    frac = float(p @ end) / L2 if L2 > 0 else 0.0
    return int(np.clip(np.searchsorted(stations, frac, side="right") - 1, 0,
                       len(stations) - 2))


def _add_probe(body, tip: np.ndarray, u: np.ndarray, probe: ProbeSpec) -> None:
    """Site ``probe`` at the tool point, the ball and the stylus along ``-u``."""
    body.add_site(name="probe", pos=tip, size=[probe.ball_radius, 0, 0])
    body.add_geom(name="probe_ball", type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=tip,
                  size=[probe.ball_radius, 0, 0], rgba=[0.9, 0.1, 0.1, 1], contype=0,
                  conaffinity=0, group=0)
    body.add_geom(name="stylus", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                  fromto=[*(tip - probe.stylus_length * u), *(tip - 0.5 * probe.ball_radius * u)],
                  size=[probe.stylus_radius, 0, 0], rgba=[0.6, 0.6, 0.65, 1], contype=0,
                  conaffinity=0, group=1)


def build_chain_spec(chain: ChainArm, true: ArmDescription, probe: ProbeSpec,
                     compliance: ChainCompliance | None = None, gravity=(0.0, 0.0, -9.81),
                     scales=None, layout=None, name: str = "armcal_chain") -> mujoco.MjSpec:
    """The arm as an MjSpec: ``true`` geometry (true or nominal) of ``chain``, optional
    compliance, gravity (3,) [m/s^2] in the base frame, prismatic scale errors ``scales``
    (n,) (travel = (1 + scale) reading: the joint's range), artifacts of ``layout``."""
    spec = _spec(name, np.asarray(gravity, float))
    scales = np.zeros(true.n_joints) if scales is None else np.asarray(scales, float)
    parent, attach = spec.worldbody, true.joints[0].xyz
    for j in range(true.n_joints):  # attach: where the next body (or the probe) sits
        parent, attach = _add_link(parent, j, chain, true, scales, compliance, attach)
    _add_probe(parent, attach, stylus_direction(true), probe)
    if layout is not None:
        add_artifacts(spec, layout)
    return spec
