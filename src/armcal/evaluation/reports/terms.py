"""The suite report's sections on error terms (issue 12): what each term recovers against the
simulator's truth, the floors per model spec and scenario beside the achieved errors, and the
sensitivity to a wrong mass model. Metric definitions: docs/suites.md (results fields)."""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from armcal.evaluation.reports.figures import save_png, series_style
from armcal.evaluation.reports.stats import mean_ci
from armcal.evaluation.reports.tables import axes_label, group, mean_sd_cell, natural_key

#: "what each term recovers": (key, header, format)
RECOVERY = (
    ("heldout_rms_um", "held-out RMS [µm]", "{:.2f}"),
    ("deflection_field_um", "deflection: true [µm]", "{:.2f}"),
    ("deflection_error_um", "deflection: left [µm]", "{:.2f}"),
    ("encoder_curve_arcsec", "encoder error: true [″]", "{:.2f}"),
    ("encoder_error_arcsec", "encoder error: left [″]", "{:.2f}"),
    ("harmonic_coef_error_arcsec", "harmonic coef. error [″]", "{:.2f}"),
    ("scale_error_ppm", "column scale error [ppm]", "{:+.1f}"),
)
RECOVERY_INTRO = (
    "Per model, over the held-out configurations and their probe forces: the RMS of the true "
    "deflection and of the true encoder reading error (each without what the geometry "
    "absorbs: a constant sag, a zero offset), and what is left of each after calibration, "
    "i.e. the model's prediction minus the truth (a model without the term leaves all of "
    "it). Coefficient and scale errors are against the truth's own values "
    "(`armcal export --truth`). Mean ± sd over seeds; definitions in docs/suites.md.")
FLOORS_INTRO = (
    "What the data can support, beside what was achieved: per model spec (rows) and "
    "scenario (columns), held-out RMS over seeds / the mean floor of the estimator used / "
    "the mean floor of plain least squares on the same data (no term priors; for models "
    "without terms the two floors are the same). The estimator's floor includes the bias of "
    "shrinking and holding term groups at the sizes the data leave open; the plain-LSQ "
    "floor is the noise of fitting every term freely. A plain-LSQ floor far above the "
    "estimator's means the priors, not the data, keep those terms in check.")
MASS_INTRO = (
    "Each calibration repeated with a wrong nominal mass model, one link's mass (or all "
    "links') × 0.8 and × 1.2, used both to calibrate and to predict; held-out RMS [µm], "
    "mean ± sd over seeds, beside the correct masses.")


def _groups(records) -> dict:
    """{(variant, grid label, model): [record, ...]}, sorted."""
    out = {}
    for key, recs in group(records, ["variant", "axes", "model"]).items():
        variant, axes, model = (json.loads(k) for k in key)
        out[(variant or "-", axes_label(axes or {}), model)] = recs
    return out


def _cell(values, fmt: str) -> str:
    mean, sd, _ = mean_ci(values)
    return mean_sd_cell(mean, sd, fmt)


def has_terms(records) -> bool:
    return any(":" in r["model"] for r in records)


def recovery_table(records) -> str:
    """One row per (variant, grid, model): the truth's effects and what each model leaves."""
    head = ["variant", "grid", "model", "n"] + [h for _, h, _ in RECOVERY] + [
        "held at nominal (priors)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (variant, axes, model), recs in _groups(records).items():
        held = sorted({g for r in recs for g in r.get("term_priors_held", [])})
        cells = [variant, axes, model, str(len(recs))]
        cells += [_cell([r.get(k) for r in recs], f) for k, _, f in RECOVERY]
        cells.append(", ".join(held) or ("–" if ":" in model else "(no terms)"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _floors_cell(recs) -> str:
    h = np.array([x for x in (r.get("heldout_rms_um") for r in recs)
                  if x is not None and math.isfinite(x)])
    if not len(h):
        return "–"
    floor = mean_ci([r.get("floor_um") for r in recs])[0]
    lsq = mean_ci([r.get("floor_lsq_um", r.get("floor_um")) for r in recs])[0]
    return f"{np.sqrt(np.mean(h**2)):.2f} / {floor:.2f} / {lsq:.2f}"


def floors_table(records) -> str:
    """Spec × scenario: held-out RMS / floor of the estimator / plain-LSQ floor [µm]."""
    by = defaultdict(list)
    for r in records:
        col = (r.get("variant") or "-", axes_label(r.get("axes", {})))
        by[(r["model"], col)].append(r)
    columns = sorted({col for _, col in by}, key=lambda c: (natural_key(c[0]), c[1]))
    models = sorted({m for m, _ in by}, key=lambda m: (m.split(":")[0], m))
    names = [v if g == "-" else f"{v} ({g})" for v, g in columns]
    lines = ["| model | " + " | ".join(names) + " |", "|" + "---|" * (len(names) + 1)]
    for m in models:
        cells = [_floors_cell(by[(m, c)]) if (m, c) in by else "" for c in columns]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def mass_table(records) -> str | None:
    """Held-out RMS with the nominal masses scaled, per (variant, grid, model); None if the
    suite did not ask for it (``score.mass_sensitivity``)."""
    rows = [(k, recs) for k, recs in _groups(records).items()
            if any(r.get("mass_sensitivity_heldout_um") for r in recs)]
    if not rows:
        return None
    cols = sorted({c for _, recs in rows for r in recs
                   for c in r.get("mass_sensitivity_heldout_um") or {}},
                  key=lambda c: (c.startswith("all"), c))
    head = ["variant", "grid", "model", "n", "correct masses"] + [
        c.replace("x", " × ") for c in cols]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (variant, axes, model), recs in rows:
        cells = [variant, axes, model, str(len(recs)),
                 _cell([r.get("heldout_rms_um") for r in recs], "{:.2f}")]
        cells += [_cell([(r.get("mass_sensitivity_heldout_um") or {}).get(c) for r in recs],
                        "{:.2f}") for c in cols]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: effects smaller than this (µm, arcsec) are not plotted: nothing to recover
PLOT_MIN_EFFECT = 0.05


def _share_left(recs, true_key: str, left_key: str) -> float:
    """Mean over seeds of left / true; NaN where the truth has (almost) no such effect."""
    pairs = [(r.get(left_key), r.get(true_key)) for r in recs]
    pairs = [(a, b) for a, b in pairs if a is not None and b and b > PLOT_MIN_EFFECT]
    return float(np.mean([a / b for a, b in pairs])) if pairs else math.nan


def recovery_plot(records, out: Path) -> list[tuple[str, str]]:
    """Share of the true deflection and encoder error each model leaves, per variant
    (1 = nothing recovered), log scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    models = sorted({r["model"] for r in records}, key=lambda m: (m.split(":")[0], m))
    variants = sorted({r.get("variant") or "-" for r in records}, key=natural_key)
    panels = (("deflection_field_um", "deflection_error_um", "deflection"),
              ("encoder_curve_arcsec", "encoder_error_arcsec", "encoder reading error"))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    x = np.arange(len(models))
    styles = series_style(len(variants))
    for ax, (true_key, left_key, label) in zip(axes, panels, strict=True):
        for i, (v, style) in enumerate(zip(variants, styles, strict=True)):
            share = [_share_left([r for r in records if r["model"] == m
                                  and (r.get("variant") or "-") == v], true_key, left_key)
                     for m in models]
            if np.isfinite(share).any():
                ax.plot(x + 0.08 * (i - len(variants) / 2), share, ls="none", label=v, ms=5,
                        **style)
        ax.axhline(1.0, color="grey", lw=0.8, ls="--")
        ax.set(yscale="log", title=f"{label}: share left after calibration")
        ax.set_xticks(x, models, rotation=60, ha="right", fontsize=7)
        ax.legend(fontsize=7, title="variant", title_fontsize=7)
    axes[0].set_ylabel("left / true (RMS, mean over seeds; 1 = nothing recovered)")
    save_png(fig, out / "terms.png")
    plt.close(fig)
    return [("What each term recovers", "terms.png")]


def terms_sections(records, out: Path) -> list[str]:
    """Markdown lines of the error-term sections (empty when no model has terms)."""
    if not has_terms(records):
        return []
    lines = ["## Error terms: what each term recovers", "", RECOVERY_INTRO, "",
             recovery_table(records), ""]
    for title, name in recovery_plot(records, out):
        lines += [f"![{title}]({name})", ""]
    lines += ["## Floors by model spec and scenario", "", FLOORS_INTRO, "",
              floors_table(records), ""]
    mass = mass_table(records)
    if mass:
        lines += ["## Sensitivity to the mass model", "", MASS_INTRO, "", mass, ""]
    return lines
