"""Scoring a case on an arm read from a file (scenario ``arm`` not the paper's 1P3R arm).

What differs from the paper arm's scoring (:mod:`armcal.evaluation.scoring.case`), and only
that: the arm (:func:`case_arm`: the scenario's arm file, the object every model of the case
is built on), the models' nominal (the arm file's geometry; a compliance or elastic term
with the arm file's link masses and the scenario's gravity and trigger force: what a user
knows, never the truth), the readings' random error per joint (:func:`reading_sigma_arm`),
the held-out set (:func:`heldout_set_chain`: as the paper arm's, the stylus direction the
arm's), and the exact truth of the ``rpy`` model. The ISO 10360-12 layout is the paper arm's
(its IK branches), so a case on an arm file reports ``iso_skipped`` instead.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from armcal.calib import get_model
from armcal.calib.analysis.floor import WORKSPACE_MARGIN, reading_sigma, workspace_joints
from armcal.calib.kinematics.parameters import from_file_named
from armcal.calib.terms.loads import loads_of_arm
from armcal.calib.units import ARCSEC

#: what a case on an arm file reports for the ISO tests
ISO_SKIPPED = ["ISO 10360-12 / B89.4.22 layout: placed for the paper's 1P3R arm only (its IK "
               "branches)"]


def is_arm_file(scenario: dict) -> bool:
    """True when the scenario (dict) simulates an arm read from a file."""
    from armcal.models.chain.physics import arm_path, is_paper_arm_file

    name = scenario.get("arm", "paper_arm")
    return name != "paper_arm" and not is_paper_arm_file(arm_path(name))


@lru_cache(maxsize=16)
def _arm(name: str, tool_link: str):
    from armcal.models.chain.physics import load_chain_arm

    return load_chain_arm(name, tool_link or None).arm


def case_arm(scenario: dict):
    """The ArmDescription of a scenario (dict) on an arm file (one object per arm in a
    process, so every model of it is built once), None for the paper arm."""
    if not is_arm_file(scenario):
        return None
    return _arm(scenario["arm"], scenario.get("tool_link", ""))


def nominal_arm_model(spec: str, scenario: dict, arm):
    """(model, start parameters) of a case on ``arm``: the arm file's nominal geometry, zero
    terms; a compliance or elastic term with the arm file's masses (when it has them), the
    scenario's gravity and trigger force."""
    model = get_model(spec, arm)
    x0 = model.nominal(model.base.nominal_params) if model.terms else \
        np.array(model.nominal_params, dtype=float)
    if model.terms and arm.has_masses:
        comp, probe = scenario.get("compliance", {}), scenario.get("probe", {})
        loads = loads_of_arm(arm, probe.get("force_n", 0.0))
        g = np.asarray(arm.gravity, float)
        g = g / np.linalg.norm(g) * comp.get("gravity_m_s2", 9.81)
        from armcal.calib.terms.loads import Loads

        model = model.with_loads(Loads(loads.mass, loads.com, g, loads.probe_force))
    return model, x0


def reading_sigma_arm(scenario: dict, arm) -> np.ndarray:
    """Random error (n,) of one reading per joint of ``arm`` (revolute [rad]: read noise and
    quantisation of the angle encoders; prismatic [m]: the linear scales')."""
    enc = scenario.get("encoder", {})
    cpr = enc.get("counts_per_rev", 0)
    s = reading_sigma(enc.get("read_noise_arcsec", 0.0) * ARCSEC,
                      2 * np.pi / cpr if cpr else 0.0, enc.get("column_noise_um", 0.0) * 1e-6,
                      enc.get("column_resolution_um", 0.0) * 1e-6)
    return np.array([s[0] if k == "prismatic" else s[1] for k in arm.joint_kinds])


def true_arm_parameters(model, truth: dict, where: str) -> np.ndarray | None:
    """The exact truth in ``model``'s parameters (the arm's rpy model with exact truth)."""
    if model.name != "rpy" or not truth.get("rpy_exact"):
        return None
    return from_file_named(model.parameters, truth["parameters"], model.groups, where)


def heldout_set_chain(world, n: int):
    """The held-out set of a chain world (:mod:`armcal.evaluation.scoring.heldout`): joints
    from the one workspace sampler (stream (seed, 77)), the probing normal on the cap around
    the stylus's outward direction (stream (seed, 79)), the true probe centre of the loaded
    arm, readings (stream (seed, 80)). Returns (readings (n, j), tips (n, 3), forces (n, 3))."""
    from armcal.evaluation.scoring.heldout import probing_normals, stream
    from armcal.sim.chain.truearm import ChainTrueArm

    arm = ChainTrueArm(world)
    q_true = workspace_joints(world.arm.ranges, n, stream(world.seed, 77), WORKSPACE_MARGIN)
    nominal = world.nominal_arm()
    u = np.array([nominal.tips(q)[1] for q in q_true])
    cap = np.radians(world.scenario.probe.max_shank_angle_deg)
    forces = world.force * probing_normals(-u, cap, stream(world.seed, 79))
    readings = world.encoders.read(q_true, stream(world.seed, 80))
    return readings, arm.tip(q_true, forces), forces
