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
    assert "floor: parameters [µm] | floor: reading [µm] | held-out / floor" in text
    assert "⚠ column scale 97 %" in text  # next to the numbers, in the summary row
    assert "## Held-out error against the floor" in text
    assert "## Results explained by identifiability" in text
    assert "closest test touch to a calibration artifact's probe-centre sphere was 94.9 mm" \
        in text
    assert "docs/calibration.md, 'The floor'" in text and "1 is the best possible" not in text
