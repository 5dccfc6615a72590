"""The report's yardstick: floor terms, pooled held-out / floor, identifiability warnings."""

from __future__ import annotations

import numpy as np
import pytest
from integrity_data import as_run_folder

from armcal.evaluation.reports.report import pooled_ratio, weak_warnings, write_report


def _records():
    rng = np.random.default_rng(0)
    out = []
    for seed in range(1, 9):
        for model, share in (("rpy", None), ("rpy+", 0.97), ("mdh", 0.2)):
            r = {"case_id": f"{model}-lm-s{seed}", "status": "ok", "model": model,
                 "method": "lm", "seed": seed, "variant": "complete", "axes": {},
                 "heldout_rms_um": float(abs(rng.normal(1.3, 0.15))), "floor_um": 1.3,
                 "floor_param_um": 0.8, "floor_reading_um": 1.0, "floor_ratio": 1.0,
                 "iso_spat_2sigma_um": 3.0, "iso_clearance_mm": 93.9 + seed}
            if share is not None:
                r["floor_share_scale" if model == "rpy+" else "floor_share_tilt"] = share
            out.append(r)
    return out


def test_pooled_ratio_interval_covers_and_shrinks():
    recs = [{"heldout_rms_um": float(x), "floor_um": 1.0}
            for x in np.random.default_rng(1).normal(1.0, 0.1, 100)]
    r, lo, hi, n = pooled_ratio(recs)
    assert n == 100 and lo < r < hi and lo < 1.0 < hi and hi - lo < 0.1
    assert pooled_ratio(recs[:10])[2] - pooled_ratio(recs[:10])[1] > hi - lo
    assert pooled_ratio([{"heldout_rms_um": 1.0, "floor_um": 2.0}])[:2] == (0.5, pytest.approx(
        float("nan"), nan_ok=True))


def test_weak_direction_is_flagged_from_its_share_only():
    lines = weak_warnings(_records())
    assert len(lines) == 1
    assert lines[0].startswith("- ⚠ rpy+ / lm (complete, -): 97 % of its predicted "
                               "parameter floor (0.80 µm) is the uncertainty of the column "
                               "scale")


def test_report_shows_floor_terms_yardstick_warnings_and_iso(tmp_path):
    as_run_folder(tmp_path, _records())
    text = write_report(tmp_path).read_text()
    assert "| converged | held-out RMS [µm] | floor [µm] | held-out / floor |" in text
    assert "floor: parameters [µm] | floor: reading [µm]" in text  # in the last section
    assert "⚠ column scale 97 %" in text  # next to the numbers, in the summary row
    assert "## Held-out error against the floor" in text
    assert "## Results explained by identifiability" in text
    assert "closest test touch to a calibration artifact's probe-centre sphere was 94.9 mm" \
        in text
    assert "docs/calibration.md, 'The floor'" in text and "1 is the best possible" not in text


def _with(recs, model, **fields):
    return [dict(r, **fields) if r["model"] == model else r for r in recs]


def test_identifiability_sentences_follow_the_quantities():
    """The weak-direction warning says "a ball bar fixes it" only for data without a
    calibrated length, "what these data allow" only when the held-out error is at its floor,
    and "error the model does not represent" (naming the best model on the same data) when
    the pooled ratio's interval lies above 1 (issue 19: complete has a ball bar and rpy+'s
    error there is model error)."""
    recs = _with(_records(), "rpy+", n_lengths=0)
    line = weak_warnings(recs)[0]
    assert "no calibrated length; a ball bar or ball plate fixes" in line
    assert "is what these data allow this estimator" in line and "model does not" not in line
    recs = [dict(r, heldout_rms_um=30.0 + r["seed"]) if r["model"] == "rpy+" else r
            for r in _with(_records(), "rpy+", n_lengths=1)]
    line = weak_warnings(recs)[0]
    assert "even with the 1 calibrated length(s) in these data" in line
    assert "fixes" not in line and "what these data allow" not in line
    assert "error the model does not represent" in line and "rpy reaches" in line
    line = weak_warnings(_records())[0]  # n_lengths unknown: nothing said about lengths
    assert "calibrated length" not in line and "fixes" not in line


def test_unconverged_fits_are_flagged_everywhere(tmp_path):
    """A model/method whose fits did not converge is flagged in the header line, the summary
    and yardstick rows and its plot labels; converged ones are not."""
    recs = _with(_records(), "mdh", converged=False, fit_status="iteration_cap")
    recs = _with(recs, "rpy", converged=True, fit_status="converged_ftol")
    as_run_folder(tmp_path, recs)
    text = write_report(tmp_path).read_text()
    assert "24 ok, 0 failed. ⚠ 8 of the 24 ok cases did not converge — mdh/lm 8/8 not " \
           "converged (iteration_cap)" in text
    # summary, yardstick, and the last section's two tables
    assert text.count("⚠ 8/8 not converged (iteration_cap)") == 4
    from armcal.evaluation.reports.report import _label

    assert _label("mdh/lm", [r for r in recs if r["model"] == "mdh"]).endswith(
        "(⚠ 8/8 not converged)")
    assert _label("rpy/lm", [r for r in recs if r["model"] == "rpy"]) == "rpy/lm"


def test_pooled_ratio_interval_coverage_is_simulated_and_printed(tmp_path):
    """The yardstick interval's coverage at its n (reports/stats.ratio_coverage) is >= 90 %
    where the report prints the interval (n >= MIN_SEEDS_FOR_INTERVAL), and is printed
    beside it; below that n the report shows no interval."""
    from armcal.evaluation.reports.stats import MIN_SEEDS_FOR_INTERVAL, ratio_coverage

    assert ratio_coverage(MIN_SEEDS_FOR_INTERVAL) >= 0.90
    assert ratio_coverage(40) >= 0.90 and ratio_coverage(3) < 0.90
    rng = np.random.default_rng(2)
    recs = [{"case_id": f"rpy-lm-s{s}", "status": "ok", "model": "rpy", "method": "lm",
             "seed": s, "variant": "v", "axes": {}, "floor_um": 1.0, "floor_param_um": 0.5,
             "floor_reading_um": 0.9, "heldout_rms_um": float(np.sqrt(rng.chisquare(3) / 3))}
            for s in range(40)]
    from armcal.evaluation.reports.report import yardstick_table

    row = yardstick_table(recs).splitlines()[-1]
    assert f"(coverage {100 * ratio_coverage(40):.0f} % at n = 40)" in row
    assert "coverage" not in yardstick_table(recs[:5]).splitlines()[-1]
