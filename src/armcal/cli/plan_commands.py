"""`armcal plan SCENARIO --touches N --model M --out PLANNED.toml`: files in, files out."""

from __future__ import annotations

import sys
from pathlib import Path

from armcal.calib.errors import ArmcalError

from .checks import SEED, check_outputs, integer, number

#: bounds of the plan's options, checked by argparse before any work (docs/integrity.md):
#: a touch budget an operator can carry out, candidate poses the designer handles in minutes
MAX_TOUCHES, MAX_POSES, MAX_PLACEMENTS = 10_000, 4096, 16


def add_parser(sub) -> None:
    p = sub.add_parser("plan", help="design where the artifacts go and how to touch them")
    p.add_argument("scenario", help="scenario TOML, or a built-in scenario name")
    p.add_argument("--touches", type=integer(1, MAX_TOUCHES), required=True,
                   help=f"touch budget N (1..{MAX_TOUCHES})")
    p.add_argument("--model", required=True, help="model spec, e.g. rpy+ (BASE[:TERMS])")
    p.add_argument("--out", required=True, help="planned scenario TOML to write (with .md, "
                   ".png operator's sheet and .json figures beside it)")
    p.add_argument("--criterion", default="i", choices=["i", "d"],
                   help="I-optimal (predicted held-out error, default) or D-optimal")
    p.add_argument("--placements", type=integer(1, MAX_PLACEMENTS), default=1,
                   help="poses per artifact of the scenario (the artifact is moved; default 1, "
                        f"at most {MAX_PLACEMENTS})")
    p.add_argument("--strategy", default="optimal", choices=["optimal", "random"],
                   help="random: poses and touches drawn at random from the candidate set")
    p.add_argument("--poses", type=integer(8, MAX_POSES), default=160,
                   help=f"candidate positions per artifact kind (default 160, 8..{MAX_POSES})")
    p.add_argument("--seed", type=SEED, default=0, help="candidate sampling and random plans")
    p.add_argument("--length-sigma-um", type=number(0, 1e6, lo_open=True), default=0.1,
                   help="uncertainty of a calibrated length (ball bar, plate) [um]")
    p.add_argument("--name", help="name of the planned scenario")


def _check(args) -> None:
    if not str(args.out).endswith(".toml"):
        raise ArmcalError(f"--out: expected a .toml file name, got {args.out!r}")


def cmd_plan(args) -> int:
    from armcal.evaluation.design.output import write_plan

    _check(args)
    from .sim_commands import _scenario_path

    out = Path(args.out)
    check_outputs({"SCENARIO": _scenario_path(args.scenario)},
                  {"--out": args.out, **{f"the plan's {s}": str(out.with_suffix(s))
                                        for s in (".md", ".png", ".json")},
                   **{f"the plan's {s}": str(out.with_name(f"{out.stem}-{s}.png"))
                      for s in ("scene", "identifiability")}})
    command = "armcal " + " ".join(sys.argv[1:]) if sys.argv[0].endswith("armcal") else ""
    result = write_plan(args.scenario, args.touches, args.model, args.out,
                        criterion=args.criterion, placements=args.placements,
                        strategy=args.strategy, poses=args.poses, seed=args.seed,
                        length_sigma=args.length_sigma_um * 1e-6, name=args.name,
                        command=command)
    f = result["figures"]
    own, new = f.get("scenario's own plan"), f["plan"]
    print(f"armcal plan: {new['n_touches']} touches on {new['placements']} placements for "
          f"{args.model}: predicted error {new['criterion_um']:.3f} um (floor: parameters "
          f"{new['floor_um']:.3f} um, held-out {new['heldout_um']:.3f} um)"
          + (f"; the scenario's own plan ({own['n_touches']} touches): "
             f"{own['criterion_um']:.3f} um (floor: parameters {own['floor_um']:.3f} um)"
             if own else "")
          + f"; {result['record']['candidate_touches']} candidate touches; "
          f"{result['record']['seconds']:.1f} s -> {args.out}", file=sys.stderr)
    return 0
