"""Suite scoring of models with error terms (issue 12): their nominal, loaded held-out points,
the terms against the simulator's truth, and the sensitivity to a wrong mass model.

Used by :mod:`armcal.evaluation.scoring.case` (``case_nominal``, ``predict``, ``extra_metrics``).
Metrics (µm unless named otherwise; every one computed at the held-out configurations, whose
readings carry the probing force: ``KEY.heldout.csv`` has it as fx_n,fy_n,fz_n; models with a
compliance term predict with that force, the others cannot):

``deflection_field_um`` / ``deflection_error_um``
    RMS of the true deflection (gravity and the held-out points' probe force) and of the
    calibration's predicted deflection minus the true one, both after removing what the
    calibrated geometric model absorbs (a constant sag is geometry); the truth's deflection
    is that of ``TRUTH.true_terms`` (the calibrator's beam model with the simulated
    compliances and the true mass model, exact to its stated residual).
``encoder_curve_arcsec`` / ``encoder_error_arcsec``
    RMS over the joint ranges (joints 1..3) of the true reading error and of the calibrated
    one minus the true one, each without its mean (a constant is a zero offset: geometry).
``harmonic_coef_error_arcsec``, ``scale_error_ppm``
    RMS error of the fitted harmonic coefficients a_k, b_k against the truth (orders the
    model has), and of ``encoder.d0.scale`` where the model has it.
``compliance_estimates``
    {parameter: [estimate, truth]} [urad/(N m)] -- compliance and mass are confounded and
    the links' definitions differ between base models: read with ``deflection_error_um``.
``term_priors_held``
    groups of term parameters the empirical-Bayes step held at nominal (:mod:`calib.terms.priors`).
``floor_lsq_um``
    models with terms: the floor as ``floor_um`` but without the term priors -- what the data
    alone support for plain least squares (``floor_um`` is the posterior one of the estimator
    used).
``mass_sensitivity_heldout_um`` (``score.mass_sensitivity``)
    held-out errors of the same calibration with the nominal masses of one link (or of all)
    scaled by 0.8 and 1.2: {"link1x0.8": ..., "allx1.2": ...}.
"""

from __future__ import annotations

import numpy as np

from armcal.calib import get_model
from armcal.calib.analysis.floor import floor, param_covariance
from armcal.calib.errors import ArmcalError
from armcal.calib.io.calibration import calibration_from_dict
from armcal.calib.io.joints import read_joints_csv
from armcal.calib.problem.geometry import aligned_errors
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.calibrators import calibrate
from armcal.calib.units import ARCSEC
from armcal.evaluation.scoring.heldout import reading_sigma_of
from armcal.models import joint_ranges, nominal_parameters
from armcal.models.loads import nominal_for_spec, nominal_loads
from armcal.scenarios.schema import Scenario

HELDOUT_SUFFIX = ".heldout.csv"
MASS_FACTORS = (0.8, 1.2)


def case_nominal(spec: str, scenario: Scenario | None):
    """(model, start parameters) of a suite case: the nominal arm's geometry and, for a
    spec with error terms, the nominal arm's mass model with the scenario's gravity and
    trigger force (inputs a user knows), never the truth. ``scenario`` may be None for a
    geometric model of the paper arm only. On an arm file:
    :func:`armcal.evaluation.scoring.arms.nominal_arm_model`."""
    from armcal.evaluation.scoring.arms import case_arm, nominal_arm_model

    arm = case_arm(scenario) if scenario is not None else None
    if arm is not None:
        return nominal_arm_model(spec, scenario, arm)
    model = get_model(spec)
    if not model.terms:
        return model, nominal_parameters(model.name)
    if scenario is None:
        raise ArmcalError(f"model {spec}: a spec with error terms needs the scenario (its arm, "
                          "gravity and trigger force)")
    c = scenario.compliance
    loads = nominal_loads(scenario.arm, scenario.probe.force_n, c.gravity_m_s2, c.material)
    return nominal_for_spec(spec, loads, scenario.arm)


def term_caps(scenario: Scenario, harmonics: int) -> dict:
    """{term group: SI} the documented prior range of each term group of the calibration
    (``models.nominal.tolerances`` of the scenario's arm, one sd): a harmonic coefficient
    the eccentricity (k = 1) or graduation amplitude / sqrt 2, the column scale, a
    compliance -- the most the floor gives a group the data leave open
    (docs/calibration.md, "The floor"). An arm file without a ``[tolerances]`` table
    (the built-in 6- and 7-axis arms, the Panda) caps nothing: its groups keep the size the
    data leave open (``TermPriors.tau_upper``)."""
    from armcal.models.nominal import has_tolerances, tolerances

    if not has_tolerances(scenario.arm):
        return {}
    t = tolerances(scenario.arm)
    caps = {"encoder.scale": t["column_scale_ppm"] * 1e-6,
            "compliance": t["compliance_urad_per_n_m"] * 1e-6}
    for k in range(1, harmonics + 1):
        amp = t["encoder_eccentricity_arcsec" if k == 1 else "encoder_graduation_arcsec"]
        caps[f"encoder.harmonic{k}"] = amp * ARCSEC / np.sqrt(2)
    return caps


def _rms(e) -> float:
    return float(np.sqrt(np.mean(np.asarray(e) ** 2)) * 1e6)


def predict(model, params, joints, forces):
    """Probe centres (N, 3) [m] of ``model`` at ``joints`` under the probe ``forces`` (N, 3)
    [N] (models with a compliance term; the others do not see the load)."""
    return model.tips(params, joints, forces) if model.compliance else model.tips(params,
                                                                                   joints)


def _heldout(base: str, arm=None):
    """(joints, true tips, forces) of the dataset's held-out set (the joint columns of
    ``arm``, an arm file's ArmDescription; None: the paper arm's)."""
    return read_joints_csv(base + HELDOUT_SUFFIX, true_tips=True, forces=True, arm=arm)


def _without(model, x, prefix):
    y = np.array(x, dtype=float)
    y[[i for i, n in enumerate(model.names) if n.startswith(prefix)]] = 0.0
    return y


def _deflection(model, x, q, forces):
    """Deflection predicted by ``model`` at ``x``: with minus without its compliances."""
    if not model.compliance:
        return np.zeros((len(q), 3))
    x_rigid = _without(model, _without(model, x, "encoder."), "compliance.")
    x_comp = _without(model, x, "encoder.")
    if "encoder.d0.scale" in model.names:  # keep the scale: it is geometry for the field
        x_comp[model.index("encoder.d0.scale")] = x_rigid[model.index("encoder.d0.scale")] = (
            x[model.index("encoder.d0.scale")])
    return model.tips(x_comp, q, forces) - model.tips(x_rigid, q)


def _field_metrics(model, params, truth_cal, q, forces) -> dict:
    d_cal = _deflection(model, params, q, forces)
    d_true = _deflection(truth_cal.model, truth_cal.params, q, forces)
    base = model.base
    _, J = base.jacobian_params(params[: base.n_params], q)
    A = J.reshape(-1, base.n_params)

    def rest(v):
        v = v.ravel()
        return v - A @ np.linalg.lstsq(A, v, rcond=1e-10)[0]

    return {"deflection_field_um": _rms(rest(d_true)) * np.sqrt(3),
            "deflection_error_um": _rms(rest(d_cal - d_true)) * np.sqrt(3)}


def _harmonic_curve(model, x, i: int, r: np.ndarray) -> np.ndarray:
    out = np.zeros_like(r)
    for k in range(1, model.harmonics + 1):
        out += (x[model.index(f"encoder.theta{i}.a{k}")] * np.cos(k * r)
                + x[model.index(f"encoder.theta{i}.b{k}")] * np.sin(k * r))
    return out


def _encoder_metrics(model, params, truth_cal) -> dict:
    jr = joint_ranges()
    err, true = [], []
    coef = []
    for i in (1, 2, 3):
        r = np.linspace(jr[i, 0], jr[i, 1], 721)
        t = _harmonic_curve(truth_cal.model, truth_cal.params, i, r)
        c = _harmonic_curve(model, params, i, r) if model.harmonics else np.zeros_like(r)
        err.append((c - t) - np.mean(c - t))
        true.append(t - t.mean())
        for k in range(1, model.harmonics + 1):
            for ab in "ab":
                name = f"encoder.theta{i}.{ab}{k}"
                tv = (truth_cal.params[truth_cal.model.index(name)]
                      if name in truth_cal.model.names else 0.0)
                coef.append(params[model.index(name)] - tv)
    out = {"encoder_curve_arcsec": float(np.sqrt(np.mean(np.square(true)))) / ARCSEC,
           "encoder_error_arcsec": float(np.sqrt(np.mean(np.square(err)))) / ARCSEC}
    if coef:
        out["harmonic_coef_error_arcsec"] = float(np.sqrt(np.mean(np.square(coef)))) / ARCSEC
    if "encoder.d0.scale" in model.names:
        true_scale = truth_cal.params[truth_cal.model.index("scale_0")]
        out["scale_error_ppm"] = float(params[model.index("encoder.d0.scale")]
                                       - true_scale) * 1e6
    return out


def _mass_sensitivity(problem: Problem, method: str, options: dict, x0, base: str) -> dict:
    """Held-out errors of calibrations whose nominal masses are scaled per link / all."""
    q, tips, forces = _heldout(base)
    out_h = {}
    loads = problem.model.loads
    for which in ("link1", "link2", "link3", "all"):
        for f in MASS_FACTORS:
            factors = np.ones(4)
            if which == "all":
                factors[1:] = f
            else:
                factors[int(which[-1])] = f
            model = problem.model.with_loads(loads.with_mass_factors(factors))
            p = Problem(model, problem.data, problem.artifacts, x0, problem.free)
            res = calibrate(p, method, **options)
            key = f"{which}x{f:g}"
            out_h[key] = _rms(aligned_errors(predict(model, res.params, q, forces), tips))
    return {"mass_sensitivity_heldout_um": out_h}


def _floor_without_priors(problem: Problem, u, case, base: str) -> float | None:
    """The floor (docs/calibration.md) of plain least squares on the same data: the terms'
    priors removed."""
    js = reading_sigma_of(case.scenario)
    if not np.any(js > 0):
        return None
    plain = problem.copy()
    plain.set_priors(None)
    q = _heldout(base, problem.model.base.arm)[0]
    cov = param_covariance(plain, u, js, length_sigma=0.0)
    return floor(plain, u, q, "heldout", joint_sigma=js, cov=cov).total_um


def extra_metrics(case, model, res, problem: Problem, base: str, truth: dict, x0,
                  options: dict) -> dict:
    """Metrics of issue 12 for one case (see the module docstring)."""
    out = {}
    if "true_terms" in truth:
        truth_cal = calibration_from_dict(truth["true_terms"], "truth true_terms")
        q, _, forces = _heldout(base)
        out.update(_field_metrics(model, res.params, truth_cal, q, forces))
        out.update(_encoder_metrics(model, res.params, truth_cal))
        if model.compliance:
            out["compliance_estimates"] = {
                n: [float(res.params[model.index(n)] * 1e6),
                    float(truth_cal.params[truth_cal.model.index(n)] * 1e6)]
                for n in model.names if n.startswith("compliance.")}
    pri = res.extra.get("term_priors")
    if pri:
        out["term_priors_held"] = sorted(g for g, v in pri["groups"].items() if v["held"])
    if model.terms:
        out["floor_lsq_um"] = _floor_without_priors(problem, res.u, case, base)
    if model.compliance and case.score.get("mass_sensitivity") and model.base.arm is None:
        out.update(_mass_sensitivity(problem, case.method, options, x0, base))
    return out
