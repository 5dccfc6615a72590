"""The suite report's plots of held-out error: convergence, accuracy vs every grid axis, per
variant, per model and per method.

Every plot keeps the rules of :mod:`armcal.evaluation.reports.figures` (one colour and marker
per series, a size cap) and :mod:`armcal.evaluation.reports.tables` (words, not keys, as labels;
numbers inside names sorted by value). Where a plot shows held-out error, each series' mean
floor (the predicted held-out error from the readings' noise alone, docs/calibration.md) is
drawn beside it in the same colour, dashed. Nothing is pooled over unlike configurations: a
model is shown per variant and grid point, not averaged over them.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

from armcal.evaluation.reports.figures import floor_legend, mark_floor, save_png, series_style
from armcal.evaluation.reports.stats import mean_ci
from armcal.evaluation.reports.tables import (
    axis_name,
    axis_value,
    condition_label,
    group,
    natural_key,
    unconverged_label,
)

HELDOUT = "held-out RMS [µm] (log)"


def _series_label(key: tuple, recs) -> str:
    """'model / method' (the group key's values), its unconverged fits flagged."""
    return unconverged_label(" / ".join(str(json.loads(k)) for k in key), recs)


def _stat(values) -> tuple[float, float]:
    """(mean, 95 % half-width or 0) of finite values."""
    m, _, hw = mean_ci(values)
    return m, (hw if math.isfinite(hw) else 0.0)


def by_category(ax, records, categories: list, category_of, series_keys, numeric: bool):
    """Held-out RMS per category (x), one series per value of ``series_keys``: lines with
    error bars for numeric categories, grouped bars otherwise; each series' mean floor per
    category dashed in its colour. ``categories`` are JSON strings in plot order."""
    groups = list(group(records, series_keys).items())
    width = 0.8 / max(len(groups), 1)
    for gi, ((key, recs), style) in enumerate(zip(groups, series_style(len(groups)),
                                                  strict=True)):
        by = defaultdict(list)
        for r in recs:
            by[category_of(r)].append(r)
        cats = [c for c in categories if c in by]
        held = [_stat([r.get("heldout_rms_um") for r in by[c]]) for c in cats]
        floor = [mean_ci([r.get("floor_um") for r in by[c]])[0] for c in cats]
        if numeric:
            x = [json.loads(c) for c in cats]
            ax.errorbar(x, [h[0] for h in held], yerr=[h[1] for h in held], capsize=3,
                        label=_series_label(key, recs), **style)
        else:
            x = [categories.index(c) + (gi - (len(groups) - 1) / 2) * width for c in cats]
            ax.bar(x, [h[0] for h in held], width, yerr=[h[1] for h in held], capsize=3,
                   label=_series_label(key, recs), color=style["color"])
        if any(math.isfinite(f) for f in floor):
            mark_floor(ax, x, floor, style["color"], None if numeric else width)


def convergence_plot(plt, records, out: Path) -> list:
    """Convergence curves: the first case of each model/method."""
    fig, ax = plt.subplots(figsize=(7, 4))
    groups = [(k, recs, [r["history"] for r in recs if r.get("history")])
              for k, recs in group(records, ["model", "method"]).items()]
    groups = [(k, recs, hs) for k, recs, hs in groups if hs]
    for (key, recs, hs), style in zip(groups, series_style(len(groups)), strict=True):
        ax.plot([p[0] for p in hs[0]], [p[1] for p in hs[0]],
                label=_series_label(key, recs),
                markevery=max(1, len(hs[0]) // 8), ms=4, **style)
    made = []
    if ax.lines:
        ax.set(xlabel="iteration / generation", ylabel="f (train) [µm] (log)", yscale="log",
               title="Convergence (first case of each model/method)")
        ax.set_xscale("symlog", linthresh=10)
        ax.set_xlim(left=0)
        ax.legend(fontsize=7, ncol=2 if len(groups) > 8 else 1)
        save_png(fig, out / "convergence.png")
        made.append(("Convergence", "convergence.png"))
    plt.close(fig)
    return made


def axis_plots(plt, records, out: Path) -> list:
    """Accuracy vs every grid axis: lines for numbers, grouped bars for other values; one
    series per variant (when several), model and method."""
    made = []
    series = ["variant", "model", "method"] if len({r.get("variant") for r in records}) > 1 \
        else ["model", "method"]
    for key in sorted({k for r in records for k in r.get("axes", {})}):
        raw = {json.dumps(r["axes"][key]) for r in records if key in r["axes"]}
        numeric = all(isinstance(json.loads(v), int | float) and
                      not isinstance(json.loads(v), bool) for v in raw)
        values = sorted(raw, key=lambda v: (json.loads(v) if numeric else natural_key(v)))
        fig, ax = plt.subplots(figsize=(7, 4))
        by_category(ax, records, values, lambda r, k=key: json.dumps(r["axes"].get(k)),
                    series, numeric)
        name_ = axis_name(key)
        if not numeric:
            ax.set_xticks(range(len(values)), [axis_value(json.loads(v)) for v in values])
        elif "noise" in key or "stiffness" in key:
            ax.set_xscale("log")
        ax.set(xlabel=name_, ylabel=HELDOUT, yscale="log",
               title=f"Accuracy vs {name_} (mean, 95 % CI over seeds)")
        floor_legend(ax)
        name = f"vs_{key.replace('.', '_')}.png"
        save_png(fig, out / name)
        made.append((f"Accuracy vs {name_}", name))
        plt.close(fig)
    return made


def variant_plot(plt, records, out: Path) -> list:
    """Variants (named alternatives) as categories, in natural order (x0.25 < x1 < x4)."""
    variants = sorted({r.get("variant") or "" for r in records}, key=natural_key)
    if len(variants) < 2:
        return []
    cats = [json.dumps(v) for v in variants]
    fig, ax = plt.subplots(figsize=(max(8, 0.7 * len(variants)), 4.5))
    by_category(ax, records, cats, lambda r: json.dumps(r.get("variant") or ""),
                ["model", "method"], False)
    ax.set_xticks(range(len(variants)), variants, rotation=30 if len(variants) > 5 else 0,
                  ha="right" if len(variants) > 5 else "center")
    ax.set(ylabel=HELDOUT, yscale="log",
           title="Accuracy per variant (mean, 95 % CI over seeds)")
    floor_legend(ax)
    save_png(fig, out / "variants.png")
    plt.close(fig)
    return [("Accuracy per variant", "variants.png")]


def per_option_plots(plt, records, out: Path) -> list:
    """Models and methods compared (``models.png``, ``methods.png``): one bar per model (or
    method) and configuration (variant, grid point and the other field), never pooled over
    configurations."""
    made = []
    for field, other, title in (("model", "method", "Kinematic models"),
                                ("method", "model", "Calibration methods")):
        options = sorted({r[field] for r in records}, key=natural_key)
        if len(options) < 2:
            continue
        cats = [json.dumps(o) for o in options]
        keyed = [{**r, "_condition": ", ".join(p for p in (condition_label(r),
                                                             str(r[other])) if p)}
                 for r in records]
        many = len(options) > 5
        fig, ax = plt.subplots(figsize=(max(7, 0.8 * len(options)), 4.5))
        by_category(ax, keyed, cats, lambda r, f=field: json.dumps(r[f]), ["_condition"],
                    False)
        ticks = [unconverged_label(str(o), [r for r in records if r[field] == o])
                 for o in options]
        ax.set_xticks(range(len(options)), ticks, rotation=30 if many else 0,
                      ha="right" if many else "center", fontsize=7 if many else 9)
        ax.set(ylabel=HELDOUT, yscale="log",
               title=f"{title}: held-out error per configuration (mean, 95 % CI)")
        floor_legend(ax)
        name = f"{field}s.png"
        save_png(fig, out / name)
        made.append((title, name))
        plt.close(fig)
    return made


def heldout_plots(records, out: Path) -> list[tuple[str, str]]:
    """Every plot above: [(title, file name)]."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    made = []
    for plot in (convergence_plot, axis_plots, variant_plot, per_option_plots):
        made += plot(plt, records, out)
    return made
