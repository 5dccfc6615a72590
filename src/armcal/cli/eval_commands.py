"""`armcal iso | suite run | report | demo | reproduce-paper`: the evaluation layer's commands."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import atomic_write_text
from armcal.calib.io.calibration import read_calibration
from armcal.calib.io.jsonfile import dumps
from armcal.cli.checks import check_output_folder, check_outputs

from .calib_commands import artifact_set, load_probes

#: exit status of a suite that ran, but with failed cases (2 is bad input, 1 a bug)
EXIT_CASES_FAILED = 3


def cmd_iso(args) -> int:
    """`armcal iso PROBES --calibration CAL.json (--artifacts F | --sphere-radius-mm R)`."""
    from armcal.evaluation.scoring.iso import evaluate

    from .arms import arm_for_calibration

    check_outputs({"PROBES": args.probes, "--calibration": args.calibration,
                   "--artifacts": args.artifacts, "--arm": args.arm}, {"--out": args.out})
    arm = arm_for_calibration(args, args.calibration)
    cal = read_calibration(args.calibration, arm)
    data = load_probes(args.probes, arm)
    arts = artifact_set(args, data)
    unknown = [lab for lab in data.label_names() if lab not in arts.labels]
    if unknown:
        raise ArmcalError(f"{args.probes}: label(s) {unknown} not described in {arts.source}")
    res = evaluate(cal.model, cal.params, data, arts)
    for sk in res["skipped"]:
        print(f"armcal iso: {args.probes}: label {sk['label']!r} not evaluated: {sk['why']}",
              file=sys.stderr)
    if args.out:
        atomic_write_text(args.out, dumps(res))
    if args.json:
        sys.stdout.write(json.dumps(res, indent=1) + "\n")
        return 0
    for lab, v in res["spheres"].items():
        print(f"sphere {lab}: {v['n']} points, PSize {v['psize_um']:+.2f} um, "
              f"PForm {v['pform_um']:.2f} um")
    for v in res["lengths"]:
        print(f"length {v['a']}-{v['b']} ({v['length_mm']:.3f} mm): error "
              f"{v['error_um']:+.2f} um")
    for lab, v in res["points"].items():
        print(f"single point {lab}: {v['n']} articulations, 2 sigma "
              f"{v['spat_2sigma_um']:.2f} um, max {v['spat_max_um']:.2f} um")
    for g, v in res["ldia"].items():
        print(f"LDia {g}: {v:.2f} um")
    return 0


def cmd_suite(args) -> int:
    """`armcal suite run SUITE --out DIR [--workers N] [--executor ...] [--resume]`."""
    from armcal.evaluation.runs.runner import run_suite
    from armcal.evaluation.runs.suite import load_suite

    if args.suite_command != "run":
        raise ArmcalError(f"suite: unknown sub-command {args.suite_command!r}")
    if args.retry_failed and not args.resume:
        raise ArmcalError("--retry-failed: needs --resume (a fresh run has no failed cases)")
    check_output_folder("--out", args.out)
    suite = load_suite(args.suite, max_cases=args.max_cases)
    s = run_suite(suite, args.out, args.workers, args.executor, args.scheduler, args.resume,
                  dashboard=args.dashboard, retry_failed=args.retry_failed)
    print(f"armcal suite: {suite.name}: {s['cases']} cases, ran {s['ran']}, "
          f"skipped {s['skipped']} (already done); failed: {s['failed_total']}; "
          f"not converged: {_unconverged(Path(args.out) / 'results.jsonl')}; "
          f"{s['seconds']:.1f} s; results in {Path(args.out) / 'results.jsonl'}",
          file=sys.stderr)
    if s["failed_total"]:
        print(f"armcal suite: {s['failed_total']} case(s) failed (exit status "
              f"{EXIT_CASES_FAILED}); their errors are in results.jsonl; run them again with "
              "--resume --retry-failed", file=sys.stderr)
        return EXIT_CASES_FAILED
    return 0


def _unconverged(results) -> str:
    """'0', or 'N (model/method k, ...)' for the ok cases whose fit did not converge."""
    from armcal.evaluation.runs.runner import read_results

    counts: dict = {}
    for r in read_results(results):
        if r.get("status") == "ok" and r.get("converged") is False:
            key = f"{r['model']}/{r['method']}"
            counts[key] = counts.get(key, 0) + 1
    if not counts:
        return "0"
    return (f"{sum(counts.values())} ("
            + ", ".join(f"{k} {c}" for k, c in sorted(counts.items())) + ")")


def cmd_report(args) -> int:
    """`armcal report DIR`: on a terminal, its steps on stderr as it runs (elsewhere, e.g. a
    log, only the outcome: bad input stays one line); then one line naming the files."""
    import time

    from armcal.evaluation.reports.report import write_report

    t0 = time.perf_counter()
    shown = sys.stderr.isatty()

    def progress(message: str) -> None:
        if shown:
            print(f"armcal report: [{time.perf_counter() - t0:5.1f} s] {message}",
                  file=sys.stderr, flush=True)

    from armcal.calib.io.atomic import recorded_outputs

    with recorded_outputs() as written:  # staged: renamed when the command ends
        path = write_report(args.dir, progress)
    n_png = sum(Path(p).suffix == ".png" for p in written)
    print(f"armcal report: {path} and {path.with_suffix('.html')} ({n_png} pictures) in "
          f"{time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


def cmd_reproduce_paper(args) -> int:
    from armcal.evaluation.paper import reproduce_paper

    check_output_folder("--out", args.out)
    r = reproduce_paper(args.out, quick=args.quick)
    counts = {}
    for v in r["verdicts"]:
        counts[v["verdict"]] = counts.get(v["verdict"], 0) + 1
    print(f"armcal reproduce-paper: {len(r['verdicts'])} verdicts ("
          + ", ".join(f"{c} {k}" for k, c in sorted(counts.items()))
          + f") in {r['seconds']:.1f} s; {r['verdicts_path']}, {r['report']}", file=sys.stderr)
    return 0


def cmd_demo(args) -> int:
    """The main job (``make run`` / ``armcal demo``): the smoke suite and its report.

    Simulates the built-in ``multi-sphere`` scenario (rigid and compliant, two seeds) with the
    MuJoCo arm, calibrates RPY and DH by Levenberg-Marquardt, scores every case against the
    known truth (held-out volumetric error, ISO 10360-12-style tests) and writes
    ``OUT/smoke/report.md``. Running it again resumes: finished cases are kept.
    """
    from armcal.evaluation.reports.report import summary_table, write_report
    from armcal.evaluation.runs.runner import read_results, run_suite
    from armcal.evaluation.runs.suite import load_suite

    check_output_folder("--out", args.out)
    suite = load_suite("smoke")
    d = Path(args.out) / "smoke"
    print(f"armcal demo: suite '{suite.name}' ({len(suite.cases)} cases) -> {d}",
          file=sys.stderr)
    s = run_suite(suite, d, workers=args.workers, resume=d.exists())
    report = write_report(d)
    ok = [r for r in read_results(d / "results.jsonl") if r.get("status") == "ok"]
    print(summary_table(ok))
    print(f"\n{s['cases']} cases ({s['skipped']} already done), {s['failed_total']} failed, "
          f"not converged: {_unconverged(d / 'results.jsonl')}; "
          f"report: {report}")
    return 0 if s["failed_total"] == 0 else EXIT_CASES_FAILED
