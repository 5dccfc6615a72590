"""Pictures: the rendered scene (MuJoCo and the matplotlib fallback), held-out error files and
maps, the identifiability picture, and their place in `armcal report`."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import pytest
from integrity_data import as_run_folder

from armcal.calib import get_model
from armcal.calib.analysis.identify import analyse
from armcal.calib.problem.artifacts import ArtifactSet
from armcal.calib.problem.geometry import aligned_errors
from armcal.calib.problem.residuals import Problem
from armcal.evaluation.reports import pictures, render
from armcal.evaluation.scoring import heldout_errors
from armcal.models import joint_ranges, nominal_parameters


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    from armcal.scenarios.schema import load_scenario
    from armcal.sim import simulate_scenario, write_dataset

    path = tmp_path_factory.mktemp("ds") / "ms.mcap"
    write_dataset(path, simulate_scenario(load_scenario("multi-sphere"), 1, workers=1))
    return path


def _red_fraction(png) -> float:
    img = mpimg.imread(png)[..., :3]
    return float(np.mean((img[..., 0] > 0.7) & (img[..., 1] < 0.25) & (img[..., 2] < 0.25)))


def test_scene_mujoco_renderer(dataset, tmp_path):
    try:
        done = pictures.scene_png(str(dataset), tmp_path / "a.png", backend="mujoco")
    except render.RenderUnavailable as e:  # no GL on this machine: the fallback test covers it
        pytest.skip(f"MuJoCo offscreen rendering unavailable: {e}")
    assert done.backend == "mujoco" and "MuJoCo" in done.detail
    model, qposes, _, _ = pictures.scene_inputs(str(dataset))
    render.render_png(model, qposes, np.zeros((0, 3)), tmp_path / "c.png", backend="mujoco")
    assert _red_fraction(tmp_path / "a.png") > 1.5 * _red_fraction(tmp_path / "c.png")
    one = pictures.scene_png(str(dataset), tmp_path / "b.png", n_postures=1, backend="mujoco")
    assert one.backend == "mujoco"
    a, b = mpimg.imread(tmp_path / "a.png"), mpimg.imread(tmp_path / "b.png")
    assert np.mean(np.abs(a - b)) > 1e-3  # three more postures change the picture


def test_scene_fallback_forced_by_environment(dataset, tmp_path, monkeypatch):
    monkeypatch.setenv("ARMCAL_RENDER", "matplotlib")
    done = pictures.scene_png(str(dataset), tmp_path / "m.png")
    assert done.backend == "matplotlib" and "forced" in done.detail
    model, qposes, _, _ = pictures.scene_inputs(str(dataset))
    render.render_png(model, qposes, np.zeros((0, 3)), tmp_path / "n.png")
    assert _red_fraction(tmp_path / "m.png") > 1.5 * _red_fraction(tmp_path / "n.png")


def test_auto_falls_back_when_gl_is_missing(dataset, tmp_path, monkeypatch):
    import os

    # a GL back end the child cannot load: MuJoCo fails as it would on a machine without GL
    monkeypatch.setattr(render, "_child_env", lambda: {**os.environ, "MUJOCO_GL": "no-such-gl"})
    done = pictures.scene_png(str(dataset), tmp_path / "f.png", backend="auto")
    assert done.backend == "matplotlib" and "unavailable" in done.detail
    with pytest.raises(render.RenderUnavailable):
        pictures.scene_png(str(dataset), tmp_path / "g.png", backend="mujoco")
    with pytest.raises(ValueError):
        pictures.scene_png(str(dataset), tmp_path / "h.png", backend="vtk")


def _heldout(seed=0, n=120):
    rng = np.random.default_rng(seed)
    r = joint_ranges()
    q = rng.uniform(r[:, 0], r[:, 1], (n, 4))
    m = get_model("rpy")
    x0 = nominal_parameters("rpy")
    truth = x0 + 1e-4 * rng.standard_normal(m.n_params)
    return q, m.tips(truth, q), m.tips(x0, q)


def test_heldout_csv_rms_is_the_suite_metric(tmp_path):
    q, true, pred = _heldout()
    path = heldout_errors.heldout_path(tmp_path, "case-1")
    rms = heldout_errors.write_heldout_csv(path, q, true, pred)
    expected = np.sqrt(np.mean(aligned_errors(pred, true) ** 2))  # scoring's heldout_rms_um
    assert rms == pytest.approx(expected, rel=1e-12)
    h = heldout_errors.read_heldout_csv(path)
    assert np.array_equal(h["joints"], q) or np.allclose(h["joints"], q, rtol=0, atol=1e-15)
    assert np.allclose(h["true"], true, rtol=0, atol=1e-15)
    assert np.sqrt(np.mean(h["err"] ** 2)) == pytest.approx(expected, rel=1e-12)
    assert np.allclose(np.linalg.norm(h["pred"] - h["true"], axis=1), h["err"], atol=1e-12)
    header = path.read_text().splitlines()[0].split(",")
    assert tuple(header) == heldout_errors.HELDOUT_COLUMNS
    with pytest.raises(Exception, match="case id"):
        heldout_errors.heldout_path(tmp_path, "../x")


def test_error_map_and_identifiability_pictures(tmp_path, exact_set):
    q, true, pred = _heldout()
    maps = {"rpy/lm": (true, aligned_errors(pred, true)), "dh/lm": (true, np.zeros(len(q)))}
    pictures.error_map_png(maps, tmp_path / "maps.png")
    assert mpimg.imread(tmp_path / "maps.png").shape[0] > 400  # two rows of maps
    arts = ArtifactSet.uniform_spheres(exact_set.data.label_names(), 12.5)
    svals, want = {}, {}
    for name in ("rpy", "dh"):
        rep = analyse(Problem(get_model(name), exact_set.data, arts, nominal_parameters(name)))
        svals[name], want[name] = rep.singular_values, rep.rank
    assert pictures.identifiability_png(svals, tmp_path / "id.png") == want


def test_report_shows_the_pictures(dataset, tmp_path, monkeypatch):
    """A suite folder with a dataset and held-out files: the report embeds scene, maps and
    identifiability pictures and names the renderer."""
    import shutil

    from armcal.evaluation.reports.report import write_report

    monkeypatch.setenv("ARMCAL_RENDER", "matplotlib")
    d = tmp_path / "suite"
    (d / "datasets").mkdir(parents=True)
    shutil.copy(dataset, d / "datasets" / "k1.mcap")
    q, true, pred = _heldout()
    recs = []
    for i, model in enumerate(("rpy", "dh")):
        heldout_errors.write_heldout_csv(heldout_errors.heldout_path(d, f"c{i}"), q, true, pred)
        recs.append({"case_id": f"c{i}", "dataset_key": "k1", "seed": 1, "model": model,
                     "method": "lm", "variant": None, "axes": {}, "status": "ok",
                     "heldout_rms_um": 1.0})
    as_run_folder(d, recs)
    text = write_report(d).read_text()
    for name in ("scene.png", "error_maps.png", "identifiability.png"):
        assert f"]({name})" in text and (d / name).exists()
    assert "matplotlib 3-D drawing" in text
