"""``python -m tools.floor_study [--seeds 1,2,3] [--artifacts] [--json OUT]``: the Cramér–Rao
floors of the model specs on ``complete`` and ``complete-rich``
(:mod:`armcal.evaluation.design.floors`), as Markdown tables; ``--artifacts`` adds the
artifact study; ``--json`` writes every row."""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def _print_artifacts(study: list[dict]) -> None:
    from armcal.evaluation.design.floors import SUBSETS, floor_table

    print("\nrpy+:compliance,encoder4 by artifacts: floor [um] (per seed)\n")
    print(floor_table(study, "artifacts", list(SUBSETS)))
    print("\nCR standard deviation of the terms (mean over seeds): compliances "
          "[urad/(N m)], harmonics [arcsec, median of the group]:")
    for n in sorted({r["scenario"] for r in study}):
        for subset in SUBSETS:
            rs = [r for r in study if r["scenario"] == n and r["artifacts"] == subset]
            groups = sorted(rs[0]["group_std"])
            cells = ", ".join(f"{g.replace('compliance.', '')} "
                              f"{np.mean([r['group_std'][g] for r in rs]):.3g}"
                              for g in groups)
            print(f"  {n} / {subset}: {cells}")


def main(argv: list[str] | None = None) -> int:
    from armcal.calib.io.atomic import atomic_write_text
    from armcal.evaluation.design.floors import SPECS, artifact_study, floor_table, floors

    ap = argparse.ArgumentParser(prog="python -m tools.floor_study", description=__doc__)
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--artifacts", action="store_true", help="also the artifact study")
    ap.add_argument("--json", help="write every row as JSON here")
    a = ap.parse_args(argv)
    seeds = [int(s) for s in a.seeds.split(",")]
    rows = floors(seeds)
    print("Cramér–Rao floor of the held-out error [um], mean (per seed):\n")
    print(floor_table(rows, "spec", SPECS))
    out = {"floors": rows}
    if a.artifacts:
        out["artifacts"] = artifact_study(seeds)
        _print_artifacts(out["artifacts"])
    if a.json:
        atomic_write_text(a.json, json.dumps(out, indent=1) + "\n")  # inf: not determined
    return 0


if __name__ == "__main__":
    sys.exit(main())
