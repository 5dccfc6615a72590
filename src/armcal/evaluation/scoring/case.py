"""Score one suite case against the simulator's ground truth.

Per dataset (shared by every model/method of a (scenario, seed)) :func:`prepare_dataset`
writes, atomically, next to each other:

- ``KEY.mcap``: the simulated calibration touches (``sim``);
- ``KEY.heldout.csv``: the held-out set (:mod:`armcal.evaluation.scoring.heldout`): workspace
  configurations of the true arm measured under the probing force, with real readings;
  joints, true probe centres and forces;
- ``KEY.iso.csv`` + ``KEY.iso-artifacts.json`` (+ ``KEY.iso-layout.json``, where the tests
  went): the same true arm probing ISO 10360-12 / B89.4.22 test artifacts placed away from
  this dataset's calibration artifacts, in explicit articulations
  (:mod:`armcal.evaluation.scoring.iso_layout`), as a probe CSV and artifacts JSON: exactly what
  ``armcal iso`` reads from a real arm.

Per case, :func:`score_case` calibrates the dataset and reports (µm unless named otherwise):
``train_rms_um`` (the paper's f), ``n_lengths`` (calibrated lengths in the data),
``heldout_rms_um`` / ``heldout_max_um`` (3D error after the best rigid alignment; a
compliance model predicts with the force a user knows, the trigger force along the stylus),
``heldout_true_force_rms_um`` (the same with the true force vector), ``uncalibrated_rms_um``
(the nominal model, same measure), ``floor_um`` (the floor, ``docs/calibration.md``: the root
sum of squares of ``floor_param_um``, ``floor_bias_um`` and ``floor_reading_um``; its
predicted 5 % / 95 % points ``floor_p05_um`` / ``floor_p95_um``) and ``floor_ratio``,
``floor_share_scale`` / ``floor_share_tilt`` (share of the parameter term due to the column's
scale / tilt directions), ``param_error_id``
(RPY/rpy+ with exact truth: norm of the parameter error projected on the identifiable
subspace, column units mrad and mm), ISO figures ``iso_*``, and the calibrator's
``iterations``, ``evaluations``, ``calib_status``, ``converged`` and ``fit_status`` (why it
stopped, docs/calibration.md), ``rank``, ``history``, and
``diagnostics``: what the user sees without the truth (:mod:`armcal.calib.analysis.diagnostics`,
with the noise the dataset records and its exact calibrated lengths): ``warnings``, which
families ``fired``, each family's smallest p-value ``min_p``, ``rms_ratio`` and ``dof``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from armcal.calib import get_model
from armcal.calib.analysis.diagnostics import diagnose
from armcal.calib.analysis.floor import floor, floor_shares, param_covariance
from armcal.calib.io.atomic import atomic_write_text
from armcal.calib.io.data import ProbeData
from armcal.calib.io.joints import read_joints_csv
from armcal.calib.io.jsonfile import dumps, read_json
from armcal.calib.io.probes import read_probe_csv, write_probe_csv
from armcal.calib.kinematics.convert import rpy_plus_from_rpy
from armcal.calib.kinematics.parameters import from_file, select
from armcal.calib.linalg.subspace import param_error_id
from armcal.calib.problem.artifacts import artifacts_from_dict, read_artifacts
from armcal.calib.problem.geometry import aligned_errors
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.calibrators import calibrate
from armcal.evaluation.runs.suite import Case, method_options
from armcal.evaluation.scoring.arms import ISO_SKIPPED, case_arm, true_arm_parameters
from armcal.evaluation.scoring.calibrations import write_case_calibration
from armcal.evaluation.scoring.heldout import force_term_um, reading_sigma_of, user_forces
from armcal.evaluation.scoring.heldout_errors import heldout_path, write_heldout_csv
from armcal.evaluation.scoring.terms import case_nominal, extra_metrics, predict, term_caps
from armcal.scenarios.schema import Scenario


def prepare_dataset(scenario: Scenario, seed: int, base: str, heldout: int = 300,
                    iso: bool = True) -> None:
    """Simulate the case dataset, its held-out set and (optionally) its ISO touches."""
    from armcal.evaluation.scoring.heldout import write_heldout
    from armcal.evaluation.scoring.iso_layout import articulation_gap, iso_touches
    from armcal.sim import simulate_scenario, write_dataset

    res = simulate_scenario(scenario, seed, workers=1)
    if iso and case_arm(scenario) is None:  # the ISO layout is the paper arm's
        data, arts, errors, layout = iso_touches(scenario, seed)
        layout["articulation_gap_deg"] = articulation_gap(data.joints, res.measured)
        write_probe_csv(base + ".iso.csv", data)
        atomic_write_text(base + ".iso-artifacts.json", dumps(arts))
        atomic_write_text(base + ".iso-layout.json", dumps(layout))
        if errors:
            atomic_write_text(base + ".iso-errors.json", dumps(errors))
    write_heldout(base + ".heldout.csv", res.world, heldout)
    write_dataset(base + ".mcap", res)  # last: its presence marks the dataset complete


def _downsample(history, n=60):
    if len(history) <= n:
        idx = range(len(history))
    else:
        idx = sorted(set(np.unique(np.geomspace(1, len(history), n).astype(int) - 1)) | {0})
    return [[history[i]["iteration"], history[i]["rms_um"]] for i in idx]


def _iso_metrics(model, params, base: str) -> dict:
    from armcal.evaluation.scoring.iso import evaluate

    p = base + ".iso.csv"
    if not Path(p).exists():
        return {}
    arts = read_artifacts(base + ".iso-artifacts.json")
    res = evaluate(model, params, read_probe_csv(p), arts)
    out = {f"iso_{k}": v for k, v in res["summary"].items()}
    skipped = [f"{s['label']} ({s['why']})" for s in res["skipped"]]
    if Path(base + ".iso-errors.json").exists():
        skipped += sorted(read_json(base + ".iso-errors.json"))
    if skipped:
        out["iso_skipped"] = skipped
    if Path(base + ".iso-layout.json").exists():
        layout = read_json(base + ".iso-layout.json")
        out["iso_clearance_mm"] = layout["closest_touch_to_calibration_mm"]
        out["iso_articulation_gap_deg"] = layout["articulation_gap_deg"]
    return out


def _case_problem(case: Case, ds, dataset_path: str) -> Problem:
    """The calibration problem of a case: the dataset's touches and artifacts, the model's
    nominal start, the suite's free-parameter mask."""
    model, x0 = case_nominal(case.model, case.scenario)
    name = Path(dataset_path).name  # not the folder: results must not depend on the run's DIR
    arts = artifacts_from_dict(ds.truth["artifacts_input"], f"dataset {name}",
                               fit_radius=bool(case.calibrate.get("fit_radius", False)))
    free = np.ones(model.n_params, bool)
    if case.calibrate.get("free"):
        free = select(model.parameters, case.calibrate["free"])
    elif case.calibrate.get("fix"):
        free = ~select(model.parameters, case.calibrate["fix"])
    data = ProbeData(ds.labels, ds.measured, f"dataset {name}", time_s=ds.times)
    return Problem(model, data, arts, x0, free)


def heldout_metrics(problem: Problem, params: np.ndarray, q_h, true_h, f_h,
                    f_user=None) -> dict:
    """Held-out error of the calibrated and of the nominal model [um] at joints q_h (N, 4)
    whose true probe centres under the probe forces f_h (N, 3) [N] are true_h (N, 3) [m]:
    ``heldout_*`` predicted with the forces a user knows (``f_user``,
    :func:`armcal.evaluation.scoring.heldout.user_forces`; default the true ones),
    ``heldout_true_force_rms_um`` with the true ones (the same for models without a
    compliance term)."""
    model = problem.model
    f_user = f_h if f_user is None else f_user
    err = aligned_errors(predict(model, params, q_h, f_user), true_h)
    err_t = aligned_errors(predict(model, params, q_h, f_h), true_h)
    err0 = aligned_errors(predict(model, problem.nominal, q_h, f_user), true_h)
    return {"heldout_rms_um": float(np.sqrt(np.mean(err**2)) * 1e6),
            "heldout_max_um": float(err.max() * 1e6),
            "heldout_true_force_rms_um": float(np.sqrt(np.mean(err_t**2)) * 1e6),
            "uncalibrated_rms_um": float(np.sqrt(np.mean(err0**2)) * 1e6)}


def floor_metrics(problem: Problem, u: np.ndarray, scenario: Scenario, q_h,
                  heldout_rms_um: float, f_h=None, force_um: float | None = None) -> dict:
    """The floor at the held-out joints (its terms and predicted 5 % / 95 % points), the
    ratio to it, and the share of the parameter term due to the model's column scale / tilt
    directions. f_h (N, 3) [N]: the probe forces the held-out points are predicted with;
    force_um: the force term (:func:`armcal.evaluation.scoring.heldout.force_term_um`, a
    compliance model's), added in quadrature to the floor and its two points."""
    js = reading_sigma_of(scenario)
    if not np.any(js > 0):
        return {}
    # the simulated artifacts are exact: calibrated lengths carry no error
    cov = param_covariance(problem, u, js, length_sigma=0.0)
    caps = term_caps(scenario, getattr(problem.model, "harmonics", 0))
    fl = floor(problem, u, q_h, "heldout", joint_sigma=js, cov=cov, forces=f_h, term_cap=caps)
    total, p05, p95 = fl.total_um, fl.p05_um, fl.p95_um
    if force_um is not None:
        total, p05, p95 = (None if v is None else float(np.hypot(v, force_um))
                           for v in (total, p05, p95))
    out = {"floor_um": total, "floor_param_um": fl.param_um,
           "floor_reading_um": fl.reading_um,
           "floor_ratio": heldout_rms_um / total if total > 0 else None,
           "floor_p05_um": p05, "floor_p95_um": p95}
    if force_um is not None:
        out["floor_force_um"] = force_um
    if problem.priors is not None:
        out["floor_bias_um"] = fl.bias_um
    for group, share in floor_shares(problem, u, q_h, cov).items():
        out[f"floor_share_{group}"] = share
    return out


def case_diagnostics(problem: Problem, u: np.ndarray, scenario: Scenario) -> dict:
    """The fit's diagnostics as a result field (module docstring)."""
    js = reading_sigma_of(scenario)
    d = diagnose(problem, u, js if np.any(js > 0) else None, length_sigma=0.0)
    return {"warnings": d.warnings,
            "fired": {f: d.fired(f) for f in d.tests},
            "min_p": {f: min((t.p for t in ts), default=None) for f, ts in d.tests.items()},
            "significant": sorted(t.subject for ts in d.tests.values() for t in ts
                                  if t.significant),
            "rms_ratio": d.rms_ratio, "dof": d.dof, "family_level": d.family_level}


def _true_params(model, truth: dict, where: str) -> np.ndarray | None:
    """The exact truth in the model's parameters, where the truth file gives it."""
    model_name = model.name
    if model.arm is not None:
        return true_arm_parameters(model, truth, where)
    rpy = get_model("rpy").parameters
    if model_name == "rpy" and truth.get("rpy_exact"):
        return from_file(rpy, truth["parameters"], where)
    if model_name == "rpy+" and "rpy_plus" in truth:
        return from_file(get_model("rpy+").parameters, truth["rpy_plus"]["parameters"], where)
    if model_name == "rpy+" and truth.get("rpy_exact"):
        return rpy_plus_from_rpy(from_file(rpy, truth["parameters"], where))
    return None


def score_case(case: Case, dataset_path: str) -> dict:
    """Calibrate one case on its dataset and score it against the truth (metrics dict)."""
    from armcal.sim import read_dataset

    base = dataset_path[: -len(".mcap")]
    ds = read_dataset(dataset_path)
    problem = _case_problem(case, ds, dataset_path)
    t = time.perf_counter()
    options = method_options(case.calibrate, case.method)
    res = calibrate(problem, case.method, seed=case.seed, **options)
    calib_seconds = time.perf_counter() - t
    problem = res.problem  # as solved: the loads' reference at the solution, the terms' priors
    out = {"n_touches": len(ds), "n_lengths": len(problem.length_values),
           "train_rms_um": res.rms_um}
    arm = problem.model.base.arm  # None: the paper arm
    q_h, true_h, f_h = read_joints_csv(base + ".heldout.csv", true_tips=True, forces=True,
                                       arm=arm)
    f_user = user_forces(problem.model, res.params, q_h, case.scenario)
    out.update(heldout_metrics(problem, res.params, q_h, true_h, f_h, f_user))
    if arm is None:  # per-point errors, for the report's workspace error maps (1P3R)
        write_heldout_csv(heldout_path(Path(dataset_path).parents[1], case.case_id), q_h,
                          true_h, predict(problem.model, res.params, q_h, f_user))
    out.update({"calib_status": res.status, "converged": res.converged,
                "fit_status": res.fit_status, "iterations": res.iterations,
                "evaluations": res.evaluations, "rank": res.rank,
                "n_unknowns": res.n_unknowns, "history": _downsample(res.history),
                "calib_seconds": calib_seconds})
    force_um = force_term_um(problem.model, res.params, q_h, case.scenario, case.seed)
    out.update(floor_metrics(problem, res.u, case.scenario, q_h, out["heldout_rms_um"],
                             f_user, force_um))
    out["diagnostics"] = case_diagnostics(problem, res.u, case.scenario)
    truth = _true_params(problem.model, ds.truth, dataset_path)
    if truth is not None:
        out["param_error_id"] = param_error_id(problem, res.u, res.params - truth)
    if case.score["iso"] and arm is None:
        out.update(_iso_metrics(problem.model, res.params, base))
    elif case.score["iso"]:
        out["iso_skipped"] = list(ISO_SKIPPED)
    out.update(extra_metrics(case, problem.model, res, problem, base, ds.truth, problem.nominal,
                             method_options(case.calibrate, case.method)))
    write_case_calibration(Path(dataset_path).parents[1], case, res, problem,
                           Path(dataset_path).name)
    return out
