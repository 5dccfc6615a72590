"""The report's model-adequacy section: what a user is warned about without the truth.

Per configuration (variant, grid point, model, method): how often each diagnostic family
fired (:mod:`armcal.calib.analysis.diagnostics`, results field ``diagnostics``) and any
warning did, with 95 % Wilson intervals, and the most frequent warning subject. When the
suite has a variant named ``in-span`` (the same arm without the errors no model has), every
other variant's held-out error is compared with it seed by seed: the ratio of the RMS over
seeds with its paired 95 % bootstrap interval, and whether the effect exceeds 20 %.
"""

from __future__ import annotations

import json
import math
from collections import Counter

import numpy as np

from armcal.calib.analysis.diagnostics import FAMILIES
from armcal.evaluation.reports.stats import percentile_ci, proportion_ci
from armcal.evaluation.reports.tables import axes_label, group

#: the variant other variants are compared with, and the held-out change that matters
REFERENCE = "in-span"
MATTERS = 0.20

INTRO = (
    "What `armcal calibrate` tells a user who has no truth (docs/calibration.md, 'Model "
    "adequacy'): the share of cases in which each diagnostic fired and in which any warning "
    "was printed, with 95 % Wilson intervals. The diagnostics share one family-wise level of "
    "5 %: each of the F families is tested at 5 % / F (Bonferroni), Holm-corrected within "
    "the family. On data the model spans, some warning should appear in at most 5 % of "
    "cases; on data with an error the model lacks that moves the held-out error, they should "
    "fire. 'not tested': the family has no test on these data (the column family needs a "
    "prismatic joint, the probe family sphere touches).")


def _share(k: int, n: int) -> str:
    lo, hi = proportion_ci(k, n)
    return f"{k}/{n} [{100 * lo:.0f}, {100 * hi:.0f} %]" if n else "–"


def _tested(record, family: str) -> bool:
    """The family had a test in this calibration (its smallest p is recorded; results
    written before ``min_p`` existed count as tested)."""
    min_p = record["diagnostics"].get("min_p")
    return min_p is None or min_p.get(family) is not None


def _family_cell(recs, family: str) -> str:
    if not any(_tested(r, family) for r in recs):
        return "not tested"
    return _share(sum(bool(r["diagnostics"]["fired"].get(family)) for r in recs), len(recs))


def _top(recs) -> str:
    """The most frequent significant subject (its count)."""
    c = Counter(s for r in recs for s in r["diagnostics"].get("significant", []))
    if not c:
        return "–"
    subject, k = c.most_common(1)[0]
    return f"{subject} ({k})"


def adequacy_table(records) -> str:
    head = ["variant", "grid", "model", "method", "n", "any warning"] + list(FAMILIES) + [
        "most frequent finding"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, recs in sorted(group(records, ["variant", "axes", "model", "method"]).items()):
        recs = [r for r in recs if isinstance(r.get("diagnostics"), dict)]
        if not recs:
            continue
        r0, n = recs[0], len(recs)
        cells = [r0.get("variant") or "-", axes_label(r0.get("axes", {})), r0["model"],
                 r0["method"], str(n),
                 _share(sum(bool(r["diagnostics"]["warnings"]) for r in recs), n)]
        cells += [_family_cell(recs, f) for f in FAMILIES]
        cells.append(_top(recs))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def effect_rows(records) -> list[dict]:
    """Per non-reference variant, grid point, model and method: the held-out RMS over seeds
    with and without the effect (paired by seed), their ratio and its 95 % interval."""
    key = ["axes", "model", "method", "seed"]
    ref = {tuple(json.dumps(r.get(k), sort_keys=True) for k in key): r for r in records
           if r.get("variant") == REFERENCE}
    rows = []
    for _, recs in sorted(group(records, ["variant", "axes", "model", "method"]).items()):
        r0 = recs[0]
        if r0.get("variant") is None or str(r0["variant"]).startswith(REFERENCE):
            continue
        pairs = [(r["heldout_rms_um"], ref[k]["heldout_rms_um"]) for r in recs
                 if (k := tuple(json.dumps(r.get(x), sort_keys=True) for x in key)) in ref]
        if len(pairs) < 2:
            continue
        on, off = np.array(pairs).T

        def stat(a, b, axis=-1):
            return np.sqrt(np.mean(a**2, axis=axis) / np.mean(b**2, axis=axis))

        lo, hi = percentile_ci((on, off), stat, paired=True)
        ratio = float(stat(on, off))
        warned = sum(bool(r["diagnostics"]["warnings"]) for r in recs
                     if isinstance(r.get("diagnostics"), dict))
        real = lo > 1 or hi < 1  # the interval excludes no change
        rows.append({"variant": r0["variant"], "axes": axes_label(r0.get("axes", {})),
                     "model": r0["model"], "method": r0["method"], "n": len(pairs),
                     "on_um": float(np.sqrt(np.mean(on**2))),
                     "off_um": float(np.sqrt(np.mean(off**2))), "ratio": ratio, "lo": lo,
                     "hi": hi, "matters": real and abs(ratio - 1) > MATTERS,
                     "within": 1 - MATTERS < lo and hi < 1 + MATTERS,
                     "warned": warned, "cases": len(recs)})
    return rows


def effect_table(records) -> str:
    rows = effect_rows(records)
    if not rows:
        return ""
    head = ["variant", "grid", "model", "method", "n", "held-out RMS with [µm]",
            f"without ({REFERENCE}) [µm]", "ratio [95 % CI]", "moves it > 20 %?",
            "any warning"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        ci = f" [{r['lo']:.2f}, {r['hi']:.2f}]" if math.isfinite(r["lo"]) else ""
        verdict = "yes" if r["matters"] else "no" if r["within"] else "unclear"
        lines.append("| " + " | ".join([
            r["variant"], r["axes"], r["model"], r["method"], str(r["n"]), f"{r['on_um']:.2f}",
            f"{r['off_um']:.2f}", f"{r['ratio']:.2f}{ci}", verdict,
            _share(r["warned"], r["cases"])]) + " |")
    return "\n".join(lines)


def adequacy_sections(records) -> list[str]:
    """The report lines (empty when no record carries diagnostics)."""
    if not any(isinstance(r.get("diagnostics"), dict) for r in records):
        return []
    lines = ["## What the user sees: model-adequacy warnings", "", INTRO, "",
             adequacy_table(records), ""]
    effects = effect_table(records)
    if effects:
        lines += [f"### Does the error matter? Held-out error with it against `{REFERENCE}`",
                  "", "Paired by seed: RMS over seeds with / without, its 95 % percentile-"
                  "bootstrap interval; 'yes' when the ratio is beyond ±20 % and its interval "
                  "excludes 1, 'no' when the interval lies within ±20 %, else 'unclear'.", "",
                  effects, ""]
    return lines
