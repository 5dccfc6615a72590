"""`armcal import mukca`: MUKCa unit folders to a probe CSV and an artifacts JSON."""

from __future__ import annotations

import sys

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import atomic_write_text
from armcal.calib.io.jsonfile import dumps
from armcal.calib.io.mukca import read_mukca_unit
from armcal.calib.io.probes import probe_csv_text
from armcal.cli.arms import arm_of
from armcal.cli.checks import check_outputs


def cmd_import(args) -> int:
    if args.import_command != "mukca":
        raise ArmcalError(f"import: unknown format {args.import_command!r}; expected mukca")
    check_outputs({"--arm": args.arm}, {"--out": args.out, "--artifacts": args.artifacts})
    if args.out == args.artifacts:
        raise ArmcalError("--out and --artifacts name the same file")
    arm = arm_of(args, quiet=True)
    data, arts, positions = read_mukca_unit(args.unit_dir, arm.n_joints,
                                            args.socket_distance_mm * 1e-3)
    csv_text, json_text = probe_csv_text(data, arm=arm), dumps(arts)
    atomic_write_text(args.out, csv_text)
    atomic_write_text(args.artifacts, json_text)
    print(f"armcal import mukca: {len(positions)} tool positions, {len(data)} postures, "
          f"{len(arts['points'])} sockets (fixed points), {len(arts['lengths'])} lengths of "
          f"{args.socket_distance_mm:g} mm -> {args.out}, {args.artifacts}", file=sys.stderr)
    return 0
