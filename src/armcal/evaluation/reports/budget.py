"""The suite report's budget section: held-out error and floor against the touch budget, one
line per plan family (variants named ``FAMILY-BUDGET``, as the ``design`` suites name them,
:mod:`armcal.evaluation.design.suites`)."""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from armcal.evaluation.reports.figures import floor_legend, mark_floor, save_png, series_style
from armcal.evaluation.reports.stats import mean_ci, percentile_ci
from armcal.evaluation.reports.tables import natural_key


def _family(variant: str) -> tuple[str, int] | None:
    name, _, budget = (variant or "").rpartition("-")
    return (name, int(budget)) if name and budget.isdigit() else None


def budget_plots(records: list[dict], out: Path) -> list[tuple[str, str]]:
    """Held-out error and floor against the touch budget, one line per plan family
    (variants named FAMILY-BUDGET; mean and 95 % interval over seeds). Returns [(title,
    file)] -- nothing when the records have no such variants."""
    groups = defaultdict(lambda: defaultdict(list))
    for r in records:
        fb = _family(r.get("variant", ""))
        if fb:
            groups[fb[0]][fb[1]].append(r)
    if not any(len(v) > 1 for v in groups.values()):
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    for ax, key, title in ((axes[0], "heldout_rms_um", "held-out RMS"),
                           (axes[1], "floor_um", "floor")):
        fams = sorted(groups.items(), key=lambda kv: natural_key(kv[0]))
        for (fam, by), style in zip(fams, series_style(len(fams)), strict=True):
            xs = sorted(by)
            st = [mean_ci([r.get(key) for r in by[x]]) for x in xs]
            ax.errorbar(xs, [s[0] for s in st], yerr=[0 if not math.isfinite(s[2]) else s[2]
                                                      for s in st],
                        capsize=3, label=fam, **style)
            if key == "heldout_rms_um":  # the floor beside the held-out error
                mark_floor(ax, xs, [mean_ci([r.get("floor_um") for r in by[x]])[0]
                                    for x in xs], style["color"])
        ax.set(xlabel="touch budget", ylabel=f"{title} [µm]", xscale="log", yscale="log",
               title=f"{title} vs budget (mean, 95 % CI over seeds)")
        ax.set_xticks(sorted({b for by in groups.values() for b in by}))
        ax.xaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        floor_legend(ax)
    save_png(fig, out / "budget.png")
    plt.close(fig)
    return [("Held-out error and floor against the touch budget", "budget.png")]


#: the family every other plan is compared with at the same budget
REFERENCE_FAMILY = "paper"
BUDGET_NOTE = (
    "Mean ± 95 % CI half-width over seeds. 'paper / this': the paper plan's mean held-out "
    "error at the same budget over this plan's (percentile bootstrap over seeds). The "
    "held-out readings carry their own noise (the floor's reading term), so no plan's "
    "held-out error falls below it: 'bound' is the largest gain over the paper plan any "
    "plan could show.")


def ratio_of_means(a, b, n_resamples: int = 2000) -> tuple[float, float, float]:
    """mean(a) / mean(b) with a 95 % percentile-bootstrap interval (the two samples resampled
    independently, seeded): (ratio, lo, hi); no interval below 3 values per sample."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ratio = float(a.mean() / b.mean())
    if min(len(a), len(b)) < 3:
        return ratio, math.nan, math.nan
    lo, hi = percentile_ci((a, b), lambda x, y, axis=-1: x.mean(axis) / y.mean(axis),
                           paired=False, n_resamples=n_resamples)
    return ratio, lo, hi


def _heldout(rs) -> list[float]:
    return [r["heldout_rms_um"] for r in rs if r.get("heldout_rms_um") is not None]


def budget_table(records: list[dict]) -> str:
    """Markdown: held-out error and floor per family and budget (mean ± 95 % CI half-width
    over seeds), and how many times smaller the held-out error is than the paper plan's at
    the same budget (with its interval), beside the bound the held-out readings' own noise
    sets: no plan's held-out error falls below the floor's reading term."""
    rows = defaultdict(list)
    for r in records:
        fb = _family(r.get("variant", ""))
        if fb:
            rows[fb].append(r)
    lines = ["| plan | budget | seeds | held-out RMS [µm] | floor [µm] | floor: reading "
             f"[µm] | {REFERENCE_FAMILY} / this, held-out [95 % CI] | bound: "
             f"{REFERENCE_FAMILY} / reading term |", "|---|---|---|---|---|---|---|---|"]
    for (fam, b), rs in sorted(rows.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        h = mean_ci(_heldout(rs))
        f = mean_ci([r.get("floor_um") for r in rs])
        fr = mean_ci([r.get("floor_reading_um") for r in rs])
        ref = _heldout(rows.get((REFERENCE_FAMILY, b), []))
        gain = bound = "–"
        if ref and fam != REFERENCE_FAMILY and _heldout(rs):
            g, lo, hi = ratio_of_means(ref, _heldout(rs))
            gain = f"{g:.2f}" + (f" [{lo:.2f}, {hi:.2f}]" if math.isfinite(lo) else "")
        if ref and math.isfinite(fr[0]) and fr[0] > 0:
            bound = f"{np.mean(ref) / fr[0]:.2f}"
        reading = f"{fr[0]:.3f}" if math.isfinite(fr[0]) else "–"
        lines.append(f"| {fam} | {b} | {len(rs)} | {h[0]:.3f} ± {h[2]:.3f} | "
                     f"{f[0]:.3f} ± {f[2]:.3f} | {reading} | {gain} | {bound} |")
    return "\n".join(lines)
