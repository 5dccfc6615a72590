"""The held-out set of a suite dataset: workspace configurations of the true arm, each
measured as a real point is — under the probing force, with real readings.

Per point (``docs/suites.md``, "Held-out set"):

- joints: the one workspace sampler (:func:`armcal.calib.analysis.floor.workspace_joints`, through
  ``TrueArm.random_joints``), stream ``(seed, 77)``;
- load: the normal of the surface being touched, drawn uniformly on the cap of half-angle
  ``probe.max_shank_angle_deg`` around the stylus's outward direction (a surface is touched
  roughly against the stylus), stream ``(seed, 79)``; the force on the probe is
  ``probe.force_n`` along it (the scenario's trigger force; zero force: gravity only);
- truth: the probe centre of the true arm in static equilibrium under gravity and that load;
- scoring: a compliance model predicts each point with the force a user knows
  (:func:`user_forces`: the nominal trigger force along the stylus), ``heldout_rms_um``; with
  the true force, ``heldout_true_force_rms_um``;
- readings: the scenario's encoders (systematic errors, read noise and quantisation), stream
  ``(seed, 80)``: the random part is the floor's reading term. With joint play (scenario
  section ``backlash``) the points are probed in their order, each approached along its
  normal, and read as the calibration touches are (:func:`armcal.sim.probing.session_readings`);
  with a thermal drift the arm is at the session's mean temperature.
"""

from __future__ import annotations

import numpy as np

from armcal.calib.analysis.floor import WORKSPACE_MARGIN, reading_sigma, workspace_joints
from armcal.calib.io.joints import write_joints_csv
from armcal.calib.units import ARCSEC
from armcal.models.meshes import rotation_z_to
from armcal.scenarios.schema import Scenario


def stream(seed: int, key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key,)))


def probing_normals(shank: np.ndarray, cap: float, rng: np.random.Generator) -> np.ndarray:
    """(N, 3) unit normals, one per point, uniform on the cap of half-angle ``cap`` [rad]
    around each outward stylus direction ``shank`` (N, 3)."""
    n = len(shank)
    cos_t = rng.uniform(np.cos(cap), 1.0, n)
    phi = rng.uniform(0.0, 2 * np.pi, n)
    sin_t = np.sqrt(1.0 - cos_t**2)
    local = np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t], axis=-1)
    return np.array([rotation_z_to(s) @ v for s, v in zip(shank, local, strict=True)])


def heldout_set(world, n: int):
    """The held-out set of ``world`` (a :class:`armcal.sim.World`): (readings (n, 4) SI,
    true probe centres (n, 3) [m], forces on the probe (n, 3) [N], base frame). A chain
    world's (an arm file): :func:`heldout_set_chain`."""
    from armcal.sim import ChainWorld, TrueArm

    if isinstance(world, ChainWorld):
        return heldout_set_chain(world, n)

    arm = TrueArm(world)
    q_true = arm.random_joints(n, stream(world.seed, 77))
    u = world.nominal_arm().points(q_true)[4]  # stylus direction, joint 3 -> tip
    cap = np.radians(world.scenario.probe.max_shank_angle_deg)
    from armcal.sim.world import probe_forces

    normals = probing_normals(-u, cap, stream(world.seed, 79))
    forces = probe_forces(world, normals, stream(world.seed, 81))
    if world.play is None:
        readings = world.encoders.read(q_true, stream(world.seed, 80))
    else:
        readings = played_readings(world, arm, q_true, normals, stream(world.seed, 80))
    return readings, arm.tip(q_true, forces), forces


def played_readings(world, arm, q_true, normals, rng) -> np.ndarray:
    """Readings (n, j) of points probed in order with joint play (the draws as without)."""
    from armcal.models.hysteresis import touch_paths

    noise = world.encoders.draw_noise((len(q_true),), rng)
    approach = arm.approach(q_true, normals)
    offsets = world.play.offsets(touch_paths(q_true, approach, world.play.approach))
    return world.encoders.read_with(q_true + offsets, noise)


def user_forces(model, params: np.ndarray, joints: np.ndarray, scenario: Scenario):
    """(N, 3) [N] the probe force a user knows at each held-out point: the scenario's
    nominal trigger force ``probe.force_n`` along the stylus of the calibrated geometry at
    the readings ``joints`` (a hard probe has no force sensor, and the touched surface's
    normal is not known; the true normal lies within ``probe.max_shank_angle_deg`` of it).
    None for a model without a compliance term (it does not see the load)."""
    if not getattr(model, "compliance", False):
        return None
    from armcal.calib.terms.compliance import stylus_directions

    force = float(scenario.probe.force_n)
    return force * stylus_directions(model.base, params, np.asarray(joints, float))


#: draws of the held-out points' probing forces in :func:`force_term_um`
FORCE_DRAWS = 6


def force_term_um(model, params: np.ndarray, joints: np.ndarray, scenario: Scenario,
                  seed: int) -> float | None:
    """The floor's force term [um] of a compliance model: the RMS, after the best rigid
    alignment, of what predicting each held-out point with the force a user knows
    (:func:`user_forces`) instead of the true one costs, under the probing protocol the
    scenario states -- the contact normal uniform on the cap of ``probe.max_shank_angle_deg``
    around the calibrated stylus, ``probe.force_n`` along it with the stated scatter
    (``sim.world.forces_along``) -- averaged over :data:`FORCE_DRAWS` draws (stream (seed,
    83)). Everything in it is what a user knows: the calibrated model, the readings, the
    protocol. None for a model without a compliance term (it does not see the load)."""
    f_user = user_forces(model, params, joints, scenario)
    if f_user is None or not scenario.probe.force_n:
        return None
    from armcal.calib.problem.geometry import aligned_errors
    from armcal.calib.terms.compliance import stylus_directions
    from armcal.sim.world import forces_along

    s = stylus_directions(model.base, params, np.asarray(joints, float))
    cap = np.radians(scenario.probe.max_shank_angle_deg)
    rng = stream(seed, 83)
    base = model.tips(params, joints, f_user)  # a compliance model: the points under a load
    ms = [np.mean(aligned_errors(model.tips(params, joints, forces_along(
        scenario.probe, float(scenario.probe.force_n), probing_normals(s, cap, rng), rng)),
        base) ** 2) for _ in range(FORCE_DRAWS)]
    return float(np.sqrt(np.mean(ms)) * 1e6)


def heldout_set_chain(world, n: int):
    """The held-out set of a chain world (:mod:`armcal.evaluation.scoring.heldout`): joints
    from the one workspace sampler (stream (seed, 77)), the probing normal on the cap around
    the stylus's outward direction (stream (seed, 79)), the true probe centre of the loaded
    arm, readings (stream (seed, 80)). Returns (readings (n, j), tips (n, 3), forces (n, 3))."""
    from armcal.sim.chain.truearm import ChainTrueArm

    arm = ChainTrueArm(world)
    q_true = workspace_joints(world.arm.ranges, n, stream(world.seed, 77), WORKSPACE_MARGIN)
    nominal = world.nominal_arm()
    u = np.array([nominal.tips(q)[1] for q in q_true])
    cap = np.radians(world.scenario.probe.max_shank_angle_deg)
    normals = probing_normals(-u, cap, stream(world.seed, 79))
    forces = world.force * normals
    if world.play is None:
        readings = world.encoders.read(q_true, stream(world.seed, 80))
    else:
        readings = played_readings(world, arm, q_true, normals, stream(world.seed, 80))
    return readings, arm.tip(q_true, forces), forces


def write_heldout(path: str, world, n: int) -> None:
    """Write the held-out set as a joints CSV with true tips and forces (an arm file's: its
    joint columns)."""
    readings, tips, forces = heldout_set(world, n)
    arm = getattr(world, "chain", None)
    write_joints_csv(path, readings, tips, forces, None if arm is None else arm.arm)


def reading_sigma_of(scenario: Scenario) -> np.ndarray:
    """Random error (4,) of one reading of the scenario's encoders (d0 [m], theta [rad]):
    read noise and quantisation (:func:`armcal.calib.analysis.floor.reading_sigma`); on an
    arm file (n,), one per joint (:func:`armcal.evaluation.scoring.arms.reading_sigma_arm`)."""
    from armcal.evaluation.scoring.arms import case_arm, reading_sigma_arm

    arm = case_arm(scenario)
    if arm is not None:
        return reading_sigma_arm(scenario, arm)
    enc = scenario.encoder
    cpr = enc.counts_per_rev
    return reading_sigma(enc.read_noise_arcsec * ARCSEC, 2 * np.pi / cpr if cpr else 0.0,
                         enc.column_noise_um * 1e-6, enc.column_resolution_um * 1e-6)
