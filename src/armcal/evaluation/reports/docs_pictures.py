"""The pictures of docs/pictures.md (regenerate them from the checkout with
``python -m tools.docs_pictures DIR``).

Simulates the built-in ``multi-sphere`` scenario (seed 1) with its held-out set (as the suite
runner does), calibrates RPY and DH by Levenberg-Marquardt, and writes ``scene.png``,
``error_map.png`` and ``identifiability.png`` into DIR.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from armcal.calib import get_model
from armcal.calib.io.joints import read_joints_csv
from armcal.calib.problem.artifacts import artifacts_from_dict
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.calibrators import calibrate
from armcal.evaluation.reports.pictures import (
    error_map_png,
    identifiability_png,
    scene_png,
    singular_values,
)
from armcal.evaluation.scoring.heldout_errors import read_heldout_csv, write_heldout_csv
from armcal.models import nominal_parameters

MODELS = ("rpy", "dh")


def make(out_dir: str, seed: int = 1) -> dict:
    """Write the three pictures into ``out_dir``; returns the renderer used and the ranks."""
    from armcal.evaluation.scoring.case import prepare_dataset
    from armcal.scenarios.schema import load_scenario
    from armcal.sim import read_dataset

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        base = str(Path(tmp) / "ms")
        prepare_dataset(load_scenario("multi-sphere"), seed, base, 300, iso=False)
        done = scene_png(base + ".mcap", out / "scene.png", size=(640, 480))
        ds = read_dataset(base + ".mcap")
        arts = artifacts_from_dict(ds.truth["artifacts_input"], "truth")
        q, true = read_joints_csv(base + ".heldout.csv", true_tips=True)
        maps = {}
        for name in MODELS:
            model = get_model(name)
            res = calibrate(Problem(model, ds.probes, arts, nominal_parameters(name)), "lm")
            csv = Path(tmp) / f"{name}.csv"
            write_heldout_csv(csv, q, true, model.tips(res.params, q))
            h = read_heldout_csv(csv)
            maps[f"{name}/lm"] = (h["true"], h["err"])
        error_map_png(maps, out / "error_map.png",
                      title="multi-sphere, seed 1: held-out error of RPY and DH (LM)")
        ranks = identifiability_png(singular_values(base + ".mcap", MODELS),
                                    out / "identifiability.png")
    return {"renderer": done.detail, "ranks": ranks}
