"""``python -m tools.design_suites [DIR]``: regenerate the planned scenarios of the design
suites (default ``scenarios/planned/``) and print the ``armcal plan`` command of each."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from armcal.evaluation.design.suites import PLANNED_DIR, command_of, jobs, regenerate

    ap = argparse.ArgumentParser(prog="python -m tools.design_suites", description=__doc__)
    ap.add_argument("dir", nargs="?", default=str(PLANNED_DIR),
                    help="where to write (default: scenarios/planned/)")
    a = ap.parse_args(argv)
    regenerate(Path(a.dir))
    print(json.dumps([command_of(o) for _, o in jobs()], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
