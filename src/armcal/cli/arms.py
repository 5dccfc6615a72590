"""`--arm ARM [--tool-link T]`: which arm a verb works on (None: the built-in 1P3R arm)."""

from __future__ import annotations

import sys
from pathlib import Path

from armcal.calib.errors import ArmcalError


def add_arm_args(p) -> None:
    p.add_argument("--arm", metavar="ARM",
                   help="the arm: a URDF, an MJCF or armcal's TOML (default: the built-in "
                        "1P3R paper arm); docs/arms.md")
    p.add_argument("--tool-link", dest="tool_link", metavar="NAME",
                   help="the chain's end: a URDF link or an MJCF site (default: the one leaf "
                        "link / site)")


def arm_of(args, quiet: bool = True):
    """The ArmDescription of ``--arm`` (None without it); with ``quiet=False`` its reader's
    notes (e.g. no masses) on stderr."""
    if getattr(args, "arm", None) is None:
        if getattr(args, "tool_link", None):
            raise ArmcalError("--tool-link needs --arm")
        return None
    from armcal.models.arms import load_arm

    arm = load_arm(args.arm, args.tool_link)
    if not quiet:
        for note in arm.notes:
            print(f"armcal: note: {note}", file=sys.stderr)
    return arm


def arm_for_calibration(args, path: str):
    """The arm to read the calibration file ``path`` with: ``--arm`` when given, else the
    arm the file records when that file is at hand (its sha256 is checked on reading), else
    None (a 1P3R file)."""
    from armcal.calib.io.calibration import recorded_arm
    from armcal.calib.io.jsonfile import read_json

    if getattr(args, "arm", None) is not None:
        return arm_of(args)
    rec = recorded_arm(read_json(path), str(path))
    if rec is None:
        return None
    src = rec["source"]
    if not Path(src).is_file():
        raise ArmcalError(f"{path}: a calibration of arm {rec['name']!r} from {src}, which is "
                          "not at hand: give --arm ARM (and --tool-link)")
    from armcal.models.arms import load_arm

    return load_arm(src, rec.get("tool_link"))
