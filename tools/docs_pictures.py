"""``python -m tools.docs_pictures [DIR]``: regenerate the pictures of docs/pictures.md (default
``docs/img``; :mod:`armcal.evaluation.reports.docs_pictures`)."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    from armcal.evaluation.reports.docs_pictures import make

    ap = argparse.ArgumentParser(prog="python -m tools.docs_pictures", description=__doc__)
    ap.add_argument("dir", nargs="?", default="docs/img", help="where to write")
    print(make(ap.parse_args(argv).dir))
    return 0


if __name__ == "__main__":
    sys.exit(main())
