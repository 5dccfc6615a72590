"""The paper's claims (docs/paper.md §5) measured on our runs: the ``verdicts.json`` entries.

Each entry is the contract's ``{"claim", "paper", "ours": {"value", "ci95", "n"}, "verdict"}``
plus what makes it checkable: ``id``, ``kind``, ``null``, ``scale``, ``side`` (the inputs
of :func:`rules.decide`), ``unit``, ``reading`` (which reading of the paper was run),
``source`` (where the paper says it), ``rule`` (why the verdict, in words generated from the
numbers), ``seeds_per_dataset`` and ``details`` (supporting estimates, same form as ``ours``).
All statistics: :mod:`armcal.evaluation.paper.stats`; claims whose runs are not in the plan
are skipped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import stats
from .collect import Runs
from .numbers import (
    ORDER_OF_MAGNITUDE,
    PAPER_ACCURACY_GAIN_UM,
    PAPER_SPEEDUP,
    PAPER_TABLE2,
    PAPER_TABLE4,
    TARGET_UM,
)
from .plan import BOX3, PAPER, PM_MIN_VALUES, pm_min_reading
from .rules import decide, explain

READING_TEXT = {
    PAPER: "the paper's formula as calib/solvers/ga.py reads it (its defaults; search box "
           "+-0.2 deg / +-0.2 mm)",
    BOX3: "the defaults with a search box of the paper's scale, +-3 deg / +-3 mm",
    **{pm_min_reading(v): f"the defaults with Pm floored at {v:g} (pm_min; not the paper's "
                          "formula)" for v in PM_MIN_VALUES},
}
METHOD_NAMES = {"lm": "least squares", "ga": "the general GA", "nga": "the normalized GA"}
TITLES = {"lm": "Least squares", "ga": "The general GA", "nga": "The normalized GA"}


@dataclass(frozen=True)
class Claim:
    """One claim as :func:`rules.decide` needs it (see :mod:`rules`)."""

    id: str
    text: str
    kind: str
    paper: float
    null: float
    scale: str
    unit: str
    source: str
    side: int = 1
    reading: str = PAPER


def entry(c: Claim, est: stats.Estimate, seeds: int, details: dict | None = None,
          runs: Runs | None = None, keys: tuple = ()) -> dict:
    """The verdicts.json entry of claim ``c`` measured as ``est``; ``keys``: the run keys it
    compares, whose fits that did not converge it names (``unconverged``)."""
    args = (c.kind, c.paper, c.null, est.lo, est.hi, c.scale, c.side)
    out = {"id": c.id, "claim": c.text, "paper": c.paper, "ours": est.as_dict(),
           "verdict": decide(*args), "kind": c.kind, "null": c.null, "scale": c.scale,
           "side": c.side, "unit": c.unit, "reading": c.reading,
           "reading_text": READING_TEXT[c.reading], "source": c.source,
           "rule": explain(*args), "seeds_per_dataset": seeds,
           "details": {k: v.as_dict() for k, v in (details or {}).items()}}
    note = unconverged(runs, keys) if runs is not None else ""
    if note:
        out["unconverged"] = note
    return out


def unconverged(runs: Runs, keys) -> str:
    """'Not converged: DH/least squares 12 of 12 runs (iteration_cap); ...' for the keys
    with fits that did not converge (``fit_status``), '' when every fit converged."""
    parts = []
    for key in keys:
        recs = runs.records(key) if runs.has(key) else []
        bad = [r for r in recs if not r.get("converged", True)]
        if bad:
            why = sorted({r.get("fit_status", r["status"]) for r in bad})
            model, method = key.split("@")[0].split("/")
            parts.append(f"{model.upper()}/{METHOD_NAMES.get(method, method)} {len(bad)} of "
                         f"{len(recs)} runs ({', '.join(why)})")
    return ("Not converged: " + "; ".join(parts) + ".") if parts else ""


def _key(model: str, method: str, reading: str = PAPER) -> str:
    return f"{model}/{method}" + ("" if reading == PAPER else f"@{reading}")


def generations(runs: Runs, key: str) -> np.ndarray:
    """(n, s) generations to f <= target; inf where the run stopped at the cap."""
    return runs.matrix(key, "generations_to_target", missing=np.inf)


QUANTILE_NAMES = {0.5: ("median", ""), 0.25: ("first quartile", "_q25")}


def speedup(runs: Runs, boot: stats.Intervals, ga: str, nga: str, reading: str,
            q: float = 0.5) -> dict:
    """The speed-up claim read at the q-quantile of generations to the target (q = 0.5:
    medians; q = 0.25: the generation by which a quarter of the runs reached it, which the
    cap censors far less often)."""
    g_ga, g_nga = generations(runs, ga), generations(runs, nga)
    name, suffix = QUANTILE_NAMES[q]
    at = "" if q == 0.5 else (", read at the first quartile of generations (by which a "
                              "quarter of the runs reached it)")
    c = Claim(f"nga_speedup{suffix}@{reading}", f"The normalized GA needs {PAPER_SPEEDUP:g}x "
              f"fewer generations than the general GA to reach f <= {TARGET_UM:g} um "
              f"(RPY){at}", "numeric", PAPER_SPEEDUP, 1.0, "log", "x",
              "docs/paper.md §5; Table 2: 768 vs 328 generations", reading=reading)

    details = {f"{name.replace(' ', '_')}_generations_ga": boot.quantile(g_ga, q),
               f"{name.replace(' ', '_')}_generations_nga": boot.quantile(g_nga, q),
               "hit_rate_ga": boot.share(np.isfinite(g_ga)),
               "hit_rate_nga": boot.share(np.isfinite(g_nga))}
    est = boot.quantile_ratio(g_ga, g_nga, q)
    out = entry(c, est, runs.s, details, runs, (ga, nga))
    out["cap"] = max(runs.first(ga)["cap"], runs.first(nga)["cap"])
    return out


def accuracy_gain(runs: Runs, boot: stats.Intervals, ga: str, nga: str, reading: str) -> dict:
    f_ga, f_nga = runs.matrix(ga, "rms_um"), runs.matrix(nga, "rms_um")
    c = Claim(f"nga_accuracy_gain@{reading}", f"The normalized GA ends "
              f"{PAPER_ACCURACY_GAIN_UM:g} um more accurate than the general GA (final f, "
              "RPY)", "numeric", PAPER_ACCURACY_GAIN_UM, 0.0, "linear", "um",
              "docs/paper.md §5; Table 4: 8.3 vs 5.2 um", reading=reading)
    details = {"f_ga_um": boot.mean(f_ga), "f_nga_um": boot.mean(f_nga)}
    return entry(c, boot.difference(f_ga, f_nga), runs.s, details, runs, (ga, nga))


def start_error(runs: Runs, boot: stats.Intervals, method: str, reading: str) -> dict:
    paper = PAPER_TABLE2[method][1]  # Table 2's first row (mm in the paper)
    c = Claim(f"start_f_{method}@{reading}", f"{TITLES[method]} starts "
              f"(generation 1, best of the random population) at f = {paper:g} um (RPY)",
              "numeric", paper, 0.0, "linear", "um", "Table 2, iteration 1", reading=reading)
    est = boot.mean(runs.matrix(_key("rpy", method, reading), "start_um"))
    return entry(c, est, runs.s)


def lsq_stall(runs: Runs, boot: stats.Intervals) -> dict:
    paper = PAPER_TABLE4["lm"][1]
    c = Claim("lsq_stall", f"Least squares stalls at f = {paper:g} um (RPY)", "numeric",
              paper, 0.0, "linear", "um", "docs/paper.md §4-5; Tables 2 and 4")
    details = {"iterations": boot.mean(runs.matrix("rpy/lm", "iterations"))}
    return entry(c, boot.mean(runs.matrix("rpy/lm", "rms_um")), runs.s, details, runs,
                 ("rpy/lm",))


def lsq_worse(runs: Runs, boot: stats.Intervals, model: str, other: str) -> dict:
    col = 0 if model == "dh" else 1
    paper = PAPER_TABLE4["lm"][col] - PAPER_TABLE4[other][col]
    c = Claim(f"lsq_worse_than_{other}_{model}", f"Least squares ends worse than "
              f"{METHOD_NAMES[other]} ({model.upper()}; f of least squares minus f of the GA "
              "> 0)", "directional", paper, 0.0, "linear", "um", "Table 4")
    f_lm, f_o = runs.matrix(f"{model}/lm", "rms_um"), runs.matrix(f"{model}/{other}", "rms_um")
    return entry(c, boot.difference(f_lm, f_o), runs.s, None, runs,
                 (f"{model}/lm", f"{model}/{other}"))


def rpy_beats_dh(runs: Runs, boot: stats.Intervals, method: str, field: str) -> dict:
    dh, rpy, _ = PAPER_TABLE4[method]
    where = "on the fitted sphere (f)" if field == "rms_um" else (
        "over the workspace (held-out configurations; the paper has no such figure, its f "
        "ratio is shown)")
    c = Claim(f"rpy_beats_dh_{method}_{'sphere' if field == 'rms_um' else 'workspace'}",
              f"RPY corrects better than DH with {METHOD_NAMES[method]} {where}: DH/RPY > 1",
              "directional", dh / rpy, 1.0, "log", "x", "docs/paper.md §5; Table 4")
    est = boot.ratio(runs.matrix(f"dh/{method}", field), runs.matrix(f"rpy/{method}", field))
    return entry(c, est, runs.s, None, runs, (f"dh/{method}", f"rpy/{method}"))


def order_of_magnitude(runs: Runs, boot: stats.Intervals, method: str, where: str) -> dict:
    field = "rms_um" if where == "sphere" else "workspace_um"
    text = "on the fitted sphere (f)" if where == "sphere" else (
        "over the workspace (held-out configurations, true probe centres)")
    c = Claim(f"order_of_magnitude_{method}_{where}", f"Compensation by "
              f"{METHOD_NAMES[method]} improves accuracy by an order of magnitude {text}: "
              f"nominal/calibrated > {ORDER_OF_MAGNITUDE:g} (RPY)", "directional",
              ORDER_OF_MAGNITUDE, ORDER_OF_MAGNITUDE, "log", "x", "docs/paper.md §5")
    est = boot.ratio(runs.nominal("rpy", field), runs.matrix(f"rpy/{method}", field))
    return entry(c, est, runs.s, None, runs, (f"rpy/{method}",))


def verdicts(runs: Runs, boot: stats.Intervals) -> list[dict]:
    """Every claim of docs/paper.md §5 on the paper's reading, then the NGA study's readings
    of the speed-up (pm_min) and of Table 2 (the paper-scale box)."""
    out = [speedup(runs, boot, "rpy/ga", "rpy/nga", PAPER),
           speedup(runs, boot, "rpy/ga", "rpy/nga", PAPER, 0.25),
           accuracy_gain(runs, boot, "rpy/ga", "rpy/nga", PAPER), lsq_stall(runs, boot)]
    out += [lsq_worse(runs, boot, m, k) for m in ("rpy", "dh") for k in ("ga", "nga")]
    out += [rpy_beats_dh(runs, boot, k, f) for k in ("lm", "ga", "nga")
            for f in ("rms_um", "workspace_um")]
    out += [order_of_magnitude(runs, boot, k, w) for k in ("ga", "nga")
            for w in ("sphere", "workspace")]
    out += [start_error(runs, boot, k, PAPER) for k in ("ga", "nga")]
    for v in PM_MIN_VALUES:
        key = _key("rpy", "nga", pm_min_reading(v))
        if runs.has(key):
            out += [speedup(runs, boot, "rpy/ga", key, pm_min_reading(v), q)
                    for q in (0.5, 0.25)]
    if runs.has(_key("rpy", "nga", BOX3)):
        ga, nga = _key("rpy", "ga", BOX3), _key("rpy", "nga", BOX3)
        out += [speedup(runs, boot, ga, nga, BOX3), accuracy_gain(runs, boot, ga, nga, BOX3)]
        out += [start_error(runs, boot, k, BOX3) for k in ("ga", "nga")]
    return out
