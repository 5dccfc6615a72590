"""Build the MuJoCo model (``mujoco.MjSpec``) of the true or nominal arm.

Body tree (RPY convention, ``T_i = Rz(alpha_i + theta_i) Ry(beta_i) Rx(gamma_i) Trans(d_i)``)::

    world
     └ carriage      pos R0 d0, quat R0; slide "d0" along Rx(tilt_x) Ry(tilt_y) e_z
        └ link1      hinge "theta1" about z            (frame 0 rotated by theta1)
           └ [link1_c1 └ link1_c2]                     compliance stations of link 1
              └ link2   pos R1 d1, quat R1; hinge "theta2" about z
                 └ ...   link3 likewise; site "probe" at frame 3's origin

With compliance, link i (from joint i's axis to the origin of frame i, length L = |d_i|) gets
two bodies at the Gauss-Legendre stations x = L/2 (1 -/+ 1/sqrt 3), each with two bending hinges
about axes normal to the link (stiffness 2EI/L), optionally a torsion hinge (GJ/L) and an axial
slide (EA/L) at the first station. This lumped beam reproduces Euler-Bernoulli tip deflection
and slope exactly for end loads. Masses and inertias come from trimesh tube meshes plus
lumped joint housings. Contacts are disabled: touches are computed geometrically by ``sim``.

Optional errors no calibration model has (:class:`MountSpec`, :class:`StylusSpec`): a
compliant mount -- body ``column`` between the world and the carriage with two hinges
(``mount_tilt_x``, ``mount_tilt_y``) about the world's horizontal axes at the pivot, so the
column tilts under the moment of everything it carries -- and a bending stylus -- body
``stylus`` at a third of the stylus from its root with two hinges normal to it of stiffness
4EI/(3L), which reproduces the Euler-Bernoulli cantilever's tip deflection P L^3/(3EI) and
slope P L^2/(2EI) exactly for a load at the ball. :func:`length_links` says which link's
length every body offset belongs to (thermal expansion).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .arm import ArmData
from .geometry import TrueGeometry
from .meshes import MassProperties, point_mass, tube_mass

GAUSS = (0.5 * (1 - 1 / np.sqrt(3)), 0.5 * (1 + 1 / np.sqrt(3)))
TIMESTEP = 1e-3


@dataclass(frozen=True)
class ProbeSpec:
    ball_radius: float  # [m]
    stylus_length: float  # [m], part of link 3 next to the ball
    stylus_radius: float  # [m]


@dataclass(frozen=True)
class MountSpec:
    """Rotational stiffness [N m/rad] of the column's mount about world x and y at height
    ``pivot_z`` [m]."""

    stiffness: tuple[float, float]
    pivot_z: float


@dataclass(frozen=True)
class StylusSpec:
    """A bending stylus: Young's modulus [Pa] of its solid round stem (length and radius are
    the ProbeSpec's)."""

    youngs_modulus: float

    def second_moment(self, probe: ProbeSpec) -> float:
        """I = pi d^4 / 64 [m^4] of the stem."""
        return np.pi / 4 * probe.stylus_radius**4

    def stiffness(self, probe: ProbeSpec) -> float:
        """Hinge stiffness 4EI/(3L) [N m/rad] (module docstring)."""
        return 4 * self.youngs_modulus * self.second_moment(probe) / (3 * probe.stylus_length)

    def tip_compliance(self, probe: ProbeSpec) -> float:
        """Euler-Bernoulli tip deflection per lateral force at the ball, L^3/(3EI) [m/N]."""
        return probe.stylus_length**3 / (3 * self.youngs_modulus * self.second_moment(probe))


#: mass of the mount's column body (a point at the pivot: no moment of its own) [kg]
MOUNT_MASS = 0.1
#: density of the probe ball (ruby) [kg/m^3], the stylus body's mass
BALL_DENSITY = 3980.0


@dataclass(frozen=True)
class ComplianceSpec:
    links: tuple[int, ...] = (1, 2, 3)
    torsion: bool = False
    axial: bool = False
    stiffness_scale: float = 1.0
    material: str = ""


def rpy_matrix(a: float, b: float, g: float) -> np.ndarray:
    """Rz(a) Ry(b) Rx(g)."""
    ca, sa, cb, sb, cg, sg = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    return np.array(
        [
            [ca * cb, ca * sb * sg - sa * cg, ca * sb * cg + sa * sg],
            [sa * cb, sa * sb * sg + ca * cg, sa * sb * cg - ca * sg],
            [-sb, cb * sg, cb * cg],
        ]
    )


def quat(r: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r).ravel())
    return q / np.linalg.norm(q)


def _normals(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ref = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(u, ref)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u, e1)


def _set_inertial(body, parts: list[MassProperties]) -> None:
    mp = MassProperties.combine(parts)
    body.explicitinertial = True
    body.mass = mp.mass
    body.ipos = mp.com
    body.iquat = [1.0, 0.0, 0.0, 0.0]
    body.fullinertia = mp.fullinertia()


def _visual(body, a, b, radius, rgba, group=1):
    if np.linalg.norm(np.subtract(b, a)) < 1e-9:
        return
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        fromto=[*a, *b],
        size=[radius, 0, 0],
        rgba=rgba,
        contype=0,
        conaffinity=0,
        group=group,
    )


def build_arm_spec(
    arm: ArmData,
    geometry: TrueGeometry,
    probe: ProbeSpec,
    compliance: ComplianceSpec | None = None,
    gravity: float = 9.81,
    layout=None,
    name: str = "armcal_arm",
    mount: MountSpec | None = None,
    stylus: StylusSpec | None = None,
) -> mujoco.MjSpec:
    """The arm as an MjSpec: ``geometry`` (true or nominal), optional compliance, mount
    compliance, stylus bending and artifacts."""
    spec = _empty_spec(name, gravity)
    _visual(spec.worldbody, [0, 0, arm.column_z[0]], [0, 0, arm.column_z[1]],
            arm.column_diameter / 2, [0.8, 0.8, 0.82, 1.0], group=2)
    base, offset = spec.worldbody, np.zeros(3)
    if mount is not None:
        base, offset = _add_mount(spec.worldbody, mount), np.array([0.0, 0.0, mount.pivot_z])
    parent = _add_carriage(base, arm, geometry, offset)
    attach = (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))  # where link 1's body sits
    for i in (1, 2, 3):
        parent, attach, u = _add_link(parent, i, arm, geometry, compliance, attach)
    _add_probe(parent, attach, u, probe, stylus)
    if layout is not None:
        add_artifacts(spec, layout)
    return spec


def _empty_spec(name: str, gravity: float) -> mujoco.MjSpec:
    """A spec with the compiler and physics options of the arm (SI, radians, no contacts)."""
    spec = mujoco.MjSpec()
    spec.modelname = name
    spec.compiler.degree = False
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.option.timestep = TIMESTEP
    spec.option.gravity = [0.0, 0.0, -gravity]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    return spec


def _add_mount(world, mount: MountSpec):
    """The column body: hinges about world x and y at the pivot (module docstring)."""
    body = world.add_body(name="column", pos=[0.0, 0.0, mount.pivot_z])
    for name, axis, k in (("mount_tilt_x", [1, 0, 0], mount.stiffness[0]),
                          ("mount_tilt_y", [0, 1, 0], mount.stiffness[1])):
        _add_spring(body, name, "hinge", axis, k)
    _set_inertial(body, [point_mass(MOUNT_MASS, 0.05, [0, 0, 0])])
    return body


def _add_carriage(world, arm: ArmData, geometry: TrueGeometry, offset=(0.0, 0.0, 0.0)):
    """The column carriage: frame 0 (R0, R0 d0) with the slide ``d0`` along the true travel
    direction; its qpos is the true travel (1 + scale) d0. ``offset``: where its parent body
    (the world or the mount's column) sits in the world."""
    f0 = geometry.frame(0)
    r0 = rpy_matrix(*f0[:3])
    carriage = world.add_body(name="carriage", pos=r0 @ f0[3:] - np.asarray(offset),
                              quat=quat(r0))
    carriage.add_joint(
        name="d0",
        type=mujoco.mjtJoint.mjJNT_SLIDE,
        axis=geometry.column_direction,
        limited=True,
        range=(1 + geometry.scale) * arm.joint_ranges[0] + [-0.01, 0.01],
        damping=[5.0],
    )
    hd = arm.housing_diameters
    _set_inertial(carriage, [point_mass(arm.housing_masses[0], hd[0], [0, 0, 0])])
    carriage.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[hd[0] / 2, 0, 0],
                      rgba=[0.7, 0.7, 0.72, 1.0], contype=0, conaffinity=0, group=1)
    return carriage


def _add_link(parent, i: int, arm: ArmData, geometry: TrueGeometry,
              compliance: ComplianceSpec | None, attach):
    """Link i (1..3): hinge body ``link{i}`` at ``attach`` (pos, quat in the parent's frame),
    then its compliance stations. Returns (last body, attach point of the next link, unit
    link direction u in the last body's frame)."""
    link = arm.links[i - 1]
    if compliance and compliance.material:
        link = link.with_material(arm.materials[compliance.material])
    fi = geometry.frame(i)
    ri = rpy_matrix(*fi[:3])
    end = ri @ fi[3:]  # origin of frame i in the hinge body's frame
    length = float(np.linalg.norm(end))
    u = end / length if length > 0 else np.array([1.0, 0.0, 0.0])
    body = parent.add_body(name=f"link{i}", pos=attach[0], quat=attach[1])
    body.add_joint(name=f"theta{i}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1],
                   limited=True, range=arm.joint_ranges[i] + [-0.01, 0.01], damping=[2.0])
    comp_links = set(compliance.links) if compliance else set()
    stations = [0.0, *(GAUSS if (i in comp_links and length > 0) else ()), 1.0]
    cur, origin = _add_stations(body, i, arm, link, length, u, stations, compliance)
    return cur, (end - origin, quat(ri)), u


def _add_stations(body, i, arm: ArmData, link, length, u, stations, compliance):
    """The link's segments between ``stations`` (fractions of its length): a compliance body
    at each inner station, tube mass and visual per segment, housings at the joint and the
    probe head. Returns (last body, its origin along the link)."""
    hd = arm.housing_diameters
    ro, rin = link.outer_diameter / 2, link.inner_diameter / 2
    rho, rgba = link.material.density, list(link.material.rgba)
    scale = compliance.stiffness_scale if compliance else 1.0
    housing = [point_mass(arm.housing_masses[i - 1], hd[i - 1], [0, 0, 0])] if i > 1 else []
    cur, origin = body, np.zeros(3)  # origin: where cur's frame sits along the link
    for s, (x0, x1) in enumerate(zip(stations[:-1], stations[1:], strict=True)):
        if s > 0:
            cur = cur.add_body(name=f"link{i}_c{s}", pos=(x0 * length) * u - origin)
            origin = x0 * length * u
            _add_compliance(cur, f"link{i}_c{s}", u, link, length, scale, first=(s == 1),
                            compliance=compliance)
        a, b = x0 * length * u - origin, x1 * length * u - origin
        parts = list(housing) if s == 0 else []
        if length > 0:
            parts.append(tube_mass(ro, rin, a, b, rho))
            _visual(cur, a, b, ro, rgba)
        if i == 3 and s == len(stations) - 2:
            parts.append(point_mass(arm.housing_masses[3], hd[3], b))
        _set_inertial(cur, parts)
    return cur, origin


def _add_probe(body, attach, u, probe: ProbeSpec, stylus: StylusSpec | None = None) -> None:
    """Site ``probe`` at frame 3's origin, the probe ball and the stylus along -u; with
    ``stylus``, the ball and site on a bending ``stylus`` body (module docstring)."""
    tip, tip_quat = attach
    if stylus is not None:
        hinge = tip - (2.0 / 3.0) * probe.stylus_length * u
        body = body.add_body(name="stylus", pos=hinge)
        tip = tip - hinge
        k = stylus.stiffness(probe)
        for name, axis in zip(("stylus_bend_a", "stylus_bend_b"), _normals(u), strict=True):
            _add_spring(body, name, "hinge", axis, k)
        ball = BALL_DENSITY * 4 / 3 * np.pi * probe.ball_radius**3
        _set_inertial(body, [point_mass(ball, 2 * probe.ball_radius, tip)])
    body.add_site(name="probe", pos=tip, quat=tip_quat, size=[probe.ball_radius, 0, 0])
    body.add_geom(name="probe_ball", type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=tip,
                  size=[probe.ball_radius, 0, 0], rgba=[0.9, 0.1, 0.1, 1], contype=0,
                  conaffinity=0, group=0)
    stylus_start = tip - probe.stylus_length * u
    body.add_geom(name="stylus", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                  fromto=[*stylus_start, *(tip - 0.5 * probe.ball_radius * u)],
                  size=[probe.stylus_radius, 0, 0], rgba=[0.6, 0.6, 0.65, 1], contype=0,
                  conaffinity=0, group=1)


def _add_compliance(body, name, u, link, length, scale, first, compliance):
    e, g = link.material.youngs_modulus, link.material.shear_modulus
    k_bend = scale * 2 * e * link.second_moment / length
    dofs = [
        (f"{name}_bend_a", "hinge", _normals(u)[0], k_bend),
        (f"{name}_bend_b", "hinge", _normals(u)[1], k_bend),
    ]
    if first and compliance.torsion:
        dofs.append((f"{name}_twist", "hinge", u, scale * g * link.polar_moment / length))
    if first and compliance.axial:
        dofs.append((f"{name}_axial", "slide", u, scale * e * link.area / length))
    for jn, kind, axis, k in dofs:
        _add_spring(body, jn, kind, axis, k)


def _add_spring(body, name: str, kind: str, axis, k: float) -> None:
    """A compliance dof: a hinge or slide of stiffness ``k`` (armature and damping keep
    stepping stable and have no static effect)."""
    arm_ = k * (10 * TIMESTEP) ** 2
    body.add_joint(
        name=name,
        type=(mujoco.mjtJoint.mjJNT_HINGE if kind == "hinge" else mujoco.mjtJoint.mjJNT_SLIDE),
        axis=axis,
        stiffness=[k, 0.0, 0.0],
        armature=arm_,
        damping=[2 * np.sqrt(k * arm_)],
        group=3,
    )


ENCODER_JOINTS = ("d0", "theta1", "theta2", "theta3")


def length_links(model: mujoco.MjModel, joints: tuple[str, ...] = ENCODER_JOINTS,
                 first: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(per body (nbody,), per site (nsite,)) the link whose length carries its offset from
    its parent body: the link of the parent (the encoder joint that moves it; link 0 for
    bodies fixed to the world or the mount), so the next link's origin and a link's
    compliance stations and probe scale with the link they sit on. Entry -1: the world.
    ``joints``: the encoder joints in chain order, joint j moving link ``j + first`` (the
    1P3R arm: 0, its column is link 0; an arm file: 1, link 0 is its base)."""
    owner = np.zeros(model.nbody, dtype=int)
    moved = {int(model.jnt_bodyid[model.joint(n).id]): j + first for j, n in enumerate(joints)}
    for b in range(1, model.nbody):  # parents come before children in MuJoCo's order
        owner[b] = moved.get(b, owner[model.body_parentid[b]])
    bodies = np.array([owner[model.body_parentid[b]] if b else -1 for b in range(model.nbody)])
    sites = np.array([owner[model.site_bodyid[s]] for s in range(model.nsite)])
    return bodies, sites


def add_artifacts(spec: mujoco.MjSpec, layout) -> None:
    """Static geoms of every artifact part (analytic primitives)."""
    world = spec.worldbody
    for name, kind, *p in layout.parts:
        if kind == "sphere":
            world.add_geom(
                name=name,
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                pos=p[0],
                size=[p[1], 0, 0],
                rgba=[0.85, 0.85, 0.3, 1],
                contype=0,
                conaffinity=0,
            )
        elif kind == "rod":
            world.add_geom(
                name=name,
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                fromto=[*p[0], *p[1]],
                size=[p[2], 0, 0],
                rgba=[0.4, 0.4, 0.4, 1],
                contype=0,
                conaffinity=0,
            )
        elif kind == "box":
            world.add_geom(
                name=name,
                type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=p[0],
                size=p[1],
                rgba=[0.3, 0.3, 0.35, 1],
                contype=0,
                conaffinity=0,
            )
        elif kind == "cone":
            c, axis, _, ball_r, size = p
            world.add_geom(
                name=name,
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                fromto=[*(c - 0.6 * ball_r * axis), *(c - (0.6 * ball_r + size) * axis)],
                size=[size, 0, 0],
                rgba=[0.3, 0.3, 0.35, 1],
                contype=0,
                conaffinity=0,
            )
