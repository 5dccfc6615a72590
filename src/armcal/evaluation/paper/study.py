"""Numbers beside the verdicts: the setup (start error, floor, caps) and the NGA study.

Everything here is an estimate with its interval (:mod:`stats`), written to ``results.json``
(``setup``, ``nga_study``) and read by the report; the speed-up under each reading is a
verdict entry (:mod:`claims`), not repeated here.
"""

from __future__ import annotations

import numpy as np

from . import stats
from .claims import generations as generations_of
from .collect import Runs
from .instrument import CLASSES
from .numbers import TARGET_UM
from .plan import BOX3, PM_MIN_VALUES, pm_min_reading

#: the paper's (model, method) pairs, whose stopping the report states
PAPER_KEYS = tuple(f"{m}/{k}" for m in ("rpy", "dh") for k in ("lm", "ga", "nga"))




def stopped(runs: Runs, key: str) -> dict:
    """How the runs of ``key`` stopped: {status: count}, the number of runs, the cap and
    every run's iterations."""
    recs = runs.records(key)
    statuses = {}
    for r in recs:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    return {"statuses": statuses, "runs": len(recs), "cap": recs[0]["cap"] if recs else None,
            "iterations": [r["iterations"] for r in recs]}


def setup(runs: Runs, boot: stats.Intervals) -> dict:
    """Our start error, the floor LM reaches, the stop's distance from it, and how every
    (model, method) of the paper stopped."""
    f_lm = runs.matrix("rpy/lm", "rms_um")
    out = {
        "nominal_f_um": boot.mean(runs.nominal("rpy", "rms_um")).as_dict(),
        "nominal_workspace_um": boot.mean(runs.nominal("rpy", "workspace_um")).as_dict(),
        "floor_um": boot.mean(f_lm).as_dict(),
        "stop_over_floor": boot.reciprocal(TARGET_UM, f_lm).as_dict(),
        "target_um": TARGET_UM,
        "stopped": {k: stopped(runs, k) for k in PAPER_KEYS if runs.has(k)},
        "f_um": {k: boot.mean(runs.matrix(k, "rms_um")).as_dict() for k in PAPER_KEYS
                 if runs.has(k)},
    }
    return out


def rates(runs: Runs, boot: stats.Intervals, key: str = "rpy/nga") -> dict | None:
    """The normalized GA's rates by class of parent (:mod:`instrument`), pooled over every
    slot of every generation of the runs: mean Pm and Pc, the share of mating-pool slots and
    the share of all mutation each class gets; and Pm averaged over all slots. None if the
    rates were not recorded."""
    if not runs.has(key) or any("rates" not in r for r in runs.records(key)):
        return None

    def m(kind, rate, c):
        return runs.matrix(key, ("rates", kind, rate, c))

    out = {"pm": {}, "pc": {}, "share": {}, "mutation_share": {}}
    slots = sum(m("count", "pm", c) for c in CLASSES)
    mutation = sum(m("sum", "pm", c) for c in CLASSES)
    for c in CLASSES:
        for r in ("pm", "pc"):
            out[r][c] = boot.ratio(m("sum", r, c), m("count", r, c)).as_dict()
        out["share"][c] = boot.ratio(m("count", "pm", c), slots).as_dict()
        out["mutation_share"][c] = boot.ratio(m("sum", "pm", c), mutation).as_dict()
    out["pm_mean"] = boot.ratio(mutation, slots).as_dict()
    return out


def box(runs: Runs, boot: stats.Intervals) -> dict | None:
    """f at generations 1, 300 and at the stop [um] of the paper-scale box runs, per GA."""
    out = {}
    for k in ("ga", "nga"):
        key = f"rpy/{k}@{BOX3}"
        if not runs.has(key):
            return None
        out[k] = {"start_um": boot.mean(runs.matrix(key, "start_um")).as_dict(),
                  "f300_um": boot.mean(runs.matrix(key, ("f_at_um", "300"))).as_dict(),
                  "final_um": boot.mean(runs.matrix(key, "rms_um")).as_dict()}
    return out


def pm_min_effect(runs: Runs, boot: stats.Intervals) -> dict:
    """pm_min -> the normalized GA with Pm floored at pm_min against the paper's formula:
    ``speedup`` (median generations, formula / floored) and ``hit_rate_gain`` (share of runs
    reaching the target, floored minus formula), each with its interval."""
    base = generations_of(runs, "rpy/nga")
    out = {}
    for v in PM_MIN_VALUES:
        key = f"rpy/nga@{pm_min_reading(v)}"
        if runs.has(key):
            g = generations_of(runs, key)
            out[f"{v:g}"] = {
                "speedup": boot.quantile_ratio(base, g, 0.5).as_dict(),
                "hit_rate_gain": boot.share_difference(np.isfinite(g),
                                                       np.isfinite(base)).as_dict()}
    return out


def nga_study(runs: Runs, boot: stats.Intervals) -> dict:
    return {"rates": rates(runs, boot), "pm_min_effect": pm_min_effect(runs, boot),
            "box": box(runs, boot)}
