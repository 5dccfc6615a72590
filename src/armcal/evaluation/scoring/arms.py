"""Scoring a case on an arm read from a file (scenario ``arm`` not the paper's 1P3R arm).

What differs from the paper arm's scoring (:mod:`armcal.evaluation.scoring.case`), and only
that: the arm (:func:`case_arm`: the scenario's arm file, the object every model of the case
is built on), the models' nominal (the arm file's geometry; a compliance or elastic term
with the arm file's link masses and the scenario's gravity and trigger force: what a user
knows, never the truth), the readings' random error per joint (:func:`reading_sigma_arm`),
the held-out set (:func:`armcal.evaluation.scoring.heldout.heldout_set_chain`: as the paper
arm's, the stylus direction the arm's), and the exact truth of the ``rpy`` model. The
ISO 10360-12 layout is the paper arm's (its IK branches), so a case on an arm file reports
``iso_skipped`` instead.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from armcal.calib import get_model
from armcal.calib.analysis.floor import reading_sigma
from armcal.calib.kinematics.parameters import from_file_named
from armcal.calib.terms.loads import Loads, loads_of_arm
from armcal.calib.units import ARCSEC
from armcal.scenarios.schema import Scenario

#: what a case on an arm file reports for the ISO tests
ISO_SKIPPED = ["ISO 10360-12 / B89.4.22 layout: placed for the paper's 1P3R arm only (its IK "
               "branches)"]


def is_arm_file(scenario: Scenario) -> bool:
    """True when the scenario simulates an arm read from a file."""
    from armcal.models.chain.physics import arm_path, is_paper_arm_file

    return scenario.arm != "paper_arm" and not is_paper_arm_file(arm_path(scenario.arm))


@lru_cache(maxsize=16)
def _arm(name: str, tool_link: str):
    from armcal.models.chain.physics import load_chain_arm

    return load_chain_arm(name, tool_link or None).arm


def case_arm(scenario: Scenario):
    """The ArmDescription of a scenario on an arm file (one object per arm in a process, so
    every model of it is built once), None for the paper arm."""
    if not is_arm_file(scenario):
        return None
    return _arm(scenario.arm, scenario.tool_link)


def nominal_arm_model(spec: str, scenario: Scenario, arm):
    """(model, start parameters) of a case on ``arm``: the arm file's nominal geometry, zero
    terms; a compliance or elastic term with the arm file's masses (when it has them), the
    scenario's gravity and trigger force."""
    model = get_model(spec, arm)
    x0 = model.nominal(model.base.nominal_params) if model.terms else \
        np.array(model.nominal_params, dtype=float)
    if model.terms and arm.has_masses:
        loads = loads_of_arm(arm, scenario.probe.force_n)
        g = np.asarray(arm.gravity, float)
        g = g / np.linalg.norm(g) * scenario.compliance.gravity_m_s2
        model = model.with_loads(Loads(loads.mass, loads.com, g, loads.probe_force))
    return model, x0


def reading_sigma_arm(scenario: Scenario, arm) -> np.ndarray:
    """Random error (n,) of one reading per joint of ``arm`` (revolute [rad]: read noise and
    quantisation of the angle encoders; prismatic [m]: the linear scales')."""
    enc = scenario.encoder
    cpr = enc.counts_per_rev
    s = reading_sigma(enc.read_noise_arcsec * ARCSEC, 2 * np.pi / cpr if cpr else 0.0,
                      enc.column_noise_um * 1e-6, enc.column_resolution_um * 1e-6)
    return np.array([s[0] if k == "prismatic" else s[1] for k in arm.joint_kinds])


def true_arm_parameters(model, truth: dict, where: str) -> np.ndarray | None:
    """The exact truth in ``model``'s parameters (the arm's rpy model with exact truth)."""
    if model.name != "rpy" or not truth.get("rpy_exact"):
        return None
    return from_file_named(model.parameters, truth["parameters"], model.groups, where)
