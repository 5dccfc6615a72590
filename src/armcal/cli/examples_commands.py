"""`armcal examples --out DIR`: the README's example files, from the installed package.

After ``pip install armcal`` the checkout's ``scenarios/data/`` is not on disk; this writes
the files the README's first examples read into ``DIR/scenarios/data/``, so that those
commands run unchanged from ``DIR`` (docs/formats.md, 'Example files')."""

from __future__ import annotations

import sys
from pathlib import Path

from armcal.calib.errors import ArmcalError

from .checks import check_output_folder

#: the shipped example files (armcal/scenarios/data/): what the README's examples read
FILES = ("example_probes.csv", "example_heldout.csv", "example_truth.json")
#: where they go under DIR (the README's relative paths)
SUBFOLDER = Path("scenarios") / "data"


def add_parser(sub) -> None:
    p = sub.add_parser("examples", help="write the README's example files into a folder")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="folder to write DIR/scenarios/data/example_*.{csv,json} into; run "
                        "the README's examples from DIR")


def write_examples(out: str | Path) -> list[Path]:
    """Copy :data:`FILES` from the installed package to ``out/scenarios/data/``; refuses to
    overwrite a file that is already there (nothing is written then)."""
    from armcal.calib.io.atomic import atomic_write_bytes
    from armcal.scenarios.schema import SCENARIO_DIR

    target = Path(out) / SUBFOLDER
    there = [target / f for f in FILES if (target / f).exists()]
    if there:
        raise ArmcalError(f"{there[0]}: exists; armcal examples writes over nothing: choose "
                          "another --out")
    target.mkdir(parents=True, exist_ok=True)
    written = []
    for name in FILES:
        atomic_write_bytes(target / name, (SCENARIO_DIR / "data" / name).read_bytes())
        written.append(target / name)
    return written


def cmd_examples(args) -> int:
    check_output_folder("--out", args.out)
    written = write_examples(args.out)
    print(f"armcal examples: {len(written)} files in {Path(args.out) / SUBFOLDER} "
          f"({', '.join(p.name for p in written)}); run the README's examples from "
          f"{args.out}", file=sys.stderr)
    return 0
