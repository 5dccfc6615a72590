"""The real-data evaluation (leave one tool position out, docs/real-data.md): its metrics
against a hand computation, the held-out position never in the fit, the nominal and the
peer's figures on the shipped MUKCa units, a LOPO on a synthetic unit with a known truth,
and the command line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.io.mukca import write_mukca_unit
from armcal.cli.main import main
from armcal.evaluation.reports.realdata import summary_rows
from armcal.evaluation.runs import lopo
from armcal.evaluation.scoring.sockets import consistency_um, distance_error_um
from armcal.models.arms import load_arm
from armcal.sim.synthetic import perturb_model, point_touches

MUKCA = Path(__file__).resolve().parents[1] / "scenarios/data/mukca"
PEER = MUKCA / "calibrated_urdf/{}/panda_calibrated.urdf"


def test_metrics_against_a_hand_computation():
    p0 = np.array([[0.0, 0.0, 0.0], [2e-6, 0.0, 0.0]])  # mean (1, 0, 0) um; offsets 1 um
    p1 = np.array([[0.05, 0.0, 0.0], [0.05, 4e-6, 0.0], [0.05, 8e-6, 0.0]])  # offsets 4, 0, 4
    # sqrt((1 + 1 + 16 + 0 + 16) / 5) um; |mean0 - mean1| = sqrt(49.999^2 + 0.004^2) mm
    assert consistency_um(p0, p1) == pytest.approx(np.sqrt(34 / 5), rel=1e-9)
    want = (np.hypot(0.05 - 1e-6, 4e-6) - 0.05) * 1e6
    assert distance_error_um(p0, p1, 0.05) == pytest.approx(want, rel=1e-9)
    assert want == pytest.approx(-1.0 + 0.00016, abs=1e-4)


def _small_unit(tmp_path, unit="panda_3", positions=3, rows=12) -> Path:
    src, dst = MUKCA / "data" / unit, tmp_path / unit
    for p in sorted(d.name for d in src.iterdir())[:positions]:
        (dst / p).mkdir(parents=True)
        for h in ("hole_0", "hole_1"):
            lines = (src / p / f"{h}.csv").read_text().splitlines()[:rows]
            (dst / p / f"{h}.csv").write_text("\n".join(lines) + "\n")
    return dst


def test_the_held_out_position_is_never_passed_to_the_fit(tmp_path, monkeypatch):
    folder = _small_unit(tmp_path)
    seen = []

    def spy(arm, spec, data, arts, weights):
        seen.append((set(data.labels), set(arts["points"]),
                     {(x["a"], x["b"]) for x in arts["lengths"]}))
        model = get_model("rpy", arm)
        return model, model.nominal_params, {"rank": 0, "n_unknowns": 0, "outer": 0,
                                             "status": "spy"}

    monkeypatch.setattr(lopo, "fit", spy)
    todo = lopo.tasks("panda", None, [str(folder)], ["rpy"], "unit")
    recs = lopo.run_tasks([t for t in todo if t["spec"] == "rpy"])
    positions = sorted(d.name for d in folder.iterdir())
    assert [r["position"] for r in recs] == positions and len(seen) == 3
    for held, (labels, points, lengths) in zip(positions, seen, strict=True):
        others = {f"{p}/hole_{k}" for p in positions if p != held for k in (0, 1)}
        assert labels == others and points == others
        assert lengths == {(f"{p}/hole_0", f"{p}/hole_1") for p in positions if p != held}
    # the nominal geometry scored by the spy's "fit" equals the nominal's own scores
    nominal = lopo.run_tasks([t for t in todo if t["spec"] == "nominal"])
    for a, b in zip(recs, nominal, strict=True):
        assert a["consistency_um"] == pytest.approx(b["consistency_um"], rel=1e-12)


@pytest.mark.parametrize("unit, nominal, peer", [("panda_2", (8421, 1585), (464, 141)),
                                                  ("panda_3", (3562, 836), (252, 46))])
def test_nominal_and_peer_reproduce_the_published_figures(unit, nominal, peer):
    """Means over positions [um] (rounded); the nominal URDF and the built-in panda (the same
    geometry with masses) agree."""
    for arm in ("panda", str(MUKCA / "urdf/panda.urdf")):
        todo = lopo.tasks(arm, "ball_link", [str(MUKCA / "data" / unit)], [], "unit",
                          [str(PEER).format(unit)])
        rows = {r["spec"]: r for r in summary_rows(lopo.run_tasks(todo))}
        for spec, want in (("nominal", nominal), ("peer", peer)):
            got = (rows[spec]["consistency_um"], rows[spec]["abs_distance_error_um"])
            assert np.round(got).tolist() == list(want), (arm, spec, got)


SYNTHETIC_SOCKETS = np.array([[0.5, 0.0, 0.2], [0.5, 0.05, 0.2], [0.4, -0.3, 0.1],
                              [0.45, -0.3, 0.1], [0.3, 0.4, 0.3], [0.3, 0.45, 0.3],
                              [0.6, 0.2, 0.05], [0.6, 0.25, 0.05]])


def _synthetic_unit(tmp_path, spec, positions, per, seed=11):
    """(folder, model, true params) of a synthetic Panda with ``spec``'s errors (geometry
    ~0.1-1 mm; terms 20-60 urad/(N m)) and 1 urad reading noise, written as a MUKCa unit."""
    arm = load_arm("panda")
    m = get_model(spec, arm)
    rng = np.random.default_rng(seed)
    if m.terms:
        x = m.nominal(perturb_model(m.base, m.base.nominal_params, rng))
        x[m.n_base:] = rng.uniform(20, 60, m.n_params - m.n_base) * 1e-6
    else:
        x = perturb_model(m, m.nominal_params, rng)
    names = [f"pos{k}/hole_{h}" for k in range(positions) for h in (0, 1)]
    s = point_touches(m, x, SYNTHETIC_SOCKETS[: 2 * positions], per, rng, arm.ranges,
                      angle_noise=1e-6, labels=names)
    folder = tmp_path / "synthetic"
    write_mukca_unit(folder, s.data, {f"pos{k}": (names[2 * k], names[2 * k + 1])
                                      for k in range(positions)})
    return folder, m, x


def _truth_consistency(folder, m, x) -> float:
    unit = lopo.load_unit(str(folder), 7)
    return float(np.mean([lopo._score(unit, p, lambda q: m.tips(x, q))["consistency_um"]
                          for p in unit.positions]))


def test_lopo_of_the_true_model_family_is_at_the_noise_level(tmp_path):
    """A synthetic unit with rpy errors: rpy held out scores as the truth itself does (the
    1 urad reading noise, ~1 um), with a distance error of a few um; the nominal is worse by
    orders of magnitude."""
    folder, m, x = _synthetic_unit(tmp_path, "rpy", 3, 12)
    todo = lopo.tasks("panda", None, [str(folder)], ["rpy"], "unit")
    rows = {r["spec"]: r for r in summary_rows(lopo.run_tasks(todo))}
    own = _truth_consistency(folder, m, x)
    assert own < rows["rpy"]["consistency_um"] < 1.5 * own
    assert rows["rpy"]["abs_distance_error_um"] < 5.0
    assert rows["nominal"]["consistency_um"] > 100 * rows["rpy"]["consistency_um"]


@pytest.mark.slow
def test_lopo_on_a_synthetic_unit_with_a_known_truth(tmp_path):
    """A synthetic Panda with rpy:elastic3 errors, four positions: the true model family
    held out is at the truth's own consistency (what the noise leaves), with a near-zero
    distance error; plain rpy is far worse; the nominal worse still."""
    folder, m, x = _synthetic_unit(tmp_path, "rpy:elastic3", 4, 20)
    todo = lopo.tasks("panda", None, [str(folder)], ["rpy", "rpy:elastic3"], "per-artifact")
    recs = lopo.run_tasks(todo)
    rows = {r["spec"]: r for r in summary_rows(recs)}
    own = _truth_consistency(folder, m, x)
    got = rows["rpy:elastic3"]
    assert got["consistency_um"] < 1.5 * own, (got, own)
    assert got["abs_distance_error_um"] < 3.0
    assert rows["rpy"]["consistency_um"] > 5 * got["consistency_um"]
    assert rows["nominal"]["consistency_um"] > rows["rpy"]["consistency_um"]
    assert all(r["status"] in ("converged", "no fit") for r in recs)


def test_the_command_writes_its_outputs_and_refuses_bad_input(tmp_path, capsys):
    folder = _small_unit(tmp_path, positions=3, rows=8)
    out = tmp_path / "out"
    assert main(["real-data", str(folder), "--arm", "panda", "--models", "rpy",
                 "--weights", "unit", "--peer", str(PEER).format("panda_3"),
                 "--out", str(out)]) == 0
    lines = (out / "results.jsonl").read_text().splitlines()
    assert len(lines) == 3 * 3  # nominal, peer, rpy x 3 positions
    assert set(json.loads(lines[0])) == set(lopo.RECORD_FIELDS)
    assert (out / "summary.md").read_text().count("| panda_3 |") == 3
    assert (out / "summary.csv").read_text().splitlines()[0].startswith("unit,spec")
    assert (out / "lopo.png").read_bytes()[:4] == b"\x89PNG"
    capsys.readouterr()
    bad = [(["--peer", "a.urdf", "--peer", "b.urdf"], "one per unit"),
           (["--models", "rpy:elastic3", "--arm", str(MUKCA / "urdf/panda.urdf"),
             "--tool-link", "ball_link"], "needs every link's mass"),
           (["--models", "rpy:nonsense"], "unknown term"),
           (["--workers", "4"], "at most 2")]
    for extra, message in bad:
        argv = ["real-data", str(folder), "--arm", "panda", "--out", str(tmp_path / "o2")]
        assert main(argv + extra) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
        assert not (tmp_path / "o2").exists()
    assert main(["real-data", str(tmp_path / "none"), "--arm", "panda", "--out",
                 str(tmp_path / "o3")]) == 2
