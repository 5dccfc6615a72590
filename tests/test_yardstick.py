"""The suite's yardstick: held-out error / floor over seeds.

Fast (default run): 10 seeds on the kinematic-only simulator through the suites' own scoring
(``heldout_metrics``, ``floor_metrics``): a floor 20 % off, or without one of its terms, puts
the pooled ratio outside [0.9, 1.1] (``make mutate`` proves it). Slow: 40 seeds end to end on
the MuJoCo simulator, and a single-point articulation test that tells a bad model from a good
one."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.calib import calibrate, get_model
from armcal.calib.analysis.floor import workspace_joints
from armcal.calib.io.data import ProbeData
from armcal.calib.problem.artifacts import ArtifactSet
from armcal.calib.problem.residuals import Problem
from armcal.evaluation.reports.report import pooled_ratio
from armcal.evaluation.runs.suite import suite_from_dict
from armcal.evaluation.scoring.case import (
    floor_metrics,
    heldout_metrics,
    prepare_dataset,
    score_case,
)
from armcal.evaluation.scoring.heldout import reading_sigma_of
from armcal.models import joint_ranges, nominal_parameters
from armcal.scenarios.schema import load_scenario
from armcal.sim.synthetic import DEFAULT_CENTRES, perturb

SEEDS = 40
#: the fast yardstick: seeds, touches per sphere, held-out points, reading noise
FAST_SEEDS, FAST_TOUCHES, FAST_HELDOUT = range(1, 11), 100, 300
ANGLE_ARCSEC, COLUMN_UM = 1.0, 1.0
#: the bound on its pooled ratio: over four sets of 10 seeds (1-40) the ratio was 0.997 on
#: average with a standard deviation of 0.012 (seeds 1-10: 1.017); there a floor 20 % too
#: small or too large gives 1.27 or 0.85, one without its reading term 2.9
FAST_BOUND = (0.9, 1.1)


def _cases(tmp_path, seeds, models, iso, overrides=None):
    suite = suite_from_dict({"name": "yardstick", "base": "multi-sphere", "seeds": seeds,
                             "models": models, "methods": ["lm"],
                             "overrides": overrides or {},
                             "calibrate": {"max_iterations": 200},
                             "score": {"heldout": 300, "iso": iso}}, "test")
    out, made = [], set()
    for c in suite.cases:
        base = str(tmp_path / c.dataset_key)
        if c.dataset_key not in made:
            prepare_dataset(c.scenario, c.seed, base, c.score["heldout"], iso)
            made.add(c.dataset_key)
        out.append((c, score_case(c, base + ".mcap")))
    return out


def _touches(truth, centre, n, rng, radius=0.0125):
    """True joints (<= n, 4) of touches on the sphere of probe-centre ``radius`` around
    ``centre`` [m] (kinematic truth ``truth``): IK from random starts, then from the
    configurations that reached the sphere."""
    from armcal.sim.synthetic import solve_ik

    jr = joint_ranges()
    v = rng.normal(size=(4 * n, 3))
    v = (v / np.linalg.norm(v, axis=1)[:, None])
    v = v[v[:, 2] >= -0.2][:n]
    targets = centre + radius * v
    q, ok = np.zeros((len(v), 4)), np.zeros(len(v), bool)
    while ok.sum() < 3:
        q2, ok2 = solve_ik("rpy", truth, targets, rng.uniform(jr[:, 0], jr[:, 1], (len(v), 4)),
                           jr, 15)
        q[ok2], ok = q2[ok2], ok | ok2
    start = q[ok][rng.integers(ok.sum(), size=len(v))]
    q, ok = solve_ik("rpy", truth, targets, np.where(ok[:, None], q, start), jr, 15)
    return q[ok]


def _synthetic_case(seed: int, scenario) -> dict:
    """One seed of the fast yardstick: an RPY-exact arm (Table 3-sized errors), four spheres,
    readings with the scenario's encoder noise; RPY calibrated by LM and scored as the suites
    score (held-out error after alignment, the floor at the held-out readings)."""
    rng = np.random.default_rng(seed)
    rpy = get_model("rpy")
    truth = perturb("rpy", nominal_parameters("rpy"), rng)
    noise = reading_sigma_of(scenario)
    qs = [_touches(truth, c, FAST_TOUCHES, rng) for c in DEFAULT_CENTRES]
    labels = np.concatenate([[f"S{k}"] * len(q) for k, q in enumerate(qs)]).astype(object)
    q = np.concatenate(qs)
    data = ProbeData(labels, q + noise * rng.standard_normal(q.shape), "<synthetic>")
    arts = ArtifactSet.uniform_spheres(data.label_names(), 12.5)
    res = calibrate(Problem(rpy, data, arts, nominal_parameters("rpy")), "lm")
    q_true = workspace_joints(joint_ranges(), FAST_HELDOUT, rng)
    q_h = q_true + noise * rng.standard_normal(q_true.shape)
    out = heldout_metrics(res.problem, res.params, q_h, rpy.tips(truth, q_true),
                          np.zeros((FAST_HELDOUT, 3)))
    out.update(floor_metrics(res.problem, res.u, scenario, q_h, out["heldout_rms_um"]))
    return out


def test_fast_yardstick_held_out_over_floor_is_one():
    """10 seeds, kinematic-only simulator, the suites' scoring: the pooled held-out / floor
    ratio is within FAST_BOUND, both floor terms are there (the reading term dominates:
    100 touches per sphere keep the parameter term, and with it the spread over seeds,
    small), and the interval of the pooled ratio holds it."""
    sc = load_scenario("multi-sphere").replace({"encoder": {
        "counts_per_rev": 0, "read_noise_arcsec": ANGLE_ARCSEC, "column_noise_um": COLUMN_UM,
        "column_resolution_um": 0.0}})
    recs = [_synthetic_case(s, sc) for s in FAST_SEEDS]
    ratio, lo, hi, n = pooled_ratio(recs)
    assert n == len(FAST_SEEDS)
    assert FAST_BOUND[0] <= ratio <= FAST_BOUND[1], (ratio, lo, hi)
    assert lo < ratio < hi
    for r in recs:
        assert 0.1 < r["floor_param_um"] < r["floor_reading_um"]
        assert r["floor_um"] == pytest.approx(np.hypot(r["floor_param_um"],
                                                       r["floor_reading_um"]), rel=1e-12)


@pytest.mark.slow
def test_rpy_lm_held_out_over_floor_is_one(tmp_path):
    """Rigid, RPY-representable arm, RPY + LM, 40 seeds: RMS over seeds of the held-out
    error / mean floor has a 95 % interval that contains 1, half-width <= 0.1."""
    recs = [m for _, m in _cases(tmp_path, list(range(1, SEEDS + 1)), ["rpy"], False)]
    ratio, lo, hi, n = pooled_ratio(recs)
    assert n == SEEDS
    assert lo <= 1.0 <= hi, (ratio, lo, hi)
    assert (hi - lo) / 2 <= 0.1, (ratio, lo, hi)
    assert all(m["floor_reading_um"] > 0 and m["floor_param_um"] > 0 for m in recs)


@pytest.mark.slow
def test_spat_tells_dh_from_rpy(tmp_path):
    """Where DH's held-out error is >= 30x RPY's, its SPAT figure is >= 3x RPY's; no ISO
    touch within 50 mm of a calibration artifact."""
    got = {c.model: m for c, m in _cases(tmp_path, [1], ["rpy", "dh"], True,
                                         {"compliance.enabled": False})}
    rpy, dh = got["rpy"], got["dh"]
    assert dh["heldout_rms_um"] >= 30 * rpy["heldout_rms_um"]
    assert dh["iso_spat_2sigma_um"] >= 3 * rpy["iso_spat_2sigma_um"]
    assert rpy["iso_clearance_mm"] >= 50.0
    assert rpy["iso_articulation_gap_deg"] > 1.0
    assert np.isfinite(rpy["iso_euni_um"]) and np.isfinite(rpy["iso_ldia_um"])


TERM_SEEDS = 40


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["complete", "complete-rich"])
def test_term_model_held_out_over_floor(tmp_path, variant):
    """The floor of the estimator actually used (empirical-Bayes term priors, held groups
    at the size the data cannot exclude; docs/calibration.md) on the simulator, 40 seeds of
    rpy+:compliance,encoder4: the pooled held-out / floor lies in [0.85, 1.18], and at most
    10 % of the seeds lie above their own predicted 95th percentile."""
    from armcal.scenarios.schema import SCENARIO_DIR

    d = {"name": "yardstick-terms", "base": str(SCENARIO_DIR / f"{variant}.toml"),
         "seeds": list(range(7000, 7000 + TERM_SEEDS)),
         "models": ["rpy+:compliance,encoder4"], "methods": ["lm"],
         "calibrate": {"max_iterations": 200}, "score": {"heldout": 300, "iso": False}}
    recs = []
    for c in suite_from_dict(d, "test").cases:
        base = str(tmp_path / c.dataset_key)
        prepare_dataset(c.scenario, c.seed, base, c.score["heldout"], False)
        recs.append(score_case(c, base + ".mcap"))
    ratio, lo, hi, n = pooled_ratio(recs)
    assert n == TERM_SEEDS and 0.85 <= ratio <= 1.18, (ratio, lo, hi)
    above = np.mean([m["heldout_rms_um"] > m["floor_p95_um"] for m in recs])
    assert above <= 0.10, above
    assert all(m["floor_bias_um"] > 0 for m in recs)


def test_heldout_error_does_not_see_the_base_frame(exact_set, heldout_joints):
    """heldout_rms_um is the error after the best rigid alignment: the same arm in another
    base frame (the truth moved rigidly) scores the same; uncalibrated_rms_um is the
    nominal model's, far above the calibrated one's."""
    from scipy.spatial.transform import Rotation

    rpy = get_model("rpy")
    arts = ArtifactSet.uniform_spheres(exact_set.data.label_names(), 12.5)
    res = calibrate(Problem(rpy, exact_set.data, arts, nominal_parameters("rpy")), "lm")
    q = heldout_joints
    true = rpy.tips(exact_set.true_params, q)
    moved = true @ Rotation.from_rotvec([0.02, -0.01, 0.03]).as_matrix().T + [0.1, -0.2, 0.05]
    f = np.zeros((len(q), 3))
    a = heldout_metrics(res.problem, res.params, q, true, f)
    b = heldout_metrics(res.problem, res.params, q, moved, f)
    assert a["heldout_rms_um"] < 1e-3 and b["heldout_rms_um"] < 1e-3
    assert b["uncalibrated_rms_um"] == pytest.approx(a["uncalibrated_rms_um"], rel=1e-6)
    assert a["uncalibrated_rms_um"] > 100.0
