"""A scenario made concrete: the drawn true geometry, encoders and artifact layout.

Every random draw comes from ``numpy.random.SeedSequence(seed, spawn_key=...)`` streams:
``(0,)`` geometry errors, ``(1,)`` encoder harmonics, ``(3, p)`` the random touch plan of
placement p, ``(2, p, t)`` configuration choice and read noise of touch t of placement p,
``(4, p, t)`` its probe-force scatter (drawn only when the scenario asks for scatter).
So the same seed gives the same arm, and a touch's result does not depend on which process
simulates it or in which order.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from armcal.models.arm import ArmData, load_arm
from armcal.models.artifacts import Layout, layout
from armcal.models.builder import ComplianceSpec, ProbeSpec, build_arm_spec
from armcal.models.encoder import EncoderSet, draw_encoders
from armcal.models.geometry import TrueGeometry, draw_geometry
from armcal.scenarios.schema import Scenario

from .planner import NominalArm


def stream(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=tuple(key)))


def probe_forces(world, normals: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N, 3) [N] the reaction on the probe of touches along the outward unit ``normals``
    (N, 3): ``probe.force_n`` along each, with the scenario's touch-to-touch scatter --
    magnitude x (1 + force_scatter z), direction tilted by a Gaussian tangent vector of sd
    ``force_angle_scatter_deg`` per axis. Without scatter nothing is drawn from ``rng``."""
    normals = np.atleast_2d(np.asarray(normals, float))
    p = world.scenario.probe
    if not (p.force_scatter or p.force_angle_scatter_deg) or not world.force:
        return world.force * normals
    tilt = np.radians(p.force_angle_scatter_deg) * rng.standard_normal(normals.shape)
    tilt -= np.einsum("ni,ni->n", tilt, normals)[:, None] * normals  # tangent part
    d = normals + tilt
    d /= np.linalg.norm(d, axis=1)[:, None]
    size = np.maximum(1.0 + p.force_scatter * rng.standard_normal(len(d)), 0.0)
    return world.force * size[:, None] * d


@dataclass(frozen=True)
class World:
    """Everything that is true about one simulated run (SI)."""

    scenario: Scenario
    seed: int
    arm: ArmData
    geometry: TrueGeometry
    encoders: EncoderSet
    layout: Layout
    probe: ProbeSpec
    compliance: ComplianceSpec | None
    gravity: float
    force: float  # probing force [N]

    @property
    def rpy_exact(self) -> bool:
        return self.geometry.rpy_exact and self.encoders.exact and self.compliance is None

    def spec(self, with_artifacts: bool = False) -> mujoco.MjSpec:
        """MjSpec of the true arm (errors + compliance)."""
        return build_arm_spec(
            self.arm,
            self.geometry,
            self.probe,
            self.compliance,
            self.gravity,
            self.layout if with_artifacts else None,
            name=f"{self.scenario.name}_true",
        )

    def nominal_spec(self, with_artifacts: bool = False) -> mujoco.MjSpec:
        """MjSpec of the nominal, rigid arm."""
        return build_arm_spec(
            self.arm,
            TrueGeometry(self.arm.nominal_rpy),
            self.probe,
            None,
            self.gravity,
            self.layout if with_artifacts else None,
            name=f"{self.scenario.name}_nominal",
        )

    def nominal_arm(self) -> NominalArm:
        return NominalArm.from_rpy(
            self.arm.nominal_rpy,
            self.arm.joint_ranges,
            [lk.outer_diameter / 2 for lk in self.arm.links],
            self.probe,
        )


def build_world(scenario: Scenario, seed: int | None = None) -> World:
    """Draw the true arm of ``scenario`` (``seed`` overrides ``scenario.seed``)."""
    seed = scenario.seed if seed is None else int(seed)
    arm = load_arm(scenario.arm)
    geometry = draw_geometry(arm.nominal_rpy, scenario.errors, stream(seed, 0))
    encoders = draw_encoders(scenario.encoder, stream(seed, 1))
    p = scenario.probe
    probe = ProbeSpec(
        p.ball_radius_mm * 1e-3, p.stylus_length_mm * 1e-3, p.stylus_diameter_mm * 0.5e-3
    )
    c = scenario.compliance
    compliance = (
        ComplianceSpec(tuple(c.links), c.torsion, c.axial, c.stiffness_scale, c.material)
        if c.enabled
        else None
    )
    if c.material and c.material not in arm.materials:
        from armcal.calib.errors import ArmcalError

        raise ArmcalError(
            f"{scenario.source}: compliance.material: expected one of "
            f"{', '.join(arm.materials)}, got {c.material!r}"
        )
    lay = layout(
        scenario.artifacts, probe.ball_radius, scenario.planner.table_z_mm * 1e-3, scenario.source
    )
    return World(
        scenario, seed, arm, geometry, encoders, lay, probe, compliance, c.gravity_m_s2, p.force_n
    )
