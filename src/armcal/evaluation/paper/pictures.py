"""The report's pictures of the reproduction: the paper's set-up rendered, the workspace error
of each model and method on the first dataset, and each model's identifiability."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from armcal.calib import get_model
from armcal.calib.problem.artifacts import ArtifactSet

from .runs import workspace_errors

#: the runs whose workspace errors are mapped (model, method): the paper's comparison
MAPPED = (("rpy", "lm"), ("rpy", "nga"), ("dh", "lm"), ("dh", "nga"))


def paper_pictures(records: list[dict], data, out: Path) -> list[tuple[str, str, str]]:
    """[(title, file name, caption)] of the pictures of dataset ``data`` (``records``: its
    runs, lowest seed first: the first of each model/method is mapped), written into
    ``out``."""
    from armcal.evaluation.reports.pictures import (
        error_map_png,
        identifiability_png,
        probe_singular_values,
        simulation_scene_png,
    )

    made = []
    if data.simulation is not None:
        done = simulation_scene_png(data.simulation, out / "scene.png")
        made.append(("The paper's set-up, rendered", "scene.png",
                     f"One sphere, {len(data.fit)} touches; a few of the touch postures "
                     f"({done.detail}); red dots: the touch points."))
    maps = {}
    for model, method in MAPPED:
        rec = next((r for r in records if r["model"] == model and r["method"] == method), None)
        if rec is not None:
            err = workspace_errors(get_model(model), np.array(rec["params"]), data)
            maps[f"{model}/{method}"] = (data.work_tips, err)
    if maps:
        error_map_png(maps, out / "error_maps.png")
        made.append(("Workspace error maps", "error_maps.png",
                     "Held-out error of the calibrated arm over the working volume (first "
                     "dataset, first GA seed; after the best rigid alignment): the sphere's "
                     "neighbourhood is where the fit is good."))
    models = list(dict.fromkeys(r["model"] for r in records))
    arts = ArtifactSet.uniform_spheres(data.fit.label_names(), data.radius * 1e3)
    ranks = identifiability_png(probe_singular_values(data.fit, arts, None, models),
                                out / "identifiability.png")
    made.append(("Identifiability", "identifiability.png",
                 "Singular values of the column-scaled Jacobian of the 40 touches at the "
                 "nominal (rank cut 1e-7 x largest): " + ", ".join(
                     f"{m} rank {k}" for m, k in ranks.items()) + "."))
    return made


def picture_lines(pictures) -> list[str]:
    """Markdown of the pictures."""
    lines = []
    for title, name, caption in pictures:
        lines += [f"## {title}", "", f"![{title}]({name})", "", caption, ""]
    return lines
