"""The report's tables: the paper's Tables 2-4 beside ours, and what the paper lacks.

Cells are mean ± sd over every run of a (model, method) (datasets x GA seeds); generation
counts are medians with their interval (runs that stopped at the cap count as beyond it).
"""

from __future__ import annotations

import numpy as np

from armcal.calib import get_model
from armcal.models import nominal_parameters

from . import stats
from .claims import generations as generations_of
from .collect import Runs
from .fmt import generations, spread
from .numbers import LABELS, PAPER_TABLE2, PAPER_TABLE3_J1, PAPER_TABLE4


def _col(runs: Runs, key: str, field) -> list:
    return runs.matrix(key, field).ravel().tolist() if runs.has(key) else []


def final_cell(runs: Runs, key: str, boot: stats.Intervals, digits: str = "{:.2f}") -> str:
    """'f (iterations)': f mean ± sd; iterations: a GA's median generations to the target,
    LM's mean iterations; and how many runs stopped at the cap."""
    f = spread(_col(runs, key, "rms_um"), digits)
    rec = runs.records(key)
    cap, capped = rec[0]["cap"], sum(r["status"] == "max_iterations" for r in rec)
    if key.split("/")[1].split("@")[0] in ("ga", "nga"):
        med = boot.quantile(generations_of(runs, key), 0.5).as_dict()
        it = f"median {generations(med, cap)}"
    else:
        it = spread(_col(runs, key, "iterations"), "{:.0f}")
    return f"{f} ({it}; {capped}/{len(rec)} at the {cap} cap)"


def table2(runs: Runs, boot: stats.Intervals) -> list[str]:
    lines = ["| iteration | LSQ (ours) | LSQ (paper) | generation | general GA (ours) | "
             "general GA (paper) | normalized GA (ours) | normalized GA (paper) |",
             "|---|---|---|---|---|---|---|---|"]
    start = spread(runs.nominal("rpy", "rms_um").ravel())
    lines.append(f"| 0 (start: nominal) | {start} | — | | | | | |")
    for lk, gk in ((1, 1), (10, 10), (20, 20), (50, 300)):
        row = [str(lk), spread(_col(runs, "rpy/lm", ("f_at_um", str(lk))), "{:.2f}"),
               f"{PAPER_TABLE2['lm'][lk]:g}", str(gk)]
        for k in ("ga", "nga"):
            row += [spread(_col(runs, f"rpy/{k}", ("f_at_um", str(gk)))),
                    f"{PAPER_TABLE2[k][gk]:g}"]
        lines.append("| " + " | ".join(row) + " |")
    row = ["final"]
    for k in ("lm", "ga", "nga"):
        pf, pit = PAPER_TABLE2[k]["final"]
        row += [final_cell(runs, f"rpy/{k}", boot), f"{pf:g} ({pit})"]
        row += ["final"] if k == "lm" else []
    lines.append("| " + " | ".join(row) + " |")
    return lines


def table4(runs: Runs, boot: stats.Intervals) -> list[str]:
    lines = ["| algorithm | DH (ours) | DH (paper) | RPY (ours) | RPY (paper) | "
             "iterations (paper) |", "|---|---|---|---|---|---|"]
    for k in ("lm", "ga", "nga"):
        dh, rpy, it = PAPER_TABLE4[k]
        lines.append(f"| {LABELS[k]} | {final_cell(runs, f'dh/{k}', boot, '{:.1f}')} | {dh:g} "
                     f"| {final_cell(runs, f'rpy/{k}', boot)} | {rpy:g} | {it} |")
    return lines


def table3(runs: Runs) -> list[str]:
    d0 = runs.datasets[0]
    info = runs.info[d0]["ident_rpy"]
    model = get_model("rpy")
    first = {k: runs.first(f"rpy/{k}") for k in ("lm", "ga", "nga")}
    lines = [f"Dataset {d0}, GA seed {first['ga']['seed']}. Errors are estimate (or truth) "
             "minus nominal; angles in degrees, lengths in mm. *identifiable*: the share of "
             "the parameter's own direction inside the identifiable subspace of this data "
             "(Jacobian at the truth, docs/calibration.md rank rule): **yes** >= 0.99, **no** "
             "<= 0.01, otherwise **combination** (only some combination with other parameters "
             "is determined). A value in a **no**/**combination** row is not a recovery.", "",
             "| parameter | true error | LSQ (ours) | general GA (ours) | normalized GA (ours) "
             "| normalized GA (paper) | identifiable |", "|---|---|---|---|---|---|---|"]
    nominal = nominal_parameters("rpy")
    for i, (nm, par) in enumerate(zip(model.names, model.parameters, strict=True)):
        f = np.degrees if par.kind == "angle" else (lambda v: v * 1e3)
        est = [f(first[k]["params"][i] - nominal[i]) for k in ("lm", "ga", "nga")]
        rho = info["identifiability"][i]
        mark = "yes" if rho >= 0.99 else ("no" if rho <= 0.01 else "combination")
        paper = PAPER_TABLE3_J1.get(nm)
        lines.append(f"| {nm} | {f(info['true_error'][i]):+.4f} | "
                     + " | ".join(f"{e:+.4f}" for e in est)
                     + f" | {'—' if paper is None else f'{paper:+.3f}'} | {mark} ({rho:.2f}) |")
    return lines


def beyond(runs: Runs) -> list[str]:
    lines = ["| model | method | reading | runs | f fit (um) | f held-out touches (um) | "
             "workspace RMS (um) | identifiable error of the unknowns (um) | unidentified "
             "part (um) | iterations | seconds |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for key in runs.keys():
        model, rest = key.split("/")
        method, _, reading = rest.partition("@")
        known = model in ("rpy", "rpy+")
        cells = [model, LABELS.get(method, method), reading or "paper",
                 str(len(runs.records(key))), spread(_col(runs, key, "rms_um"), "{:.2f}"),
                 spread(_col(runs, key, "held_out_um"), "{:.2f}"),
                 spread(_col(runs, key, "workspace_um"), "{:.0f}"),
                 spread(_col(runs, key, "unknowns_error_id_um"), "{:.1f}") if known else "—",
                 spread(_col(runs, key, "unknowns_error_unid_um"), "{:.0f}") if known else "—",
                 spread(_col(runs, key, "iterations"), "{:.0f}"),
                 spread(_col(runs, key, "seconds"), "{:.2f}")]
        lines.append("| " + " | ".join(cells) + " |")
    nom = [runs.info[d]["nominal"]["rpy"] for d in runs.datasets]
    lines.append("| every model | (nominal, uncalibrated: the same arm) | | "
                 f"{len(nom)} | {spread([n['rms_um'] for n in nom])} | "
                 f"{spread([n['held_out_um'] for n in nom])} | "
                 f"{spread([n['workspace_um'] for n in nom], '{:.0f}')} | — | — | — | — |")
    return lines
