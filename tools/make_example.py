"""``python -m tools.make_example [DIR]``: regenerate the bundled example dataset
(default ``scenarios/data/``; :mod:`armcal.sim.example`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from armcal.sim.example import DATA, write_example

    ap = argparse.ArgumentParser(prog="python -m tools.make_example", description=__doc__)
    ap.add_argument("dir", nargs="?", default=str(DATA),
                    help="where to write (default: scenarios/data/)")
    a = ap.parse_args(argv)
    write_example(Path(a.dir))
    print(f"wrote the example dataset into {a.dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
