"""Measure plans as the suites do, plus the held-out error with exact readings.

:func:`measure` (``python -m tools.design_check MODEL N_SEEDS SCENARIO [SCENARIO ...]
[--geometry-only]`` from the checkout prints it per scenario) gives, over seeds, the suites'
``heldout_rms_um`` and ``floor_um`` with its parameter and reading terms (prepare_dataset +
score_case: same datasets, held-out set and calibration as ``armcal suite run``), and
``heldout_exact_rms_um``: the same calibrated model on the same held-out configurations read
without quantisation or read noise (the part of the held-out error that is the
calibration's; the suites' readings add the floor's reading term). Mean, sd and the 95 %
interval of the mean over the seeds.
"""

from __future__ import annotations

import tempfile

import numpy as np

from armcal.scenarios.schema import Scenario

GEOMETRY_ONLY = {"compliance": {"enabled": False},
                 "encoder": {"graduation_arcsec": 0.0, "eccentricity_arcsec": 0.0}}


def exact_heldout(scenario: Scenario, seed: int, model_name: str, heldout: int,
                  mcap: str) -> float:
    """Held-out RMS [um] of the LM calibration of dataset ``mcap`` at exact readings."""
    from armcal.calib import get_model
    from armcal.calib.io.data import ProbeData
    from armcal.calib.problem.artifacts import artifacts_from_dict
    from armcal.calib.problem.geometry import aligned_errors
    from armcal.calib.problem.residuals import Problem
    from armcal.calib.solvers.calibrators import calibrate
    from armcal.models import nominal_parameters
    from armcal.sim import TrueArm, build_world, read_dataset

    ds = read_dataset(mcap)
    model = get_model(model_name)
    arts = artifacts_from_dict(ds.truth["artifacts_input"], "dataset")
    problem = Problem(model, ProbeData(ds.labels, ds.measured, "dataset"), arts,
                      nominal_parameters(model.name))
    res = calibrate(problem, "lm", seed=seed, max_iterations=200)
    world = build_world(scenario, seed)
    arm = TrueArm(world)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(77,)))  # as scoring
    q = arm.random_joints(heldout, rng)
    exact = q.copy()
    for i, e in enumerate(world.encoders.angles):
        exact[:, i + 1] += e.systematic(q[:, i + 1])
    err = aligned_errors(model.tips(res.params, exact), arm.tip(q))
    return float(np.sqrt(np.mean(err**2)) * 1e6)


def measure(scenario: Scenario, model: str, seeds, heldout: int = 300) -> dict:
    """The suites' figures of ``scenario`` calibrated with ``model`` by LM, over ``seeds``
    (see the module docstring): {figure: {mean, sd, ci95, values}}, n_touches, seeds."""
    from armcal.evaluation.runs.suite import Case
    from armcal.evaluation.scoring.case import prepare_dataset, score_case

    rows = []
    with tempfile.TemporaryDirectory() as d:
        for s in seeds:
            base = f"{d}/s{s}"
            prepare_dataset(scenario, s, base, heldout, iso=False)
            case = Case("check", "k", scenario, s, model, "lm", "", {}, {"max_iterations": 200},
                        {"heldout": heldout, "iso": False})
            r = score_case(case, base + ".mcap")
            r["heldout_exact_rms_um"] = exact_heldout(scenario, s, model, heldout,
                                                      base + ".mcap")
            rows.append(r)
    out = {"n_touches": rows[0]["n_touches"], "seeds": list(seeds)}
    for k in ("heldout_rms_um", "heldout_exact_rms_um", "floor_um", "floor_param_um",
              "floor_reading_um"):
        v = np.array([r.get(k, np.nan) for r in rows], float)
        half = 1.96 * v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else np.nan
        out[k] = {"mean": float(v.mean()), "sd": float(v.std(ddof=1)), "ci95": float(half),
                  "values": [float(x) for x in v]}
    return out
