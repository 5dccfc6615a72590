"""The headline at the top of every suite report: one generated sentence per question the
suite asks, each number with its 95 % interval.

The questions follow from what the suite varies (docs/suites.md, 'The headline'):

* several models -> "Which model has the lowest held-out error?"; several methods -> the same
  for methods. The winner is the option with the lowest mean held-out error in the most
  configurations (variant x grid point x the other field); its ratio to the runner-up is the
  RMS ratio over the datasets both ran on (paired), with a percentile-bootstrap interval.
* every grid axis -> "How does the held-out error change with <axis>?": the best
  model/method's mean held-out error at each value (Student-t interval over seeds).
* several variants -> "Which variant gives the lowest held-out error?": the lowest and the
  highest for the best model/method and their ratio of means (bootstrap interval).
* always -> "How close is it to the floor?": the best configuration's pooled held-out / floor
  and how many configurations are within :data:`NEAR_FLOOR` x their floor (upper bound).
"""

from __future__ import annotations

import json
import math

import numpy as np

from armcal.evaluation.reports.arms import paired_ratio
from armcal.evaluation.reports.budget import ratio_of_means
from armcal.evaluation.reports.stats import mean_ci, pooled_ratio
from armcal.evaluation.reports.tables import (
    axis_name,
    axis_value,
    condition_label,
    group,
    natural_key,
)

#: "near the floor": the upper bound of held-out / floor at most this
NEAR_FLOOR = 1.5
CONFIG = ["variant", "axes", "model", "method"]


def _interval(lo: float, hi: float, fmt: str) -> str:
    return f" [{fmt.format(lo)}, {fmt.format(hi)}]" if math.isfinite(lo) else \
        " (no interval: fewer than 3 seeds)"


def heldout_text(recs: list[dict]) -> str:
    """``1.36 µm [0.55, 2.17]``: mean held-out RMS over seeds with its 95 % Student-t
    interval (lower bound at least 0: an error is not negative)."""
    m, _, hw = mean_ci([r.get("heldout_rms_um") for r in recs])
    if not math.isfinite(hw):
        return f"{m:#.3g} µm (one seed: no interval)"
    return f"{m:#.3g} µm [{max(m - hw, 0.0):#.3g}, {m + hw:#.3g}]"


def _mean(recs) -> float:
    return mean_ci([r.get("heldout_rms_um") for r in recs])[0]


def _config_name(recs: list[dict]) -> str:
    r = recs[0]
    cond = condition_label(r)
    return f"{r['model']} / {r['method']}" + (f" ({cond})" if cond else "")


def best_config(records: list[dict]) -> list[dict]:
    """The records of the configuration with the lowest mean held-out error."""
    groups = [g for g in group(records, CONFIG).values() if math.isfinite(_mean(g))]
    return min(groups, key=_mean)


def _winner(records: list[dict], field: str) -> tuple[str, str | None, int, int]:
    """(winner, runner-up or None, configurations won, configurations) of ``field``."""
    others = [f for f in CONFIG if f != field]
    wins: dict = {}
    n_conf = 0
    for recs in group(records, others).values():
        means = {o: _mean(rs) for (o,), rs in group(recs, [field]).items()}
        means = {o: m for o, m in means.items() if math.isfinite(m)}
        if len(means) < 2:
            continue
        n_conf += 1
        best = min(means, key=means.get)
        wins[best] = wins.get(best, 0) + 1
    if not wins:
        return "", None, 0, 0
    logmean = {(o,): np.mean(np.log([max(_mean(rs), 1e-12) for rs in
                                      group(g, others).values()]))
               for (o,), g in group(records, [field]).items()}
    ranked = sorted(logmean, key=lambda o: (-wins.get(o[0], 0), logmean[o]))
    return ranked[0][0], (ranked[1][0] if len(ranked) > 1 else None), wins.get(ranked[0][0],
                                                                              0), n_conf


def _pair_key(r: dict, field: str) -> str:
    return json.dumps([r.get(f) for f in CONFIG + ["seed"] if f != field], sort_keys=True)


def compare_sentence(records: list[dict], field: str) -> str | None:
    """"Which model/method ...?" for ``field`` ('model' or 'method'); None if it does not
    vary."""
    best, second, won, n_conf = _winner(records, field)
    if not best:
        return None
    label = {"model": "model", "method": "method"}[field]
    b = json.loads(best)
    text = (f"**Which {label} has the lowest held-out error?** {b}, in {won} of {n_conf} "
            f"configurations")
    if second is None:
        return text + "."
    a_recs = {_pair_key(r, field): r for r in records if json.dumps(r[field]) == best}
    b_recs = {_pair_key(r, field): r for r in records if json.dumps(r[field]) == second}
    x, lo, hi, n = paired_ratio(a_recs, b_recs, "heldout_rms_um")
    if not n:
        return text + "."
    verdict = ""
    if math.isfinite(lo):
        verdict = ("; lower at 95 %" if hi < 1 else
                   "; not distinguishable from it at 95 % (the interval includes 1)"
                   if lo <= 1 else "; higher at 95 %: the winner of most configurations "
                   "is not the lowest over all")
    return (text + f"; over the {n} datasets both ran on, its RMS held-out error is "
            f"{x:#.3g}×{_interval(lo, hi, '{:#.3g}')} that of the runner-up, "
            f"{json.loads(second)} (paired, 95 % bootstrap){verdict}.")


def axis_sentence(records: list[dict], key: str, best: list[dict]) -> str:
    """"How does the held-out error change with <axis>?" for the best model/method."""
    r0 = best[0]
    mine = [r for r in records if r["model"] == r0["model"] and r["method"] == r0["method"]
            and (r.get("variant") or "") == (r0.get("variant") or "") and key in r["axes"]]
    values = sorted({json.dumps(r["axes"][key]) for r in mine},
                    key=lambda v: (0, json.loads(v), "") if isinstance(json.loads(v), int |
                                                                      float) and not
                    isinstance(json.loads(v), bool) else (1, 0, natural_key(v)))
    parts = [f"{heldout_text([r for r in mine if json.dumps(r['axes'][key]) == v])} at "
             f"{axis_value(json.loads(v))}" for v in values]
    return (f"**How does the held-out error change with {axis_name(key)}?** For "
            f"{r0['model']} / {r0['method']}: " + ", ".join(parts)
            + " (mean, 95 % CI over seeds).")


def variant_sentence(records: list[dict], best: list[dict]) -> str | None:
    """"Which variant gives the lowest held-out error?" for the best model/method."""
    r0 = best[0]
    mine = [r for r in records if r["model"] == r0["model"] and r["method"] == r0["method"]
            and r.get("axes") == r0.get("axes")]
    by = {json.loads(k[0]) or "-": g for k, g in group(mine, ["variant"]).items()
          if math.isfinite(_mean(g))}
    if len(by) < 2:
        return None
    lo_v, hi_v = min(by, key=lambda v: _mean(by[v])), max(by, key=lambda v: _mean(by[v]))
    h = [[r["heldout_rms_um"] for r in by[v] if r.get("heldout_rms_um") is not None]
         for v in (hi_v, lo_v)]
    g, glo, ghi = ratio_of_means(*h)
    return (f"**Which variant gives the lowest held-out error?** For {r0['model']} / "
            f"{r0['method']}: {lo_v}, {heldout_text(by[lo_v])}; the highest is {hi_v}, "
            f"{heldout_text(by[hi_v])}, {g:#.3g}×{_interval(glo, ghi, '{:#.3g}')} the lowest "
            f"(ratio of means, 95 % bootstrap; {len(by)} variants).")


def floor_sentence(records: list[dict], best: list[dict]) -> str | None:
    """"How close is it to the floor?" for the best configuration, and how many are near."""
    ratio, lo, hi, n = pooled_ratio(best)
    if not n:
        return None
    near = total = 0
    for recs in group(records, CONFIG).values():
        rr, rlo, rhi, rn = pooled_ratio(recs)
        if rn:
            total += 1
            near += (rhi if math.isfinite(rhi) else rr) <= NEAR_FLOOR
    return (f"**How close to the floor?** The best configuration, {_config_name(best)}, "
            f"has {heldout_text(best)} held-out RMS, {ratio:#.3g}×"
            f"{_interval(lo, hi, '{:#.3g}')} its floor (pooled over {n} seeds, 95 % "
            f"bootstrap); configurations within {NEAR_FLOOR:g}× their floor (upper bound of "
            f"the interval): {near} of {total}.")


def headline(records: list[dict]) -> list[str]:
    """The headline's sentences (Markdown) for the successful records of a suite."""
    if not any(r.get("heldout_rms_um") is not None for r in records):
        return []
    best = best_config(records)
    out = [compare_sentence(records, "model"), compare_sentence(records, "method")]
    out += [axis_sentence(records, k, best)
            for k in sorted({k for r in records for k in r.get("axes", {})})]
    out += [variant_sentence(records, best), floor_sentence(records, best)]
    return [s for s in out if s]
