"""The report's model-adequacy tables (evaluation/reports/adequacy.py): shares, families
without a test, and the held-out ratio against `in-span`."""

import numpy as np

from armcal.calib.analysis.diagnostics import FAMILIES
from armcal.evaluation.reports.adequacy import adequacy_table, effect_rows


def _record(variant: str, seed: int, heldout: float, fired: set[str], untested=("column",)):
    diag = {"warnings": [f"warning: {f}" for f in sorted(fired)],
            "fired": {f: f in fired for f in FAMILIES},
            "min_p": {f: (None if f in untested else (1e-4 if f in fired else 0.5))
                      for f in FAMILIES},
            "significant": sorted(fired)}
    return {"variant": variant, "axes": {}, "model": "rpy", "method": "lm", "seed": seed,
            "heldout_rms_um": heldout, "diagnostics": diag}


def _row(table: str, variant: str) -> list[str]:
    line = next(x for x in table.splitlines() if x.startswith(f"| {variant} |"))
    return [c.strip() for c in line.strip("|").split("|")]


def test_shares_and_families_without_a_test():
    """Out of 10 in-span cases 1 warns (chi2); out of 10 with the effect 7 (mount); the
    column family, never tested, says so instead of 0/10."""
    recs = [_record("in-span", s, 5.0, {"chi2"} if s == 0 else set()) for s in range(10)]
    recs += [_record("tripod", s, 10.0, {"mount"} if s < 7 else set()) for s in range(10)]
    table = adequacy_table(recs)
    head = [c.strip() for c in table.splitlines()[0].strip("|").split("|")]
    ref, tri = _row(table, "in-span"), _row(table, "tripod")
    assert ref[head.index("any warning")].startswith("1/10 ")
    assert ref[head.index("chi2")].startswith("1/10 ")
    assert tri[head.index("mount")].startswith("7/10 ")
    assert tri[head.index("chi2")].startswith("0/10 ")
    assert ref[head.index("column")] == tri[head.index("column")] == "not tested"


def test_the_held_out_ratio_is_paired_by_seed():
    """Held-out RMS with the effect twice the in-span one on every seed: ratio 2 with a
    zero-width interval, 'matters'; a 5 % change is within the 20 %."""
    rng = np.random.default_rng(3)
    base = rng.uniform(4, 6, 20)
    recs = [_record("in-span", s, float(b), set()) for s, b in enumerate(base)]
    recs += [_record("double", s, float(2 * b), {"mount"}) for s, b in enumerate(base)]
    recs += [_record("small", s, float(1.05 * b), set()) for s, b in enumerate(base)]
    rows = {r["variant"]: r for r in effect_rows(recs)}
    assert np.isclose(rows["double"]["ratio"], 2.0) and rows["double"]["matters"]
    assert np.isclose(rows["double"]["lo"], 2.0) and np.isclose(rows["double"]["hi"], 2.0)
    assert rows["double"]["warned"] == 20
    assert np.isclose(rows["small"]["ratio"], 1.05) and rows["small"]["within"]
    assert not rows["small"]["matters"]
