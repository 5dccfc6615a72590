"""``armcal reproduce-paper``: run the plan, decide the verdicts, write the four files.

``DIR/verdicts.json`` (the contract: docs/paper-repro.md §Verdicts), ``DIR/results.json``
(the plan, every run record without its history, the setup and NGA-study estimates, the
timing), ``DIR/report.md`` (rendered from what ``verdicts.json`` holds) and
``DIR/convergence.png``. Each is written atomically, after everything has been computed.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from armcal.calib.io.atomic import atomic_write_text
from armcal.calib.io.jsonfile import dumps

from . import claims, report, study, tables
from .collect import Runs
from .data import simulated_paper_data
from .execute import default_workers, run_plan
from .pictures import paper_pictures, picture_lines
from .plan import Plan, full_plan, quick_plan
from .plot import plot
from .rules import check_entries
from .stats import COVERAGE_SIMULATIONS, Intervals


def _bar(plan: Plan, progress: bool):
    if not progress:
        return None
    from tqdm import tqdm

    n = sum(len(plan.once_for(d)) + len(plan.ga_seeds) * len(plan.per_seed)
            for d in plan.datasets)
    return tqdm(total=n, file=sys.stderr, desc="reproduce-paper", unit="fit", leave=False)


def _meta(plan: Plan, res: dict, runs: Runs, seconds: float, load) -> dict:
    recs = res["records"]
    first = runs.info[plan.datasets[0]]
    return {"plan": plan.describe(), "quick": plan.quick, "seconds": seconds,
            "workers": res["workers"], "cores": default_workers(),
            "load_at_start": list(load), "n_runs": len(recs),
            "worker_seconds": sum(res["task_seconds"]) + sum(res["data_seconds"].values()),
            "ga_seconds": sum(r["seconds"] for r in recs if r["method"] in ("ga", "nga")),
            "data_seconds": res["data_seconds"], "coverage_simulations": COVERAGE_SIMULATIONS,
            "source": first["source"], "rpy_exact": first["rpy_exact"]}


def reproduce_paper(out_dir, quick: bool = False, progress: bool = True, data_source=None,
                    plan: Plan | None = None, workers: int | None = None) -> dict:
    """Run the reproduction (``plan``, default :func:`quick_plan` or :func:`full_plan`) on
    ``data_source`` (``dataset -> PaperData``, default the MuJoCo simulator) over
    ``workers`` processes (default: every core) and write the files into ``out_dir``.

    Returns {"report", "plot", "json", "verdicts_path": paths, "seconds": wall s,
    "verdicts": the entries of verdicts.json}.
    """
    started, load = time.perf_counter(), os.getloadavg()
    plan = plan or (quick_plan() if quick else full_plan())
    out = Path(out_dir)
    bar = _bar(plan, progress)
    res = run_plan(plan, data_source or simulated_paper_data, workers, bar)
    if bar is not None:
        bar.close()
    runs = Runs(res["records"], res["info"], plan.datasets, plan.ga_seeds, plan.seed)
    boot = Intervals(runs.n, runs.s)
    verdicts_text = dumps(claims.verdicts(runs, boot))
    verdicts = json.loads(verdicts_text)  # the report says what the file says
    check_entries(verdicts, str(out / "verdicts.json"))  # the contract, before anything is written
    setup, nga = study.setup(runs, boot), study.nga_study(runs, boot)
    tabs = {"table2": tables.table2(runs, boot), "table3": tables.table3(runs),
            "table4": tables.table4(runs, boot), "beyond": tables.beyond(runs)}
    meta = _meta(plan, res, runs, time.perf_counter() - started, load)
    out.mkdir(parents=True, exist_ok=True)
    first = plan.datasets[0]
    firsts = sorted((r for r in res["records"] if r["dataset"] == first),
                    key=lambda r: r["seed"])  # each run's first GA seed first
    pics = paper_pictures(firsts, (data_source or simulated_paper_data)(first), out)
    text = report.render(meta, runs, verdicts, setup, nga, tabs) + "\n" + "\n".join(
        picture_lines(pics))
    slim = [{k: v for k, v in r.items() if k != "history"} for r in res["records"]]
    results = {**meta, "setup": setup, "nga_study": nga, "datasets": res["info"],
               "runs": slim}
    plot(runs, out / "convergence.png")
    atomic_write_text(out / "results.json", dumps(results))
    atomic_write_text(out / "verdicts.json", verdicts_text)
    atomic_write_text(out / "report.md", text)
    return {"report": str(out / "report.md"), "plot": str(out / "convergence.png"),
            "json": str(out / "results.json"), "verdicts_path": str(out / "verdicts.json"),
            "seconds": meta["seconds"], "verdicts": verdicts}
