"""A scenario made concrete: the drawn true geometry, encoders and artifact layout.

Every random draw comes from ``numpy.random.SeedSequence(seed, spawn_key=...)`` streams:
``(0,)`` geometry errors, ``(1,)`` encoder harmonics, ``(3, p)`` the random touch plan of
placement p, ``(2, p, t)`` configuration choice and read noise of touch t of placement p,
``(4, p, t)`` its probe-force scatter (drawn only when the scenario asks for scatter),
``(5,)`` the encoders' graduation spectrum, ``(6,)`` the probe ball's form.
So the same seed gives the same arm, and a touch's result does not depend on which process
simulates it or in which order.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.units import ARCSEC
from armcal.models.arm import ArmData, load_arm
from armcal.models.artifacts import Layout, layout
from armcal.models.ballform import BallForm, draw_ball_form
from armcal.models.builder import ComplianceSpec, MountSpec, ProbeSpec, StylusSpec, build_arm_spec
from armcal.models.encoder import EncoderSet, draw_encoders
from armcal.models.geometry import TrueGeometry, draw_geometry
from armcal.models.hysteresis import JointPlay
from armcal.models.thermal import ThermalDrift
from armcal.scenarios.schema import Scenario

from .planner import NominalArm


def stream(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=tuple(key)))


def probe_forces(world, normals: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N, 3) [N] the reaction on the probe of touches along the outward unit ``normals``
    (N, 3): ``probe.force_n`` along each, with the scenario's touch-to-touch scatter --
    magnitude x (1 + force_scatter z), direction tilted by a Gaussian tangent vector of sd
    ``force_angle_scatter_deg`` per axis. Without scatter nothing is drawn from ``rng``."""
    return forces_along(world.scenario.probe, world.force, normals, rng)


def forces_along(probe, force: float, normals: np.ndarray, rng: np.random.Generator):
    """:func:`probe_forces` for a scenario's ``probe`` block and a force [N]."""
    normals = np.atleast_2d(np.asarray(normals, float))
    p = probe
    if not (p.force_scatter or p.force_angle_scatter_deg) or not force:
        return force * normals
    tilt = np.radians(p.force_angle_scatter_deg) * rng.standard_normal(normals.shape)
    tilt -= np.einsum("ni,ni->n", tilt, normals)[:, None] * normals  # tangent part
    d = normals + tilt
    d /= np.linalg.norm(d, axis=1)[:, None]
    size = np.maximum(1.0 + p.force_scatter * rng.standard_normal(len(d)), 0.0)
    return force * size[:, None] * d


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
    # errors outside every model's span (docs/simulation.md); None: off
    play: JointPlay | None = None
    thermal: ThermalDrift | None = None
    ball_form: BallForm | None = None
    mount: MountSpec | None = None
    stylus: StylusSpec | None = None

    @property
    def rpy_exact(self) -> bool:
        return (self.geometry.rpy_exact and self.encoders.exact and self.compliance is None
                and not self.outside_models)

    @property
    def outside_models(self) -> bool:
        """Some error no calibration model represents is on (play, temperature, ball form,
        mount or stylus)."""
        return any(x is not None for x in (self.play, self.thermal, self.ball_form,
                                            self.mount, self.stylus))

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
            mount=self.mount,
            stylus=self.stylus,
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


def per_joint(values, n: int, where: str) -> np.ndarray:
    """(n,) from a per-joint (or per-link) scenario key: one value for all, or n values."""
    v = np.asarray(values, dtype=float)
    if len(v) == 1:
        return np.full(n, v[0])
    if len(v) != n:
        raise ArmcalError(f"{where}: expected 1 or {n} values (one per joint or link), "
                          f"got {len(v)}")
    return v


def spectrum_of(scenario: Scenario, arm: ArmData):
    """(SpectrumConfig, per-angle-encoder RMS [arcsec]) or None when off."""
    sp = scenario.encoder_spectrum
    n = arm.joint_kinds.count("revolute")
    rms = per_joint(sp.rms_arcsec, n, f"{scenario.source}: encoder_spectrum.rms_arcsec")
    if not np.any(rms > 0):
        return None
    if sp.max_harmonic < sp.min_harmonic:
        raise ArmcalError(f"{scenario.source}: encoder_spectrum: expected min_harmonic <= "
                          f"max_harmonic, got {sp.min_harmonic} > {sp.max_harmonic}")
    return sp, rms


def play_of(scenario: Scenario, arm: ArmData) -> JointPlay | None:
    """Joint play per joint (SI) or None when every width is zero."""
    b, kinds, where = scenario.backlash, arm.joint_kinds, f"{scenario.source}: backlash"
    rev = per_joint(b.revolute_arcsec, kinds.count("revolute"), f"{where}.revolute_arcsec")
    pri = per_joint(b.prismatic_um, kinds.count("prismatic"), f"{where}.prismatic_um")
    it_r, it_p = iter(rev * ARCSEC), iter(pri * 1e-6)
    widths = [next(it_r) if k == "revolute" else next(it_p) for k in kinds]
    play = JointPlay(np.array(widths), b.approach_mm * 1e-3)
    return play if play.active else None


def _thermal(scenario: Scenario, arm: ArmData) -> ThermalDrift | None:
    """Expansion per link 0..N and the drift (the session's time stamps: sim.probing)."""
    th = scenario.thermal
    if not th.enabled:
        return None
    where = f"{scenario.source}: thermal.expansion_ppm_per_k"
    n = len(arm.links) + 1
    if th.expansion_ppm_per_k:
        alphas = per_joint(th.expansion_ppm_per_k, n, where) * 1e-6
    else:
        mat = scenario.compliance.material
        links = [lk.with_material(arm.materials[mat]) if mat else lk for lk in arm.links]
        missing = [lk.name for lk in links if lk.material.expansion is None]
        if missing:
            raise ArmcalError(f"{where}: the arm data give no expansion_ppm_per_k for the "
                              f"material of {', '.join(missing)}; list one value per link")
        alphas = np.array([th.column_ppm_per_k * 1e-6] + [lk.material.expansion for lk in links])
    return ThermalDrift(alphas, th.offset_k, th.drift_k_per_h / 3600.0)


def mount_spec(scenario: Scenario, base_z: float | None = None) -> MountSpec | None:
    """The base's mount tilting about its x and y axes ``mount.pivot_height_mm`` above the
    base origin, itself at height ``base_z`` [m] (None: 0, a chain arm's base frame);
    None: a rigid mount."""
    m = scenario.mount
    k = per_joint(m.tilt_stiffness_n_m_per_rad, 2,
                  f"{scenario.source}: mount.tilt_stiffness_n_m_per_rad")
    if not np.any(k > 0):
        return None
    if not np.all(k > 0):
        raise ArmcalError(f"{scenario.source}: mount.tilt_stiffness_n_m_per_rad: expected "
                          "both stiffnesses > 0 (0 for both: a rigid mount)")
    pivot = m.pivot_height_mm * 1e-3
    return MountSpec((float(k[0]), float(k[1])), pivot if base_z is None else base_z + pivot)


def build_world(scenario: Scenario, seed: int | None = None) -> World:
    """Draw the true arm of ``scenario`` (``seed`` overrides ``scenario.seed``)."""
    seed = scenario.seed if seed is None else int(seed)
    arm = load_arm(scenario.arm)
    geometry = draw_geometry(arm.nominal_rpy, scenario.errors, stream(seed, 0))
    encoders = draw_encoders(scenario.encoder, stream(seed, 1), spectrum_of(scenario, arm),
                             stream(seed, 5))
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
        raise ArmcalError(
            f"{scenario.source}: compliance.material: expected one of "
            f"{', '.join(arm.materials)}, got {c.material!r}"
        )
    lay = layout(
        scenario.artifacts, probe.ball_radius, scenario.planner.table_z_mm * 1e-3, scenario.source
    )
    bf = scenario.ball_form
    form = (draw_ball_form(bf.rms_um * 1e-6, bf.degrees, stream(seed, 6)) if bf.rms_um > 0
            else None)
    stylus = (StylusSpec(scenario.stylus.youngs_modulus_gpa * 1e9) if scenario.stylus.bending
              else None)
    return World(
        scenario, seed, arm, geometry, encoders, lay, probe, compliance, c.gravity_m_s2,
        p.force_n, play_of(scenario, arm), _thermal(scenario, arm), form,
        mount_spec(scenario, arm.column_z[0]), stylus,
    )
