"""The `armcal` command line.

Exit status (docs/integrity.md): 0 success; 2 bad input of any kind (one line on stderr,
``armcal: error: FILE: ...``); 3 a suite ran but some of its cases failed (``suite run``,
``demo``; rerun them with ``--resume --retry-failed``); 1 an internal error (a bug); 130
interrupted (Ctrl-C); 143 terminated (SIGTERM).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
import warnings

from armcal.calib.errors import ArmcalError
from armcal.cli.arms import add_arm_args
from armcal.cli.checks import SEED, WORKERS, OneLineParser, integer, number, print_warning

from .examples_commands import add_parser as add_examples_parser
from .plan_commands import add_iso_plan_parser
from .plan_commands import add_parser as add_plan_parser
from .realdata_commands import add_parser as add_real_data_parser


def _add_problem_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("probes", metavar="PROBES", help="probe CSV or MCAP dataset")
    p.add_argument("--model", required=True,
                   help="rpy, rpy+, dh, mdh or poe, optionally with error terms: "
                        "rpy+:compliance,encoder4")
    p.add_argument("--sphere-radius-mm", type=number(0, 1e4, lo_open=True),
                   dest="sphere_radius_mm", help="probe-centre sphere radius for every label")
    p.add_argument("--artifacts", help="artifacts JSON (spheres, lengths, points)")
    p.add_argument("--fit-radius", action="store_true", help="fit one shared sphere radius")
    p.add_argument("--nominal", help="start from this calibration file (any model)")
    p.add_argument("--free", help="comma-separated parameter names/globs to fit (others fixed)")
    p.add_argument("--fix", help="comma-separated parameter names/globs to hold at nominal")
    p.add_argument("--encoder-noise-arcsec", type=number(0, 3600), default=None,
                   help="weight residuals by encoder noise propagated through dP/dq")
    p.add_argument("--scale-noise-um", type=number(0, 1e4), default=1.0,
                   help="column scale noise with --encoder-noise-arcsec (default 1)")
    p.add_argument("--probe-force-n", type=number(0, 1e3), default=None, dest="probe_force_n",
                   help="trigger force [N] for a compliance term (default: the nominal's "
                        "loads.probe_force_n, or an MCAP dataset's)")
    add_arm_args(p)


def _add_diagnostics_arg(p: argparse.ArgumentParser, note: str = "") -> None:
    p.add_argument("--diagnostics", choices=("linear", "exact", "off"), default="linear",
                   help="model-adequacy diagnostics of the fit (docs/calibration.md): "
                        "leave-one-artifact-out linearised (default) or by exact refits, or "
                        "none" + note)
    p.add_argument("--diagnostics-level", type=number(0, 0.5, lo_open=True), default=0.05,
                   dest="diagnostics_level",
                   help="family-wise level of all the diagnostics together (default 0.05: "
                        "some warning on an adequate model in at most 5 %% of calibrations; "
                        "each of the F families tested at level / F)")


def _calibrate_parser(sub) -> None:
    p = sub.add_parser("calibrate", help="calibrate a kinematic model from touches")
    _add_problem_args(p)
    p.add_argument("--method", default="lm", help="lm, ga, nga, cmaes, de, ... (default lm)")
    p.add_argument("--loss", default="linear", help="linear, soft_l1 or huber")
    p.add_argument("--loss-scale-um", type=number(0, 1e6, lo_open=True), default=10.0,
                   help="robust loss scale [um] (default 10)")
    p.add_argument("--max-iterations", type=integer(0, 10**7), default=None,
                   help="iteration (LM) or generation (GA, CMA-ES, DE) cap")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="method option, repeatable (e.g. --option population=80 "
                        "--option crossover=uniform); values are JSON or plain strings")
    p.add_argument("--seed", type=SEED, default=0,
                   help="random seed of stochastic methods (GA, CMA-ES, DE; default 0)")
    p.add_argument("--reading-noise-arcsec", type=number(0, 3600), default=None,
                   help="random error of one angle reading (1 sigma; column: "
                        "--scale-noise-um) for the diagnostics' chi-square test; default "
                        "--encoder-noise-arcsec, or an MCAP dataset's own encoders")
    _add_diagnostics_arg(p)
    p.add_argument("--weights", default="unit", choices=["unit", "per-artifact"],
                   help="per-artifact: one noise level per artifact label estimated with the "
                        "fit (variance components), lengths as near-constraints "
                        "(docs/real-data.md)")
    p.add_argument("--out", required=True, help="calibration JSON to write")
    p.add_argument("--quiet", action="store_true", help="print no progress lines")
    p.add_argument("--progress-every", type=integer(1), default=10,
                   help="print a progress line every N iterations (default 10)")


def _predict_identify_iso_parsers(sub) -> None:
    p = sub.add_parser("predict", help="probe positions from joints with a calibration")
    p.add_argument("--calibration",
                   help="CAL.json, or a calibrated ARM.urdf / ARM.xml (required without "
                        "--arm; with --arm, default: the arm's nominal geometry)")
    p.add_argument("joints", metavar="JOINTS.csv",
                   help="joint readings (the probe CSV's joint columns; optional fx_n,fy_n,fz_n)")
    p.add_argument("--out", required=True,
                   help="tips CSV to write (x_mm,y_mm,z_mm; with --uncertainty sx_um,sy_um,sz_um)")
    p.add_argument("--uncertainty", action="store_true",
                   help="add per-tip standard deviations from the calibration covariance")
    add_arm_args(p)

    p = sub.add_parser("export-model", help="a calibration's kinematic chain as MJCF and URDF")
    p.add_argument("calibration", metavar="CAL.json", help="calibration or TRUTH.json file")
    p.add_argument("--mjcf", metavar="ARM.xml", help="MuJoCo model to write")
    p.add_argument("--urdf", metavar="ARM.urdf", help="URDF to write (plus ARM.urdf.armcal.json)")
    add_arm_args(p)

    p = sub.add_parser("identify", help="identifiability of a model on a probe file")
    _add_problem_args(p)
    p.add_argument("--noise-um", type=number(0, 1e6, lo_open=True), default=None,
                   help="per-residual sigma [um]: the floor's parameter term only")
    p.add_argument("--reading-noise-arcsec", type=number(0, 3600), default=None,
                   help="random error of one angle reading (read noise and quantisation, "
                        "1 sigma; column: --scale-noise-um): both floor terms; default "
                        "--encoder-noise-arcsec, or an MCAP dataset's own encoders")
    p.add_argument("--floor-at", choices=("workspace", "touches"), default="workspace",
                   help="evaluate the floor at workspace configurations (the suites' "
                        "sampler, default) or at the touched configurations")
    _add_diagnostics_arg(p, "; identify fits lm for them")
    p.add_argument("--json", action="store_true", help="print the analysis as JSON")

    p = sub.add_parser("iso", help="ISO 10360-12-style figures of probe files with a calibration")
    p.add_argument("probes", metavar="PROBES", help="probe CSV or MCAP of spheres/bars/cones")
    p.add_argument("--calibration", required=True, help="calibration JSON of the arm that probed")
    p.add_argument("--sphere-radius-mm", type=number(0, 1e4, lo_open=True),
                   dest="sphere_radius_mm",
                   help="probe-centre sphere radius [mm] for every label")
    p.add_argument("--artifacts", help="artifacts JSON (radii, lengths, points, articulations)")
    p.add_argument("--fit-radius", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--out", help="also write the figures as JSON here")
    add_arm_args(p)

    p = sub.add_parser("import", help="convert another project's data to armcal's files")
    isub = p.add_subparsers(dest="import_command")
    m = isub.add_parser("mukca", help="MUKCa ball-in-socket data (one folder per tool position)")
    m.add_argument("unit_dir", metavar="UNIT_DIR",
                   help="folder of tool positions, each with hole_0.csv and hole_1.csv")
    m.add_argument("--arm", required=True, metavar="ARM.urdf", help="the arm (its joint names)")
    m.add_argument("--tool-link", dest="tool_link", metavar="NAME", help="the ball's link")
    m.add_argument("--out", required=True, metavar="PROBES.csv",
                   help="probe CSV to write")
    m.add_argument("--artifacts", required=True, metavar="A.json",
                   help="artifacts JSON to write (fixed points, lengths)")
    m.add_argument("--socket-distance-mm", type=number(0, 1e4, lo_open=True), default=50.0,
                   dest="socket_distance_mm",
                   help="centre distance of the two sockets (default 50 mm)")


def _sim_parsers(sub) -> None:
    p = sub.add_parser("simulate", help="simulate a scenario into an MCAP dataset")
    p.add_argument("scenario", help="scenario TOML, or a built-in scenario name")
    p.add_argument("--out", required=True, help="MCAP dataset to write")
    p.add_argument("--seed", type=SEED, default=None, help="random seed (default: the scenario's)")
    p.add_argument("--workers", type=WORKERS, default=1,
                   help="worker processes for the touches (default 1)")

    p = sub.add_parser("export", help="export an MCAP dataset to probe CSV and truth JSON")
    p.add_argument("dataset", help="MCAP dataset (armcal simulate)")
    p.add_argument("--csv", help="probe CSV to write (with true joints and tips)")
    p.add_argument("--truth", help="the truth as a calibration file (JSON) to write")
    p.add_argument("--artifacts", metavar="ARTIFACTS.json",
                   help="the artifacts JSON to calibrate the probe CSV with")
    p.add_argument("--mukca", metavar="UNIT_DIR",
                   help="a ball-in-socket campaign as a MUKCa unit folder (armcal import mukca)")


def _evaluation_parsers(sub) -> None:
    p = sub.add_parser("demo", help="the main job: the smoke suite and its report")
    p.add_argument("--out", default="out",
                   help="folder for the smoke suite's run (OUT/smoke; default out)")
    p.add_argument("--workers", type=WORKERS, default=2, help="worker processes (default 2)")

    p = sub.add_parser("reproduce-paper", help="reproduce the paper's tables with ground truth")
    p.add_argument("--quick", action="store_true",
                   help="fewer seeds and generations (minutes instead of an hour)")
    p.add_argument("--out", required=True, help="output folder (report.md, verdicts.json)")

    p = sub.add_parser("suite", help="scenario suites")
    ssub = p.add_subparsers(dest="suite_command")
    r = ssub.add_parser("run", help="run (or resume) a suite into a folder")
    r.add_argument("suite", help="suite TOML, or a built-in suite name")
    r.add_argument("--out", required=True, help="run folder (results.jsonl, suite.json, ...)")
    r.add_argument("--workers", type=WORKERS, default=1, help="worker processes (default 1)")
    r.add_argument("--executor", default="local", choices=["local", "dask"],
                   help="local process pool (default) or a Dask cluster")
    r.add_argument("--scheduler", help=SCHEDULER_HELP)
    r.add_argument("--dashboard", action="store_true",
                   help="serve the Dask dashboard of the local cluster on 127.0.0.1:8787 "
                        "(off by default)")
    r.add_argument("--resume", action="store_true",
                   help="continue the run in --out: finished cases are kept")
    r.add_argument("--retry-failed", action="store_true", dest="retry_failed",
                   help="with --resume: run the cases recorded as failed again (without it "
                        "they stay failed)")
    r.add_argument("--max-cases", type=integer(1), default=None, dest="max_cases",
                   help="refuse suites expanding to more cases (default 100000)")

    p = sub.add_parser("report", help="Markdown report with plots of a suite result folder")
    p.add_argument("dir", metavar="DIR", help="a suite's run folder")


def _certificate_parser(sub) -> None:
    p = sub.add_parser("certificate", help="one page a lab can sign for a calibration file: "
                       "fit, identifiability, point uncertainty, ISO figures, conformance")
    p.add_argument("calibration", metavar="CAL.json", help="calibration file")
    p.add_argument("--out", required=True, metavar="CERT.html", help="the page to write")
    p.add_argument("--json", metavar="CERT.json", help="also write the certificate as JSON")
    p.add_argument("--mpe", metavar="SPEC.toml",
                   help="maximum permissible errors to decide conformance against "
                        "(ISO 14253-1; docs/formats.md)")
    p.add_argument("--iso", metavar="PROBES",
                   help="ISO 10360-12 / B89.4.22 test touches (probe CSV, or an MCAP "
                        "dataset, which records its artifacts)")
    p.add_argument("--iso-artifacts", dest="iso_artifacts", metavar="A.json",
                   help="their artifacts (default: KEY.iso-artifacts.json beside KEY.iso.csv,"
                        " else X.artifacts.json beside X.csv)")
    add_arm_args(p)


def parser() -> argparse.ArgumentParser:
    ap = OneLineParser(prog="armcal", description=__doc__)
    ap.add_argument("--version", action="store_true", help="print the version and exit")
    sub = ap.add_subparsers(dest="command")
    _calibrate_parser(sub)
    _predict_identify_iso_parsers(sub)
    _sim_parsers(sub)
    _evaluation_parsers(sub)
    add_plan_parser(sub)
    _certificate_parser(sub)
    add_iso_plan_parser(sub)
    add_examples_parser(sub)
    add_real_data_parser(sub)
    return ap


SCHEDULER_HELP = (
    "address of a running dask scheduler (e.g. tls://host:8786). Its security settings come "
    "from the dask configuration: set DASK_DISTRIBUTED__COMM__REQUIRE_ENCRYPTION=True and "
    "DASK_DISTRIBUTED__COMM__TLS__CA_FILE, ..._TLS__CLIENT__CERT and ..._TLS__CLIENT__KEY "
    "(or the same keys in ~/.config/dask/distributed.yaml); see docs/integrity.md")

#: verb -> (module of armcal.cli, function): imported on use, so `armcal calibrate` never
#: loads MuJoCo
COMMANDS = {
    "calibrate": ("calib_commands", "cmd_calibrate"),
    "predict": ("predict_commands", "cmd_predict"),
    "identify": ("calib_commands", "cmd_identify"),
    "export-model": ("export_commands", "cmd_export_model"),
    "simulate": ("sim_commands", "cmd_simulate"),
    "export": ("sim_commands", "cmd_export"),
    "iso": ("eval_commands", "cmd_iso"),
    "suite": ("eval_commands", "cmd_suite"),
    "report": ("eval_commands", "cmd_report"),
    "demo": ("eval_commands", "cmd_demo"),
    "reproduce-paper": ("eval_commands", "cmd_reproduce_paper"),
    "plan": ("plan_commands", "cmd_plan"),
    "import": ("import_commands", "cmd_import"),
    "certificate": ("certificate_commands", "cmd_certificate"),
    "iso-plan": ("plan_commands", "cmd_iso_plan"),
    "examples": ("examples_commands", "cmd_examples"),
    "real-data": ("realdata_commands", "cmd_real_data"),
}


#: verbs whose outputs appear only when the whole verb succeeds (calib.io.atomic
#: staged_outputs); a suite run writes into its folder as it goes, by design
PROGRESSIVE = {"suite", "demo", "reproduce-paper"}


def _dispatch(args) -> int:
    from armcal.calib.io.atomic import staged_outputs

    module, name = COMMANDS[args.command]
    fn = getattr(importlib.import_module(f"armcal.cli.{module}"), name)
    if args.command in PROGRESSIVE:
        return fn(args)
    with staged_outputs():
        return fn(args)


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    try:
        args = ap.parse_args(argv)
    except SystemExit as e:  # argparse: --help (0) or a one-line usage error (2)
        return int(e.code or 0)
    if args.version:
        from armcal import __version__

        print(__version__)
        return 0
    if not args.command or (args.command == "suite" and not args.suite_command) or \
            (args.command == "import" and not args.import_command):
        ap.print_help(sys.stderr)
        return 2
    shown = warnings.showwarning
    warnings.showwarning = print_warning
    term = _catch_sigterm()
    try:
        return int(_dispatch(args) or 0)
    except Terminated:
        print("armcal: terminated (SIGTERM); outputs are left as they were (a suite run keeps "
              "every result recorded: run again with --resume)", file=sys.stderr)
        return 128 + signal.SIGTERM
    except ArmcalError as e:
        print(f"armcal: error: {one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("armcal: interrupted", file=sys.stderr)
        return 130
    except OSError as e:  # the file system refused (disk full, read-only, ...): not a bug
        where = f"{e.filename}: " if e.filename else ""
        print(f"armcal: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except Exception as e:  # internal failure: exit 1, traceback only on request
        if os.environ.get("ARMCAL_DEBUG"):
            raise
        print(f"armcal: internal error (a bug in armcal: please report it, with the output "
              f"of ARMCAL_DEBUG=1 armcal ...): {type(e).__name__}: {one_line(e)}",
              file=sys.stderr)
        return 1
    finally:
        warnings.showwarning = shown
        if term is not None:
            signal.signal(signal.SIGTERM, term)


class Terminated(BaseException):
    """SIGTERM arrived: unwinds like Ctrl-C, so that every ``finally`` runs (workers are
    stopped, the run folder's lock released, temporaries removed)."""


def _raise_terminated(signum, frame):
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM ends it at once
    raise Terminated()


def _catch_sigterm():
    """Turn SIGTERM into :class:`Terminated` (main thread only); returns the old handler."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _raise_terminated)


def one_line(e: BaseException) -> str:
    """An exception's message on one line (no newlines, at most 2000 characters)."""
    text = " ".join(str(e).split())
    return text if len(text) <= 2000 else text[:2000] + " ..."


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
