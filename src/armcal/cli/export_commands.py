"""`armcal export-model`: arguments in, files and lines out (the library code is in
:mod:`armcal.models.export.writer`)."""

from __future__ import annotations

import sys

from armcal.models.export.writer import export_model

from .checks import check_outputs


def cmd_export_model(args) -> int:
    """CLI: write the files, then name every carried term in one warning on stderr."""
    from armcal.calib.io.calibration import recorded_arm
    from armcal.calib.io.jsonfile import read_json
    from armcal.models.export.urdf import sidecar_path

    if args.arm is not None or recorded_arm(read_json(args.calibration), args.calibration):
        return _export_general(args)
    check_outputs({"CAL.json": args.calibration},
                  {"--mjcf": args.mjcf, "--urdf": args.urdf,
                   "the URDF's sidecar": sidecar_path(args.urdf) if args.urdf else None})
    ex, written = export_model(args.calibration, args.mjcf, args.urdf)
    if ex.notes:
        print(f"armcal export-model: warning: {args.calibration} has terms with no MJCF/URDF "
              f"counterpart, carried in the files (MJCF <custom>, URDF comment + sidecar): "
              + "; ".join(ex.notes), file=sys.stderr)
    chain, file_model = ex.carried["source"]["model"], ex.carried["model"]
    return _done(args, chain, file_model, written)


def _export_general(args) -> int:
    """export-model of a general arm's calibration (--arm, or the arm the file records)."""
    from armcal.calib.errors import ArmcalError
    from armcal.calib.io.calibration import read_calibration
    from armcal.models.arms.export import export_general

    from .arms import arm_for_calibration

    check_outputs({"CAL.json": args.calibration, "--arm": args.arm},
                  {"--mjcf": args.mjcf, "--urdf": args.urdf})
    if not args.mjcf and not args.urdf:
        raise ArmcalError("export-model: give --mjcf ARM.xml and/or --urdf ARM.urdf")
    arm = arm_for_calibration(args, args.calibration)
    cal = read_calibration(args.calibration, arm)
    written, notes = export_general(cal, args.mjcf, args.urdf)
    for note in notes:
        print(f"armcal export-model: warning: {note}", file=sys.stderr)
    return _done(args, cal.model.base.name, cal.model.name, written)


def _done(args, chain, file_model, written) -> int:
    print(f"armcal export-model: {chain} chain of {args.calibration}"
          + (f" (file model: {file_model})" if file_model != chain else "")
          + f" -> {', '.join(written)}", file=sys.stderr)
    return 0
