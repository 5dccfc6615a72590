"""A scenario on an arm read from a file, made concrete: true geometry, encoders, artifacts.

The counterpart of :mod:`armcal.sim.world` (the paper's 1P3R arm) for any serial arm
(``Scenario.arm`` a built-in arm of models/data or a URDF / MJCF / armcal TOML file). Random
streams as there: ``(0,)`` geometry errors, ``(1,)`` encoder harmonics, ``(3, p)`` the random
touch plan of placement p, ``(2, p, t)`` posture choice and read noise of touch t of
placement p, ``(5,)`` the graduation spectrum, ``(6,)`` the probe ball's form -- the same
seed gives the same arm and every touch is independent of the process that simulates it.
The errors no model has (``encoder_spectrum``, ``backlash``, ``mount``, ``thermal``,
``ball_form``, ``stylus``) are the paper arm's (docs/simulation.md), on every joint / link of
the chain.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.kinematics.arm import ArmDescription
from armcal.models.artifacts import Layout, layout
from armcal.models.ballform import BallForm, draw_ball_form
from armcal.models.builder import MountSpec, ProbeSpec, StylusSpec
from armcal.models.chain.builder import ChainCompliance, build_chain_spec
from armcal.models.chain.encoders import ChainEncoders, draw_chain_encoders
from armcal.models.chain.geometry import ChainErrors, draw_chain_errors, joint_index, true_arm
from armcal.models.chain.physics import ChainArm, arm_path, is_paper_arm_file, load_chain_arm
from armcal.models.hysteresis import JointPlay
from armcal.models.thermal import ThermalDrift
from armcal.scenarios.schema import Scenario

from ..world import mount_spec, per_joint, play_of, spectrum_of, stream
from .planner import PlannerArm


def is_paper_arm(scenario: Scenario) -> bool:
    """True when the scenario simulates the paper's 1P3R arm (:mod:`armcal.sim.world`)."""
    return scenario.arm == "paper_arm" or is_paper_arm_file(arm_path(scenario.arm))


@lru_cache(maxsize=16)
def _chain(name: str, tool_link: str) -> ChainArm:
    return load_chain_arm(name, tool_link or None)


@dataclass(frozen=True)
class ChainWorld:
    """Everything that is true about one simulated run of an arm read from a file (SI).

    chain: the nominal arm and its physics; errors / true: the injected errors and the true
    arm; encoders: one reader per joint; compliance: None for a rigid arm; gravity (3,)
    [m/s^2] in the base frame; force: the probing force [N]."""

    scenario: Scenario
    seed: int
    chain: ChainArm
    errors: ChainErrors
    true: ArmDescription
    encoders: ChainEncoders
    layout: Layout
    probe: ProbeSpec
    compliance: ChainCompliance | None
    gravity: np.ndarray
    force: float
    # errors outside every model's span (docs/simulation.md; as the paper arm's World)
    play: JointPlay | None = None
    thermal: ThermalDrift | None = None
    ball_form: BallForm | None = None
    mount: MountSpec | None = None
    stylus: StylusSpec | None = None

    @property
    def arm(self) -> ArmDescription:
        """The nominal arm (what a calibration starts from)."""
        return self.chain.arm

    @property
    def outside_models(self) -> bool:
        """Some error no calibration model represents is on (play, temperature, ball form,
        mount or stylus; a graduation spectrum makes the encoders inexact)."""
        return any(x is not None for x in (self.play, self.thermal, self.ball_form,
                                            self.mount, self.stylus))

    @property
    def rpy_exact(self) -> bool:
        """True when the arm's general rpy model describes the truth exactly."""
        return (self.errors.geometry_only and self.encoders.exact and self.compliance is None
                and not self.outside_models)

    @property
    def travel_scales(self) -> np.ndarray:
        """(n,) true travel per reading: 1 + the prismatic joints' scale errors."""
        return 1.0 + self.errors.scales

    def spec(self, with_artifacts: bool = False) -> mujoco.MjSpec:
        """MjSpec of the true arm (errors + compliance)."""
        return build_chain_spec(self.chain, self.true, self.probe, self.compliance,
                                self.gravity, self.errors.scales,
                                self.layout if with_artifacts else None,
                                name=f"{self.scenario.name}_true", mount=self.mount,
                                stylus=self.stylus)

    def nominal_spec(self, with_artifacts: bool = False) -> mujoco.MjSpec:
        """MjSpec of the nominal, rigid arm."""
        return build_chain_spec(self.chain, self.chain.arm, self.probe, None, self.gravity,
                                None, self.layout if with_artifacts else None,
                                name=f"{self.scenario.name}_nominal")

    def nominal_arm(self) -> PlannerArm:
        return PlannerArm.from_chain(self.chain, self.probe)


def chain_compliance(scenario: Scenario, chain: ChainArm) -> ChainCompliance | None:
    """The scenario's compliance on ``chain`` (None: rigid), per-joint tables applied."""
    c, where = scenario.compliance, f"{scenario.source}: compliance"
    if tuple(c.links) != (1, 2, 3):
        raise ArmcalError(f"{where}.links: the paper arm's; on an arm file use "
                          "[compliance.joints.<joint>] rigid = true")
    if not c.enabled:
        if c.joints:
            raise ArmcalError(f"{where}.joints: needs compliance.enabled = true")
        return None
    bending = [lp.tube is not None for lp in chain.links]
    elastic = [lp.elasticity if c.joint_elasticity else 0.0 for lp in chain.links]
    seen = set()
    for jc in c.joints:
        j = joint_index(chain.arm, jc.joint, f"{where}.joints")
        if j in seen:
            raise ArmcalError(f"{where}.joints.{jc.joint}: joint {chain.arm.joint_names[j]} "
                              "given twice")
        seen.add(j)
        bending[j] = bending[j] and not jc.rigid
        if jc.elasticity_urad_per_nm >= 0:
            elastic[j] = jc.elasticity_urad_per_nm * 1e-6
    kinds = chain.arm.joint_kinds
    elastic = [e if k == "revolute" else 0.0 for e, k in zip(elastic, kinds, strict=True)]
    return ChainCompliance(tuple(bending), tuple(elastic), c.torsion, c.axial,
                           c.stiffness_scale)


def _gravity(scenario: Scenario, arm: ArmDescription) -> np.ndarray:
    g = np.asarray(arm.gravity, float)
    return g / np.linalg.norm(g) * scenario.compliance.gravity_m_s2


def build_chain_world(scenario: Scenario, seed: int | None = None) -> ChainWorld:
    """Draw the true arm of ``scenario`` on an arm file (``seed`` overrides the scenario's)."""
    seed = scenario.seed if seed is None else int(seed)
    chain = _chain(scenario.arm, scenario.tool_link)
    c = scenario.compliance
    if c.material:
        if c.material not in chain.materials:
            raise ArmcalError(f"{scenario.source}: compliance.material: expected one of "
                              f"{', '.join(chain.materials)}, got {c.material!r}")
        chain = chain.with_material(c.material)
    errors = draw_chain_errors(chain.arm, scenario.errors, stream(seed, 0), scenario.source)
    encoders = draw_chain_encoders(scenario.encoder, chain.arm.joint_kinds, stream(seed, 1),
                                   spectrum_of(scenario, chain.arm), stream(seed, 5))
    p = scenario.probe
    probe = ProbeSpec(p.ball_radius_mm * 1e-3, p.stylus_length_mm * 1e-3,
                      p.stylus_diameter_mm * 0.5e-3)
    for a in scenario.artifacts:
        if a.plan == "explicit":
            raise ArmcalError(f"{scenario.source}: artifacts ({a.name}): plan = \"explicit\" "
                              "postures are the paper arm's")
    lay = layout(scenario.artifacts, probe.ball_radius, scenario.planner.table_z_mm * 1e-3,
                 scenario.source)
    bf = scenario.ball_form
    form = (draw_ball_form(bf.rms_um * 1e-6, bf.degrees, stream(seed, 6)) if bf.rms_um > 0
            else None)
    stylus = (StylusSpec(scenario.stylus.youngs_modulus_gpa * 1e9) if scenario.stylus.bending
              else None)
    return ChainWorld(scenario, seed, chain, errors, true_arm(chain.arm, errors), encoders,
                      lay, probe, chain_compliance(scenario, chain), _gravity(scenario,
                                                                              chain.arm),
                      p.force_n, play_of(scenario, chain.arm), chain_thermal(scenario, chain),
                      form, mount_spec(scenario), stylus)


def chain_thermal(scenario: Scenario, chain: ChainArm) -> ThermalDrift | None:
    """Expansion per link 0..n (link 0 the base: ``column_ppm_per_k``; link j + 1 the one
    joint j moves: its tube's material) and the drift (the session's time stamps:
    :func:`armcal.sim.probing.touch_tasks`)."""
    th = scenario.thermal
    if not th.enabled:
        return None
    where = f"{scenario.source}: thermal.expansion_ppm_per_k"
    if th.expansion_ppm_per_k:
        alphas = per_joint(th.expansion_ppm_per_k, chain.n_joints + 1, where) * 1e-6
    else:
        missing = [lp.joint for lp in chain.links
                   if lp.tube is None or lp.tube.material.expansion is None]
        if missing:
            raise ArmcalError(f"{where}: the arm data give no tube material with an "
                              f"expansion_ppm_per_k for the link(s) of {', '.join(missing)}; "
                              "list one value per link (the base, then each joint's link)")
        alphas = np.array([th.column_ppm_per_k * 1e-6]
                          + [lp.tube.material.expansion for lp in chain.links])
    return ThermalDrift(alphas, th.offset_k, th.drift_k_per_h / 3600.0)
