"""The main job (``make run`` / ``armcal demo``): the smoke suite and its report.

Simulates the built-in ``multi-sphere`` scenario (rigid and compliant, two seeds) with the
MuJoCo arm, calibrates RPY and DH by Levenberg-Marquardt, scores every case against the known
truth (held-out volumetric error, ISO 10360-12-style tests) and writes ``OUT/smoke/report.md``.
Running it again resumes: finished cases are kept.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .report import summary_table, write_report
from .runner import read_results, run_suite
from .suite import load_suite


def run_demo(out: str, workers: int = 2) -> int:
    suite = load_suite("smoke")
    d = Path(out) / "smoke"
    print(f"armcal demo: suite '{suite.name}' ({len(suite.cases)} cases) -> {d}",
          file=sys.stderr)
    s = run_suite(suite, d, workers=workers, resume=d.exists())
    report = write_report(d)
    ok = [r for r in read_results(d / "results.jsonl") if r.get("status") == "ok"]
    print(summary_table(ok))
    print(f"\n{s['cases']} cases ({s['skipped']} already done), {s['failed_total']} failed; "
          f"report: {report}")
    return 0 if s["failed_total"] == 0 else 1
