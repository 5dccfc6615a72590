"""``python -m tools.design_check MODEL N_SEEDS SCENARIO [SCENARIO ...] [--geometry-only]``:
per scenario, one JSON line of :func:`armcal.evaluation.design.check.measure` over seeds
1..N_SEEDS (``--geometry-only``: compliance and encoder harmonics switched off).

``python -m tools.design_check --prior MODEL N_SEEDS TOUCHES SCENARIO``: the prior check,
one JSON line per plan of :func:`armcal.evaluation.design.check.prior_check`."""

from __future__ import annotations

import argparse
import json
import sys


def main(argv: list[str] | None = None) -> int:
    from armcal.evaluation.design.check import GEOMETRY_ONLY, measure, prior_check
    from armcal.scenarios.schema import load_scenario

    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--prior":
        model, n, touches, scenario = argv[1], int(argv[2]), int(argv[3]), argv[4]
        for row in prior_check(scenario, model, touches, range(1, n + 1)):
            print(json.dumps(row), flush=True)
        return 0

    ap = argparse.ArgumentParser(prog="python -m tools.design_check", description=__doc__)
    ap.add_argument("model")
    ap.add_argument("n_seeds", type=int)
    ap.add_argument("scenarios", nargs="+")
    ap.add_argument("--geometry-only", action="store_true")
    a = ap.parse_args(argv)
    for p in a.scenarios:
        sc = load_scenario(p)
        if a.geometry_only:
            sc = sc.replace(GEOMETRY_ONLY)
        print(json.dumps({"scenario": p, "model": a.model, "geometry_only": a.geometry_only,
                          **measure(sc, a.model, range(1, a.n_seeds + 1))}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
