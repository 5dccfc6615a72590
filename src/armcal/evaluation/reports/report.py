"""`armcal report DIR`: Markdown summary with PNG plots of a suite's results.jsonl."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import atomic_write_text
from armcal.evaluation.reports.arms import arms_sections
from armcal.evaluation.reports.headline import headline
from armcal.evaluation.reports.html import markdown_to_html
from armcal.evaluation.reports.plots import heldout_plots
from armcal.evaluation.reports.stats import mean_ci, pooled_ratio
from armcal.evaluation.reports.tables import axes_label, group, mean_sd_cell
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


def summary_table(records) -> str:
    rows = summary_rows(records)
    groups = group(records, ["variant", "axes", "model", "method"])
    present = [t for t in TABLE if any(math.isfinite(r[t[0]][0]) for r in rows)]
    head = ["variant", "grid", "model", "method", "n"] + [h for _, h, _ in present]
    head.append("weakly determined (share of param. floor)")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r, (_, recs) in zip(rows, groups.items(), strict=True):
        cells = [r["variant"], r["axes"], r["model"], r["method"], str(r["n"])]
        cells += [mean_sd_cell(r[k][0], r[k][1], f) for k, _, f in present]
        cells.append(", ".join(f"⚠ {n} {100 * v:.0f} %" for n, v in _weak(recs)) or "–")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def yardstick_table(records) -> str:
    """Held-out error against the floor, pooled over seeds, per configuration."""
    head = ["variant", "grid", "model", "method", "n", "held-out RMS over seeds [µm]",
            "mean floor [µm] (parameters, reading)", "held-out / floor [95 % CI]"]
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
        ci = f" [{lo:.2f}, {hi:.2f}]" if math.isfinite(lo) else ""
        lines.append("| " + " | ".join([
            r0.get("variant") or "-", axes_label(r0.get("axes", {})), r0["model"],
            r0["method"], str(n), f"{np.sqrt(np.mean(np.square(h))):.2f}",
            f"{np.mean(f):.2f} ({mean_ci(fp)[0]:.2f}, {mean_ci(fr)[0]:.2f})", f"{ratio:.2f}{ci}"])
            + " |")
    return "\n".join(lines)


def weak_warnings(records) -> list[str]:
    """One line per configuration whose parameter floor is mostly a weak direction."""
    out = []
    for _, recs in group(records, ["variant", "axes", "model", "method"]).items():
        r0 = recs[0]
        for name, share in _weak(recs):
            param = mean_ci([r.get("floor_param_um") for r in recs])[0]
            held = mean_ci([r.get("heldout_rms_um") for r in recs])[0]
            out.append(
                f"- ⚠ {r0['model']} / {r0['method']} ({r0.get('variant') or '-'}, "
                f"{axes_label(r0.get('axes', {}))}): {100 * share:.0f} % of its predicted "
                f"parameter floor ({param:.2f} µm) is the uncertainty of the {name}: these "
                f"data determine the {name} poorly (a calibrated length, e.g. a ball bar, "
                "fixes it), and systematic errors are amplified along it. Its held-out "
                f"error ({held:.2f} µm) reflects the data's identifiability, not the method.")
    return out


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


INTRO = (
    "Held-out error: RMS 3D probe error at random workspace configurations of the true arm, "
    "each measured under the probing force with real readings (read noise, quantisation, "
    "the encoders' systematic errors), after the best rigid alignment (the base frame is "
    "not observable from artifacts at unknown places). Floor: the predicted held-out error "
    "of the estimator used from the readings' random errors alone, the root sum of squares "
    "of a parameter term (the fit's noise) and a reading term (the held-out readings' own "
    "noise); defined in docs/calibration.md, 'The floor'. Systematic errors (encoder "
    "harmonics, compliance, geometry the model lacks) are not in the floor: representing "
    "them is the model's job. Values are mean ± sd over seeds.")
YARDSTICK = (
    "Held-out / floor ≈ 1 means nothing but the readings' noise is left; above 1 it measures "
    "what the model or the method misses. Pooled over seeds: RMS of the held-out errors / "
    "mean floor, 95 % percentile-bootstrap interval over seeds (a single run scatters "
    "around its floor).")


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
              f"{len(failed)} failed.", "", *provenance_lines(manifest, records), "",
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
    return lines + terms_sections(ok, d) + arms_sections(ok, manifest)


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
    if failed:
        lines += ["## Failed cases", "", "| case | error |", "|---|---|"]
        lines += [f"| {r['case_id']} | {str(r.get('error', '')).replace('|', '/')} |"
                  for r in failed]
        lines.append("")
    path = d / "report.md"
    text = "\n".join(lines)
    progress("writing report.md and report.html")
    atomic_write_text(d / "report.html",
                      markdown_to_html(text, f"Suite report: {manifest.get('suite', d.name)}"))
    atomic_write_text(path, text)
    return path
