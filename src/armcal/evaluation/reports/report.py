"""`armcal report DIR`: Markdown summary with PNG plots of a suite's results.jsonl."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import atomic_write_text
from armcal.evaluation.reports.adequacy import adequacy_sections
from armcal.evaluation.reports.arms import arms_sections
from armcal.evaluation.reports.headline import headline
from armcal.evaluation.reports.html import markdown_to_html
from armcal.evaluation.reports.plots import heldout_plots
from armcal.evaluation.reports.stats import (
    MIN_SEEDS_FOR_INTERVAL,
    mean_ci,
    pooled_ratio,
    ratio_coverage,
)
from armcal.evaluation.reports.tables import (
    axes_label,
    group,
    mean_sd_cell,
    unconverged_label,
)
from armcal.evaluation.reports.terms import terms_sections
from armcal.evaluation.runs.provenance import provenance_lines
from armcal.evaluation.runs.readback import read_run

#: metrics shown in the summary table: (key, header, format)
TABLE = (
    ("heldout_rms_um", "held-out RMS [µm]", "{:.2f}"),
    ("heldout_max_um", "held-out max [µm]", "{:.2f}"),
    ("uncalibrated_rms_um", "uncalibrated [µm]", "{:.1f}"),
    ("train_rms_um", "f (train) [µm]", "{:.2f}"),
    ("floor_um", "floor [µm]", "{:.2f}"),
    ("floor_param_um", "floor: parameters [µm]", "{:.2f}"),
    ("floor_reading_um", "floor: reading [µm]", "{:.2f}"),
    ("floor_ratio", "held-out / floor", "{:.2f}"),
    ("param_error_id", "param. error, identifiable [mrad, mm]", "{:.4f}"),
    ("iso_psize_um", "PSize [µm]", "{:+.2f}"),
    ("iso_pform_um", "PForm [µm]", "{:.2f}"),
    ("iso_ldia_um", "LDia [µm]", "{:.2f}"),
    ("iso_euni_um", "EUni [µm]", "{:.2f}"),
    ("iso_spat_2sigma_um", "SPAT 2σ [µm]", "{:.2f}"),
    ("iso_spat_max_um", "SPAT δmax [µm]", "{:.2f}"),
    ("iterations", "iterations", "{:.0f}"),
    ("calib_seconds", "calib [s]", "{:.3f}"),
)
#: weak-direction groups (armcal.calib.analysis.floor.WEAK_DIRECTIONS) as the report names them
WEAK = {"scale": "column scale", "tilt": "column tilt"}
#: a weak direction is flagged when it carries at least this share of the parameter floor
WEAK_SHARE = 0.5
def unconverged(recs) -> str:
    """'k/n not converged (iteration_cap)' for records whose fit did not converge (result
    field ``converged``, docs/calibration.md 'Why a fit stopped'); '' when all did."""
    bad = [r for r in recs if r.get("converged") is False]
    if not bad:
        return ""
    why = ", ".join(sorted({str(r.get("fit_status")) for r in bad}))
    return f"{len(bad)}/{len(recs)} not converged ({why})"


def convergence_line(records) -> str:
    """The ok cases whose fit did not converge, per model/method ('' when none)."""
    parts = []
    for (model, method), recs in sorted(group(records, ["model", "method"]).items()):
        note = unconverged(recs)
        if note:
            parts.append(f"{json.loads(model)}/{json.loads(method)} {note}")
    if not parts:
        return ""
    n = sum(r.get("converged") is False for r in records)
    return (f" ⚠ {n} of the {len(records)} ok cases did not converge — "
            + "; ".join(parts) + ": their figures are those of unfinished fits.")


def summary_rows(records) -> list[dict]:
    rows = []
    for _, recs in group(records, ["variant", "axes", "model", "method"]).items():
        r0 = recs[0]
        row = {"variant": r0.get("variant") or "-", "axes": axes_label(r0.get("axes", {})),
               "model": r0["model"], "method": r0["method"], "n": len(recs)}
        for key, _, _ in TABLE:
            row[key] = mean_ci([r.get(key) for r in recs])
        rows.append(row)
    return rows


def _weak(recs) -> list[tuple[str, float]]:
    """[(direction name, mean share of the parameter floor)] at or above WEAK_SHARE."""
    out = []
    for key, name in WEAK.items():
        mean = mean_ci([r.get(f"floor_share_{key}") for r in recs])[0]
        if math.isfinite(mean) and mean >= WEAK_SHARE:
            out.append((name, mean))
    return out


#: the summary's metric columns (the rest of TABLE is in the report's last section)
SUMMARY_KEYS = ("heldout_rms_um", "floor_um", "floor_ratio", "uncalibrated_rms_um")
#: the last section's two tables: the fit and floor in detail, the ISO figures
DETAIL_TABLES = (
    ("Fit and floor", ("heldout_max_um", "train_rms_um", "floor_param_um", "floor_reading_um",
                       "param_error_id", "iterations", "calib_seconds")),
    ("ISO 10360-12-style tests", ("iso_psize_um", "iso_pform_um", "iso_ldia_um",
                                  "iso_euni_um", "iso_spat_2sigma_um", "iso_spat_max_um")),
)
_KEYED = ("variant", "axes", "model", "method")


def _metric_table(records, keys, weak: bool, rows: list[dict] | None = None) -> str:
    """One row per configuration: its keys, n, converged, then mean ± sd over seeds of each
    metric in ``keys`` that any row has (and the weak directions when ``weak``); ``rows``:
    :func:`summary_rows` of ``records`` when already computed."""
    rows = summary_rows(records) if rows is None else rows
    groups = group(records, list(_KEYED))
    present = [t for t in TABLE if t[0] in keys and any(math.isfinite(r[t[0]][0]) for r in rows)]
    head = ["variant", "grid", "model", "method", "n", "converged", *[h for _, h, _ in present]]
    head += ["weakly determined (share of param. floor)"] if weak else []
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r, (_, recs) in zip(rows, groups.items(), strict=True):
        note = unconverged(recs)
        cells = [r["variant"], r["axes"], r["model"], r["method"], str(r["n"]),
                 f"⚠ {note}" if note else "yes"]
        cells += [mean_sd_cell(r[k][0], r[k][1], f) for k, _, f in present]
        if weak:
            cells.append(", ".join(f"⚠ {n} {100 * v:.0f} %" for n, v in _weak(recs)) or "–")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary_table(records) -> str:
    """The summary: per configuration the held-out error, its floor, their ratio and the
    uncalibrated error (mean ± sd over seeds); every other figure is in :func:`detail_lines`
    and summary.csv."""
    return _metric_table(records, SUMMARY_KEYS, weak=True)


def detail_lines(records) -> list[str]:
    """The report's last section: every other figure of TABLE, in two tables."""
    lines = ["## All figures per configuration", "",
             "Mean ± sd over seeds; every figure of every configuration is also in "
             "`summary.csv` (means and sds), and of every case in `results.jsonl`.", ""]
    rows = summary_rows(records)
    for title, keys in DETAIL_TABLES:
        if any(math.isfinite(r[k][0]) for r in rows for k in keys):
            lines += [f"### {title}", "", _metric_table(records, keys, False, rows), ""]
    return lines


def summary_csv(records) -> str:
    """Every TABLE metric per configuration: keys, n, converged share, mean and sd."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["variant", "grid", "model", "method", "n", "converged_share",
                *[f"{k}_{m}" for k, _, _ in TABLE for m in ("mean", "sd")]])
    rows = summary_rows(records)
    for r, (_, recs) in zip(rows, group(records, list(_KEYED)).items(), strict=True):
        conv = sum(x.get("converged") is not False for x in recs) / len(recs)
        w.writerow([r["variant"], r["axes"], r["model"], r["method"], r["n"], f"{conv:.4g}",
                    *[f"{v:.10g}" if math.isfinite(v) else "" for k, _, _ in TABLE
                      for v in r[k][:2]]])
    return buf.getvalue()


def yardstick_table(records) -> str:
    """Held-out error against the floor, pooled over seeds, per configuration."""
    head = ["variant", "grid", "model", "method", "n", "held-out RMS over seeds [µm]",
            "mean floor [µm] (parameters, bias, reading, force)", "held-out / floor [95 % CI]",
            "seeds above their predicted 95 %"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, recs in group(records, ["variant", "axes", "model", "method"]).items():
        ratio, lo, hi, n = pooled_ratio(recs)
        if not n:
            continue
        r0 = recs[0]
        h = [r["heldout_rms_um"] for r in recs if r.get("floor_um")]
        f = [r["floor_um"] for r in recs if r.get("floor_um")]
        fp = [r.get("floor_param_um") for r in recs if r.get("floor_um")]
        fr = [r.get("floor_reading_um") for r in recs if r.get("floor_um")]
        fb = [r.get("floor_bias_um") for r in recs if r.get("floor_um")]
        bias = "–" if all(b is None for b in fb) else f"{mean_ci(fb)[0]:.2f}"
        ff = [r.get("floor_force_um") for r in recs if r.get("floor_um")]
        force = "–" if all(v is None for v in ff) else f"{mean_ci(ff)[0]:.2f}"
        p95 = [(r["heldout_rms_um"], r["floor_p95_um"]) for r in recs
               if r.get("floor_p95_um") is not None]
        above = (f"{sum(x > y for x, y in p95)} of {len(p95)}" if p95 else "–")
        ci = (f" [{lo:.2f}, {hi:.2f}] (coverage {100 * ratio_coverage(n):.0f} % at n = {n})"
              if math.isfinite(lo) and n >= MIN_SEEDS_FOR_INTERVAL else "")
        note = unconverged(recs)
        lines.append("| " + " | ".join([
            r0.get("variant") or "-", axes_label(r0.get("axes", {})),
            r0["model"] + (f" ⚠ {note}" if note else ""), r0["method"], str(n),
            f"{np.sqrt(np.mean(np.square(h))):.2f}",
            f"{np.mean(f):.2f} ({mean_ci(fp)[0]:.2f}, {bias}, {mean_ci(fr)[0]:.2f}, {force})",
            f"{ratio:.2f}{ci}", above]) + " |")
    return "\n".join(lines)


def weak_warnings(records) -> list[str]:
    """One line per configuration whose parameter floor is mostly a weak direction; every
    clause is generated from quantities that support it (the data's calibrated lengths, the
    pooled held-out / floor and its interval, the best model on the same data)."""
    out = []
    by_data = group(records, ["variant", "axes"])
    for key, recs in group(records, ["variant", "axes", "model", "method"]).items():
        r0 = recs[0]
        for name, share in _weak(recs):
            param = mean_ci([r.get("floor_param_um") for r in recs])[0]
            held = mean_ci([r.get("heldout_rms_um") for r in recs])[0]
            line = (f"- ⚠ {r0['model']} / {r0['method']} ({r0.get('variant') or '-'}, "
                    f"{axes_label(r0.get('axes', {}))}): {100 * share:.0f} % of its predicted "
                    f"parameter floor ({param:.2f} µm) is the uncertainty of the {name}: these "
                    f"data determine the {name} poorly{_lengths_clause(recs, name)}, and "
                    "systematic errors are amplified along it.")
            same = by_data[key[:2]]
            out.append(line + _heldout_clause(recs, held, same))
    return out


def _lengths_clause(recs, name: str) -> str:
    """What the data's calibrated lengths (result field ``n_lengths``) say about the scale."""
    lengths = {r.get("n_lengths") for r in recs}
    if None in lengths:
        return ""
    if lengths == {0}:
        return (" (these data have no calibrated length; a ball bar or ball plate fixes the "
                "column scale)" if name == "column scale" else " (no calibrated length)")
    return f" even with the {min(lengths)} calibrated length(s) in these data"


def _heldout_clause(recs, held: float, same) -> str:
    """Whether the held-out error is what the floor predicts (identifiability) or above it
    (what the model does not represent), from the pooled ratio's interval."""
    ratio, lo, hi, n = pooled_ratio(recs)
    if not n or not math.isfinite(lo):
        return ""
    if lo > 1.0:
        best = min(((mean_ci([r.get("heldout_rms_um") for r in rs])[0], json.loads(m))
                    for (m,), rs in group(same, ["model"]).items()), default=None)
        other = (f"; {best[1]} reaches {best[0]:.2f} µm on the same data"
                 if best and best[1] != recs[0]["model"] else "")
        return (f" Its held-out error ({held:.2f} µm) is {ratio:.2f} [{lo:.2f}, {hi:.2f}] "
                f"× its floor (n = {n} seeds): most of it is error the model does not "
                f"represent, not the data's identifiability{other}.")
    return (f" Its held-out error ({held:.2f} µm, {ratio:.2f} [{lo:.2f}, {hi:.2f}] × its "
            f"floor, n = {n} seeds) is what these data allow this estimator: the "
            "identifiability, not the method.")


def iso_lines(records) -> list[str]:
    """Where the ISO tests were, computed from the records."""
    gaps = [r["iso_clearance_mm"] for r in records if r.get("iso_clearance_mm") is not None]
    if not gaps:
        return []
    skipped = sorted({s for r in records for s in r.get("iso_skipped", [])})
    arts = [r["iso_articulation_gap_deg"] for r in records
            if r.get("iso_articulation_gap_deg") is not None]
    lines = [f"ISO tests were placed per dataset away from its calibration artifacts and "
             f"probed in their own articulations (docs/suites.md, 'ISO verification layout'): "
             f"the closest test touch to a calibration artifact's probe-centre sphere was "
             f"{min(gaps):.1f} mm (rule: at least 50 mm)"
             + (f"; every test touch differs from every calibration touch by at least "
                f"{min(arts):.1f}° in some joint angle." if arts else ".")]
    if skipped:
        lines.append("Not evaluated: " + "; ".join(skipped) + ".")
    return lines


#: a series' label with its unconverged fits flagged (tables.unconverged_label)
_label = unconverged_label


INTRO = (
    "Held-out error: RMS 3D probe error at random workspace configurations of the true arm, "
    "each measured under the probing force with real readings (read noise, quantisation, "
    "the encoders' systematic errors), after the best rigid alignment (the base frame is "
    "not observable from artifacts at unknown places); a compliance model predicts each "
    "point with the force a user knows (the nominal trigger force along the stylus; "
    "`heldout_true_force_rms_um`: with the true force). Floor: the expected held-out RMS of "
    "the estimator used (docs/calibration.md, 'The floor'), the root sum of squares of a "
    "parameter term (the readings' noise through the fit), a bias term (models with term "
    "priors: what shrinking or holding a term group costs, averaged over the group sizes the "
    "data allow), a reading term (the held-out readings' own noise) and, for a compliance "
    "model, a force term (what predicting with the force a user knows costs under the "
    "stated probing protocol). "
    "Systematic errors the model cannot represent (encoder harmonics, compliance, geometry "
    "it lacks) are not in the floor: representing them is the model's job. Values are mean "
    "± sd over seeds; 'converged' says whether every fit stopped by its convergence rule "
    "(docs/calibration.md, 'Why a fit stopped').")
YARDSTICK = (
    "Held-out / floor ≈ 1: the calibration is as good as the readings' noise and its own "
    "priors allow; above 1 it measures what the model or the method misses. Below 1 "
    "happens: single runs scatter around their floor (the last column counts the seeds "
    "above their own predicted 95th percentile, `floor_p95_um`, taken at the largest term "
    "group sizes the data cannot exclude; at most about 1 in 20 is expected). Pooled over "
    "seeds: RMS of the "
    "held-out errors / mean floor, with its 95 % percentile-bootstrap interval over the n "
    "seeds and that interval's coverage at n, simulated with each seed's held-out RMS its "
    "floor x sqrt(chi2_3 / 3); below 20 seeds (coverage under 90 %) no interval is shown.")


def _noop(message: str) -> None:
    return None


def _head(manifest: dict, records, ok, failed, d: Path) -> list[str]:
    """Title, description, provenance, the headline and the case counts."""
    lines = [f"# Suite report: {manifest.get('suite', d.name)}", ""]
    if manifest.get("description"):
        lines += [manifest["description"], ""]
    sentences = headline(ok)
    if sentences:
        lines += ["## Headline", "", *[f"- {s}" for s in sentences], ""]
    lines += [f"{len(records)} of {len(manifest['cases'])} cases done: {len(ok)} ok, "
              f"{len(failed)} failed." + convergence_line(ok), "",
              *provenance_lines(manifest, records), "",
              INTRO, "", "## Summary", ""]
    lines.append(summary_table(ok) if ok else "(no successful case)")
    return lines + [""]


def _tables(ok, manifest, d: Path) -> list[str]:
    lines = ["## Held-out error against the floor", "", YARDSTICK, "", yardstick_table(ok), ""]
    warn = weak_warnings(ok)
    if warn:
        lines += ["## Results explained by identifiability", ""] + warn + [""]
    iso = iso_lines(ok)
    if iso:
        lines += ["## ISO tests", ""] + iso + [""]
    return (lines + terms_sections(ok, d) + adequacy_sections(ok)
            + arms_sections(ok, manifest))


def _figures(ok, d: Path, files, progress) -> list[str]:
    from armcal.evaluation.reports.budget import BUDGET_NOTE, budget_plots, budget_table
    from armcal.evaluation.reports.pictures import report_pictures

    lines = []
    budget = budget_plots(ok, d)  # variants named FAMILY-BUDGET (design suites)
    if budget:
        lines += ["## Against the touch budget", "", budget_table(ok), "", BUDGET_NOTE, ""]
    progress("plots of the held-out error")
    for title, name in heldout_plots(ok, d) + budget:
        lines += [f"## {title}", "", f"![{title}]({name})", ""]
    for title, name, caption in report_pictures(d, ok, files.checked, progress):
        lines += [f"## {title}", "", f"![{title}]({name})", "", caption, ""]
    return lines


def write_report(directory: str | Path, progress=_noop) -> Path:
    """Write ``DIR/report.md`` and ``DIR/report.html`` (and their pictures) from a run folder
    read back checked (``runs.readback.read_run``: lines bound to suite.json, files against
    checksums.jsonl). ``progress(message)`` is called before each step (the CLI prints it)."""
    d = Path(directory)
    progress("reading the results")
    manifest, records, files = read_run(d)
    if not records:
        raise ArmcalError(f"{d / 'results.jsonl'}: no results yet")
    ok = [r for r in records if r.get("status") == "ok"]
    failed = [r for r in records if r.get("status") != "ok"]
    progress("headline and tables")
    lines = _head(manifest, records, ok, failed, d)
    if ok:
        lines += _tables(ok, manifest, d)
        lines += _figures(ok, d, files, progress)
        lines += detail_lines(ok)
    if failed:
        lines += ["## Failed cases", "", "| case | error |", "|---|---|"]
        lines += [f"| {r['case_id']} | {str(r.get('error', '')).replace('|', '/')} |"
                  for r in failed]
        lines.append("")
    path = d / "report.md"
    text = "\n".join(lines)
    if ok:
        atomic_write_text(d / "summary.csv", summary_csv(ok))
    progress("writing report.md and report.html")
    atomic_write_text(d / "report.html",
                      markdown_to_html(text, f"Suite report: {manifest.get('suite', d.name)}"))
    atomic_write_text(path, text)
    return path
