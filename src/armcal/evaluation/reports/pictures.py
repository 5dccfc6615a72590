"""Pictures for the reports: the scenario scene, workspace error maps, identifiability.

* :func:`scene_png` -- the simulated arm in a few touch postures, the artifacts and every
  touch point (:mod:`armcal.evaluation.reports.render`: MuJoCo offscreen, or a matplotlib fallback).
* :func:`error_map_png` -- the per-point held-out errors of the cases
  (:mod:`armcal.evaluation.scoring.heldout_errors`) as colour over the working volume, a top
  view and a side view per model, each model on its own colour scale.
* :func:`identifiability_png` -- singular values of the column-scaled Jacobian with the rank
  cut (1e-7 x the largest), per model (:func:`calib.analysis.identify.analyse`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from armcal.calib.linalg.subspace import RCOND
from armcal.evaluation.reports.figures import save_png, series_style
from armcal.evaluation.reports.render import Rendered, qposes_for, render_png, stage
from armcal.evaluation.scoring.heldout_errors import heldout_path, read_heldout_csv


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ----------------------------------------------------------------------------- the scene
def scene_inputs(dataset_path: str, n_postures: int = 4):
    """(model, qposes (K, nq), points (N, 3) [m], title) of a simulated dataset: the true arm
    (rigid) with its artifacts, ``n_postures`` touch postures spread over the touches, and
    every touch point (true probe centres)."""
    from armcal.sim import build_world, read_dataset

    ds = read_dataset(dataset_path)
    world = build_world(ds.scenario_config(), ds.seed)
    return _scene(world, ds.travel, ds.joints_true, ds.tips, ds.labels, n_postures)


def _scene(world, travel, joints_true, tips, labels, n_postures: int):
    """:func:`scene_inputs` of a world and its touches: travel (N,) [m], ideal joints (N, n),
    true probe centres (N, 3) [m], labels (N,)."""
    model = stage(world.spec(with_artifacts=True),
                  world.scenario.planner.table_z_mm * 1e-3).compile()
    n = len(tips)
    idx = np.unique(np.linspace(0, n - 1, max(1, n_postures)).round().astype(int))
    chain = getattr(world, "chain", None)  # an arm file: its joints, true travel
    if chain is None:
        postures = np.column_stack([np.asarray(travel)[idx], np.asarray(joints_true)[idx, 1:]])
        names = ("d0", "theta1", "theta2", "theta3")
    else:
        postures = np.asarray(joints_true)[idx] * world.travel_scales
        names = chain.arm.joint_names
    title = (f"{world.scenario.name} (seed {world.seed}): {n} touches on "
             f"{len(set(labels))} targets; {len(idx)} touch postures")
    return model, qposes_for(model, postures, names), np.asarray(tips), title


def scene_png(dataset_path: str, out, n_postures: int = 4, backend: str | None = None,
              title: str | None = None, size=(800, 600)) -> Rendered:
    """Render a simulated dataset (:func:`scene_inputs`) into the PNG ``out``."""
    model, qposes, points, name = scene_inputs(dataset_path, n_postures)
    return render_png(model, qposes, points, out, title or name, backend, size)


def simulation_scene_png(result, out, n_postures: int = 4, backend: str | None = None,
                         title: str | None = None, size=(800, 600)) -> Rendered:
    """Render a simulation held in memory (:class:`armcal.sim.SimResult`) into ``out``."""
    t = result.touches
    model, qposes, points, name = _scene(result.world, [r.travel for r in t],
                                         result.joints_true, result.tips, result.labels,
                                         n_postures)
    return render_png(model, qposes, points, out, title or name, backend, size)


def _map_layout(n: int) -> tuple[int, int]:
    """(rows, models per row) of an error map of ``n`` models: one model (a top and a side
    view) per row up to 2 models, two per row beyond."""
    per_row = 1 if n <= 2 else 2
    return math.ceil(n / per_row), per_row


def error_map_png(maps: dict, out, title: str = "Held-out error over the working volume",
                  gridsize: int = 14) -> None:
    """Colour = mean held-out error [um] of the points in each hexagon, per model: top view
    (x, y) and side view (radius from the column axis, z).

    maps: {label: (true tips (N, 3) [m], errors (N,) [m])}. Each model has its own linear
    colour scale, from 0 to its own 98th percentile, and its own colour bar, so that a
    model with small errors shows its structure too; two models per row beyond two.
    """
    if not maps:
        raise ValueError("error_map_png: no held-out errors to draw")
    plt = _pyplot()
    from matplotlib.colors import Normalize

    rows, per_row = _map_layout(len(maps))
    fig, axes = plt.subplots(rows, 2 * per_row, figsize=(8.5 * per_row, 3.3 * rows),
                             squeeze=False, constrained_layout=True)
    for i, (label, (tips, err)) in enumerate(maps.items()):
        pair = axes[i // per_row, 2 * (i % per_row): 2 * (i % per_row) + 2]
        _map_pair(fig, pair, label, np.asarray(tips) * 1e3, np.asarray(err) * 1e6, gridsize,
                  Normalize)
    for ax in axes.ravel()[2 * len(maps):]:
        ax.set_axis_off()
    fig.suptitle(title, fontsize=10)
    save_png(fig, out, dpi=90)
    plt.close(fig)


def _map_pair(fig, pair, label: str, p, e, gridsize: int, normalize) -> None:
    """One model's top and side view (``p`` (N, 3) [mm], ``e`` (N,) [um]) with its scale."""
    top = float(np.percentile(e, 98)) or float(e.max()) or 1.0
    norm = normalize(0.0, top)
    r = np.hypot(p[:, 0], p[:, 1])
    rms = math.sqrt(float(np.mean(e**2)))
    for ax, (x, y, xl, yl) in zip(pair, ((p[:, 0], p[:, 1], "x [mm]", "y [mm]"),
                                         (r, p[:, 2], "radius [mm]", "z [mm]")), strict=True):
        hb = ax.hexbin(x, y, C=e, reduce_C_function=np.mean, gridsize=gridsize, norm=norm,
                       cmap="viridis", mincnt=1)
        ax.set(xlabel=xl, ylabel=yl, aspect="equal")
    pair[0].set_title(f"{label}: top view (RMS {rms:.3g} µm, {len(e)} points)", fontsize=8)
    pair[1].set_title(f"{label}: side view", fontsize=8)
    fig.colorbar(hb, ax=list(pair), label="mean held-out error [µm]", shrink=0.9,
                 extend="max")


# ------------------------------------------------------------------------ identifiability
def singular_values(dataset_path: str, model_names) -> dict:
    """{model: singular values (descending)} of the column-scaled Jacobian at the nominal
    parameters for the touches and artifacts of a simulated dataset (``armcal identify``)."""
    from armcal.calib.problem.artifacts import artifacts_from_dict
    from armcal.sim import read_dataset

    ds = read_dataset(dataset_path)
    arts = artifacts_from_dict(ds.truth["artifacts_input"], f"{dataset_path}: truth")
    return probe_singular_values(ds.probes, arts, ds.scenario_config(), model_names)


def probe_singular_values(probes, artifacts, scenario, model_names) -> dict:
    """{model spec: singular values (descending)} of the column-scaled Jacobian at the
    nominal (a spec with error terms: the nominal arm's loads, :func:`case_nominal`, from
    ``scenario``, which may be None for geometric models) for ``probes`` of ``artifacts``
    (what ``armcal identify`` analyses)."""
    from armcal.calib.analysis.identify import analyse
    from armcal.calib.problem.residuals import Problem
    from armcal.evaluation.scoring.terms import case_nominal

    out = {}
    for name in model_names:
        model, x0 = case_nominal(name, scenario)
        out[name] = analyse(Problem(model, probes, artifacts, x0)).singular_values
    return out


def identifiability_png(svals: dict, out, rcond: float = RCOND,
                        title: str = "Identifiability: singular values of the scaled "
                                     "Jacobian") -> dict:
    """Singular values per model (log scale) with the rank cut ``rcond`` x largest as a
    dashed line; filled markers are retained, open ones count as zero. Returns {model: rank}."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    ranks = {}
    for (label, s), style in zip(svals.items(), series_style(len(svals)), strict=True):
        s = np.asarray(s, float)
        cut = rcond * s[0]
        keep = s > cut
        ranks[label] = int(keep.sum())
        color, marker = style["color"], style["marker"]
        i = np.arange(1, len(s) + 1)
        floor = np.maximum(s, cut * 1e-3)  # exact zeros drawn at the bottom
        ax.semilogy(i, floor, "-", color=color, lw=0.8)
        ax.semilogy(i[keep], floor[keep], marker, ls="none", color=color,
                    label=f"{label}: rank {ranks[label]} of {len(s)}")
        ax.semilogy(i[~keep], floor[~keep], marker, ls="none", mfc="none", color=color)
        ax.axhline(cut, color=color, ls="--", lw=0.8)
    ax.set(xlabel="index", ylabel="singular value (columns per mrad / mm)", title=title)
    ax.text(0.01, 0.02, f"dashed: rank cut {rcond:g} × largest; open: below the cut (values "
            "under 1e-3 × cut drawn at that level); unknowns include sphere centres",
            transform=ax.transAxes, fontsize=7)
    ax.legend(fontsize=8)
    save_png(fig, out, dpi=90)
    plt.close(fig)
    return ranks


# ------------------------------------------------------------------------- for the reports
def _unchecked(path):
    return path


def heldout_maps(directory, records, checked=_unchecked) -> dict:
    """{'model/method': (true tips, errors)} pooled over the cases of ``records`` that have
    ``DIR/heldout/<case_id>.csv`` (each read after ``checked(path)``, e.g. against the run's
    checksums)."""
    pooled: dict = {}
    for r in records:
        p = heldout_path(directory, r["case_id"])
        if p.exists():
            h = read_heldout_csv(checked(p))
            pooled.setdefault(f"{r['model']}/{r['method']}", []).append((h["true"], h["err"]))
    return {k: (np.vstack([a for a, _ in v]), np.concatenate([b for _, b in v]))
            for k, v in sorted(pooled.items())}


def _quiet(message: str) -> None:
    return None


def report_pictures(directory, records, checked=_unchecked,
                    progress=_quiet) -> list[tuple[str, str, str]]:
    """Pictures of a suite folder for its report: [(title, file name, caption)].

    The scene and the identifiability picture use the first record's dataset; the error maps
    pool ``DIR/heldout/*.csv`` per model/method (absent when the suite stored none). Every
    file is read after ``checked(path)`` (the run's checksums, ``runs.readback``);
    ``progress(message)`` before each picture.
    """
    d = Path(directory)
    made = []
    ds = d / "datasets" / f"{records[0].get('dataset_key')}.mcap" if records else None
    if ds is not None and ds.exists():
        checked(ds)
        progress("picture: the scene")
        done = scene_png(str(ds), d / "scene.png")
        made.append(("Scenario", "scene.png", f"Rendered with the {done.detail}; red dots: "
                     "touch points (true probe centres)."))
        key = records[0].get("dataset_key")  # the models that ran on that dataset (its arm's)
        models = list(dict.fromkeys(r["model"] for r in records if r.get("dataset_key") == key))
        progress("picture: identifiability")
        ranks = identifiability_png(singular_values(str(ds), models), d / "identifiability.png")
        made.append(("Identifiability", "identifiability.png",
                     "Touches of dataset " + ds.stem + ": " + ", ".join(
                         f"{m} rank {k}" for m, k in ranks.items()) + "."))
    maps = heldout_maps(d, records, checked)
    if maps:
        progress("picture: workspace error maps")
        error_map_png(maps, d / "error_maps.png")
        made.append(("Workspace error maps", "error_maps.png",
                     "Per-point held-out error (after the best rigid alignment), pooled over "
                     "the cases of each model/method."))
    return made
