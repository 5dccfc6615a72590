"""The suite's yardstick end to end on the simulator (slow): held-out / floor over seeds, and
a single-point articulation test that tells a bad model from a good one."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.evaluation.reports.report import pooled_ratio
from armcal.evaluation.runs.suite import suite_from_dict
from armcal.evaluation.scoring.case import prepare_dataset, score_case

SEEDS = 40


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
