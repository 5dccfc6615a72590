"""`armcal real-data UNIT_DIR ... --arm ARM --out DIR`: leave one tool position out on
ball-in-socket measurements (docs/real-data.md)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from armcal.calib.errors import ArmcalError

from .checks import WORKERS, check_output_folder, number

#: every base with every elastic term (elastic3 only where the arm has its masses)
BASES = ("rpy", "dh", "mdh", "poe")
MAX_WORKERS = 2


def add_parser(sub) -> None:
    p = sub.add_parser("real-data", help="leave one tool position out on ball-in-socket units "
                       "(MUKCa folders): held-out consistency and distance error per model")
    p.add_argument("units", nargs="+", metavar="UNIT_DIR",
                   help="MUKCa unit folder(s): one folder per tool position with hole_0.csv, "
                        "hole_1.csv")
    p.add_argument("--arm", required=True, metavar="ARM",
                   help="the arm (URDF, MJCF, TOML or a built-in name, e.g. panda: the MUKCa "
                        "geometry with link masses)")
    p.add_argument("--tool-link", dest="tool_link", metavar="NAME", help="the ball's link")
    p.add_argument("--models", metavar="SPEC,...",
                   help="model specs (default: rpy, dh, mdh, poe, each plain, :elastic and, "
                        "with the arm's masses, :elastic3)")
    p.add_argument("--peer", action="append", default=[], metavar="ARM.urdf",
                   help="another party's calibrated arm file, one per UNIT_DIR in the same "
                        "order, scored the same way")
    p.add_argument("--weights", default="per-artifact", choices=["per-artifact", "unit"],
                   help="per-artifact variance components (default) or unit weights")
    p.add_argument("--socket-distance-mm", type=number(0, 1e4, lo_open=True), default=50.0,
                   dest="socket_distance_mm", help="nominal socket distance (default 50 mm)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="folder for results.jsonl, summary.md, summary.csv, lopo.png")
    p.add_argument("--workers", type=WORKERS, default=1,
                   help=f"processes (1..{MAX_WORKERS}; default 1)")


def default_specs(arm) -> list[str]:
    terms = ("", ":elastic") + ((":elastic3",) if arm.has_masses else ())
    return [b + t for b in BASES for t in terms]


def _specs(args, arm) -> list[str]:
    if args.models is None:
        return default_specs(arm)
    specs = [s.strip() for s in args.models.split(",") if s.strip()]
    # a spec's terms are comma-separated too: rejoin "rpy:elastic,encoder1"
    out = []
    for s in specs:
        if ":" in s or not out or s.split(":")[0] in BASES:
            out.append(s)
        else:
            out[-1] += "," + s
    if not out:
        raise ArmcalError("--models: expected model specs, e.g. rpy,rpy:elastic3")
    return out


def _check(args) -> None:
    if args.workers > MAX_WORKERS:
        raise ArmcalError(f"--workers {args.workers}: at most {MAX_WORKERS} (each fit is "
                          "numpy on its own core)")
    if args.peer and len(args.peer) != len(args.units):
        raise ArmcalError(f"--peer: {len(args.peer)} given for {len(args.units)} UNIT_DIR; "
                          "give one per unit, in the same order")
    for u in args.units:
        if not Path(u).is_dir():
            raise ArmcalError(f"{u}: not a folder of tool positions")
    check_output_folder("--out", args.out)
    names = [Path(u).name for u in args.units]
    if len(set(names)) != len(names):
        raise ArmcalError(f"UNIT_DIR: two units named alike ({', '.join(names)}): the records "
                          "name a unit by its folder's name")


def cmd_real_data(args) -> int:
    from armcal.calib import get_model
    from armcal.calib.io.atomic import atomic_write_text
    from armcal.evaluation.reports.realdata import picture_png, summary_rows, write_summary
    from armcal.evaluation.runs.lopo import run_tasks, tasks
    from armcal.models.arms import load_arm

    _check(args)
    arm = load_arm(args.arm, args.tool_link)
    specs = _specs(args, arm)
    for s in specs:
        get_model(s, arm)  # every spec checked before any fit
    todo = tasks(args.arm, args.tool_link, args.units, specs, args.weights,
                 args.peer or None, args.socket_distance_mm * 1e-3)
    from tqdm import tqdm

    with tqdm(total=len(todo), desc="real-data", unit="fold", file=sys.stderr,
              leave=False, disable=None) as bar:
        records = run_tasks(todo, args.workers, bar.update)
    out = Path(args.out)
    atomic_write_text(out / "results.jsonl",
                      "".join(json.dumps(r, sort_keys=True) + "\n" for r in records))
    rows = summary_rows(records)
    command = "armcal " + " ".join(sys.argv[1:]) if sys.argv[0].endswith("armcal") else ""
    write_summary(rows, out / "summary.md", out / "summary.csv", command)
    picture_png(records, out / "lopo.png")
    for r in rows:
        print(f"{r['unit']:10s} {r['spec']:16s} consistency {r['consistency_um']:7.0f} um  "
              f"|distance error| {r['abs_distance_error_um']:6.0f} um"
              + ("" if r["below_peer_on_both"] is None else
                 f"  below peer on both: {'yes' if r['below_peer_on_both'] else 'no'}"))
    print(f"armcal real-data: {len(records)} held-out scores -> {out}/results.jsonl, "
          "summary.md, summary.csv, lopo.png", file=sys.stderr)
    return 0
