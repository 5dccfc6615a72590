"""Run a plan over worker processes: datasets first, then every (dataset, GA seed) task.

Each dataset is made once (a worker task); as soon as it exists, its tasks are submitted --
one per GA seed (the per-seed runs) and one for the once-per-dataset runs -- so both cores
stay busy. Tasks are independent and seeded, so every number except the ``seconds`` fields
is identical whatever the number of workers. ``workers=1`` runs in this process.
"""

from __future__ import annotations

import os

from .plan import Plan
from .runs import data_task, task


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def run_plan(plan: Plan, source, workers: int | None = None, bar=None) -> dict:
    """Every run of ``plan`` on data from ``source`` (``dataset -> PaperData``).

    Returns {"records": [run record, ...] (sorted by dataset, seed, key), "info": {dataset:
    dataset info}, "data_seconds": {dataset: s}, "task_seconds": [s, ...], "workers": w}.
    """
    tasks = len(plan.datasets) * (1 + len(plan.ga_seeds))
    workers = max(1, min(workers or default_workers(), tasks))
    out = {"records": [], "info": {}, "data_seconds": {}, "task_seconds": [],
           "workers": workers}
    if workers == 1:
        for d in plan.datasets:
            _, data, s = data_task(source, d)
            out["data_seconds"][d] = s
            for g in (None, *plan.ga_seeds):
                _collect(out, task(data, d, g, plan), bar)
    else:
        _run_pool(plan, source, workers, out, bar)
    out["records"].sort(key=lambda r: (r["dataset"], r["seed"], r["key"]))
    return out


def _run_pool(plan: Plan, source, workers: int, out: dict, bar) -> None:
    from armcal.evaluation.runs.runner import LocalExecutor

    ex = LocalExecutor(workers)
    try:
        pending = {ex.submit(data_task, source, d) for d in plan.datasets}
        kinds = {f: "data" for f in pending}
        while pending:
            done, pending = ex.wait_first(pending)
            for f in done:
                if kinds.pop(f) == "data":
                    d, data, s = f.result()
                    out["data_seconds"][d] = s
                    for g in (None, *plan.ga_seeds):  # the once-task is the longest: first
                        nf = ex.submit(task, data, d, g, plan)
                        kinds[nf] = "runs"
                        pending.add(nf)
                else:
                    _collect(out, f.result(), bar)
    finally:
        ex.close(cancel=True)  # nothing is left after a complete run; after a failure: drop it


def _collect(out: dict, res: dict, bar) -> None:
    out["records"].extend(res["records"])
    out["task_seconds"].append(res["seconds"])
    if res["info"] is not None:
        out["info"][res["info"]["dataset"]] = res["info"]
    if bar is not None:
        bar.update(len(res["records"]))
