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
    p.add_argument("--prior-scale", type=number(0.01, 100), default=1.0,
                   help="scale the prior (the nominal arm's tolerances) by this factor "
                        "(design checks: 0.333, 3; default 1)")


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
                        command=command, prior_scale=args.prior_scale)
    f = result["figures"]
    own, new = f.get("scenario's own plan"), f["plan"]
    print(f"armcal plan: {new['n_touches']} touches on {new['placements']} placements for "
          f"{args.model}: predicted error {new['criterion_um']:.3f} um (floor "
          f"{new['floor_um']:.3f} um: parameters {new['floor_param_um']:.3f}, reading "
          f"{new['floor_reading_um']:.3f}; held-out {new['heldout_um']:.3f} um)"
          + (f"; the scenario's own plan ({own['n_touches']} touches): "
             f"{own['criterion_um']:.3f} um (floor {own['floor_um']:.3f} um: parameters "
             f"{own['floor_param_um']:.3f})" if own else "")
          + f"; {result['record']['candidate_touches']} candidate touches; "
          f"{result['record']['seconds']:.1f} s -> {args.out}", file=sys.stderr)
    return 0


def add_iso_plan_parser(sub) -> None:
    from .arms import add_arm_args

    p = sub.add_parser("iso-plan", help="where to place ISO 10360-12 / B89.4.22 test "
                       "artifacts for an arm (reachable, spread over its measuring volume)")
    p.add_argument("--out", required=True, metavar="PLAN.json",
                   help="the plan: artifacts, ball-bar positions, every touch and its joints")
    p.add_argument("--artifacts-out", dest="artifacts_out", metavar="A.json",
                   help="also the artifacts file `armcal iso` / `certificate --iso` read for "
                        "these tests")
    p.add_argument("--probe-radius-mm", dest="probe_radius_mm", type=number(0, 50),
                   default=2.0, help="radius of the probe ball [mm] (default 2)")
    p.add_argument("--seed", type=SEED, default=0, help="inverse-kinematics starts")
    add_arm_args(p)


def cmd_iso_plan(args) -> int:
    from collections import Counter

    from armcal.calib import get_model
    from armcal.calib.io.atomic import atomic_write_text
    from armcal.calib.io.jsonfile import dumps
    from armcal.evaluation.design.iso_plan import Arm, iso_artifacts, plan_iso
    from armcal.models import joint_ranges, nominal_parameters

    from .arms import arm_of

    check_outputs({"--arm": getattr(args, "arm", None)},
                  {"--out": args.out, "--artifacts-out": args.artifacts_out})
    desc = arm_of(args, quiet=False)
    if desc is None:
        arm = Arm(get_model("rpy"), nominal_parameters("rpy"), joint_ranges(),
                  "1P3R paper arm (built-in)")
    else:
        model = get_model("rpy", desc)
        arm = Arm(model, model.nominal_params, desc.ranges, str(args.arm))
    plan = plan_iso(arm, args.probe_radius_mm * 1e-3, args.seed)
    atomic_write_text(args.out, dumps(plan))
    if args.artifacts_out:
        atomic_write_text(args.artifacts_out, dumps(iso_artifacts(plan)))
    v, bb = plan["measuring_volume_mm"], plan["ball_bar"]
    missing = f"; NOT placed: {', '.join(plan['not_placed'])}" if plan["not_placed"] else ""
    kinds = Counter(a["test"] for a in plan["artifacts"])
    print(f"armcal iso-plan: {arm.name}: {kinds['psize_pform']} PSize/PForm sphere(s), "
          f"{kinds['ldia']} LDia sphere(s), {kinds['spat']} SPAT seat(s), a "
          f"{bb['length_mm']:.0f} mm ball bar in "
          f"{len(bb['positions'])} positions; {plan['n_touches']} touches, all reachable; "
          f"measuring volume reach {v['reach_mm']:.0f} mm, heights {v['z_lo_mm']:.0f}.."
          f"{v['z_hi_mm']:.0f} mm{missing} -> {args.out}", file=sys.stderr)
    return 0
