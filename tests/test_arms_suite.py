"""Suites over several arms: which models apply where, the report's comparison per arm, and
the CLI from a simulated N-joint dataset to a calibration of it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from armcal.calib.errors import ArmcalError
from armcal.cli import main
from armcal.evaluation.reports.arms import arms_sections, variant_rows
from armcal.evaluation.runs.suite import suite_from_dict

SPHERES = [{"name": "S1", "center_mm": [600.0, 0.0, 150.0], "plan": "random", "n_points": 25,
            "pole": [0.0, 0.0, 1.0], "cap_deg": 60.0}]


def test_models_apply_where_they_exist_for_the_arm():
    d = {"name": "x", "base": "rigid", "seeds": [1], "models": ["rpy", "rpy+", "rpy:elastic"],
         "variants": {"paper": {}, "arm7": {"base": "aacmm7"}}}
    s = suite_from_dict(d, "x.toml")
    got = {(c.variant, c.model) for c in s.cases}
    assert got == {("paper", "rpy"), ("paper", "rpy+"), ("arm7", "rpy"),
                   ("arm7", "rpy:elastic")}
    d["variants"] = {"arm7": {"base": "aacmm7"}}
    with pytest.raises(ArmcalError, match=r"models: rpy\+ applies to no arm"):
        suite_from_dict(d, "x.toml")


def _records(rng, n=20):
    """Two models on one arm: A twice B's held-out error and three times its f."""
    out = []
    for seed in range(n):
        h = 5.0 * (1 + 0.3 * rng.standard_normal() ** 2)
        f = 3.0 * (1 + 0.05 * rng.standard_normal())
        k = 2.0 * (1 + 0.05 * rng.standard_normal())
        out.append({"variant": "v", "model": "B", "seed": seed, "heldout_rms_um": h,
                    "floor_um": h, "train_rms_um": f, "calib_status": "converged"})
        out.append({"variant": "v", "model": "A", "seed": seed, "heldout_rms_um": k * h,
                    "floor_um": h, "train_rms_um": 3 * f,
                    "calib_status": "max_iterations" if seed < 4 else "converged"})
    return out


def test_report_ranks_the_models_per_arm_from_the_numbers():
    rng = np.random.default_rng(0)
    recs = _records(rng)
    rows = variant_rows(recs)
    assert [r["model"] for r in rows] == ["B", "A"]
    x, lo, hi = rows[1]["x_best"]
    h = {r["seed"]: r["heldout_rms_um"] for r in recs if r["model"] == "A"}
    b = {r["seed"]: r["heldout_rms_um"] for r in recs if r["model"] == "B"}
    expect = np.sqrt(np.mean([h[s] ** 2 for s in h])) / np.sqrt(np.mean([b[s] ** 2 for s in b]))
    assert x == pytest.approx(expect) and lo < x < hi and lo > 1.8
    manifest = {"variants": {"v": {}}, "base_scenario": {"arm": "ur5e"}}
    text = "\n".join(arms_sections(recs, manifest))
    assert f"worse: A {x:.3f}× [{lo:.3f}, {hi:.3f}] its held-out error" in text
    assert "**ur5e, v**: B recovers best" in text
    assert "⚠ A on ur5e (v): its training residual f is 3.00×" in text
    assert "4 of 20 calibrations stopped without converging" in text
    assert "⚠ B" not in text


def test_the_paper_arm_alone_gets_no_arms_section():
    recs = _records(np.random.default_rng(1), 3)
    assert arms_sections(recs, {"variants": {"v": {}}, "base_scenario": {}}) == []


def test_simulate_export_calibrate_an_arm_file_through_the_cli(tmp_path, capsys):
    sc = tmp_path / "s.toml"
    from armcal.scenarios.schema import dumps_scenario, load_scenario

    d = load_scenario("aacmm7").to_dict()
    d["artifacts"] = [SPHERES[0], {**SPHERES[0], "name": "S2", "center_mm": [200, 600, 400]},
                      {**SPHERES[0], "name": "S3", "center_mm": [-300, -600, 100]}]
    sc.write_text(dumps_scenario(d))
    mcap, csv, arts, cal = (tmp_path / n for n in ("d.mcap", "p.csv", "a.json", "c.json"))
    assert main(["simulate", str(sc), "--out", str(mcap)]) == 0
    assert main(["export", str(mcap), "--csv", str(csv), "--artifacts", str(arts)]) == 0
    assert csv.read_text().splitlines()[0].startswith(
        "artifact,j1_rad,j2_rad,j3_rad,j4_rad,j5_rad,j6_rad,j7_rad,true_j1_rad")
    assert main(["calibrate", str(csv), "--arm", "aacmm7", "--model", "rpy", "--method", "lm",
                 "--artifacts", str(arts), "--out", str(cal)]) == 0
    assert json.loads(cal.read_text())["arm"]["name"] == "aacmm7"
    capsys.readouterr()
    assert main(["calibrate", str(mcap), "--model", "rpy", "--method", "lm",
                 "--out", str(tmp_path / "x.json")]) == 2
    assert "give --arm aacmm7" in capsys.readouterr().err
    assert main(["calibrate", str(mcap), "--arm", "ur5e", "--model", "rpy", "--method", "lm",
                 "--out", str(tmp_path / "x.json")]) == 2
    assert "not with --arm ur5e" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_an_arm_file_case_runs_through_the_suite_and_sits_near_its_floor(tmp_path):
    """One 7-axis case end to end (simulate, calibrate, score): ok, converged, a floor (the
    arm file has no [tolerances]: its term groups are not capped) and the held-out error
    within a factor 3 of it -- a scoring path that breaks on arm files fails here."""
    from armcal.evaluation.runs.runner import read_results, run_suite

    d = {"name": "one-arm", "base": "aacmm7", "seeds": [5], "models": ["rpy", "rpy:elastic"],
         "methods": ["lm"]}
    run_suite(suite_from_dict(d, "one-arm.toml"), tmp_path / "run", workers=1, progress=False)
    recs = read_results(tmp_path / "run" / "results.jsonl")
    assert [r["status"] for r in recs] == ["ok", "ok"], [r.get("error") for r in recs]
    for r in recs:
        assert r["converged"] and r["floor_um"] > 0
        assert 1 / 3 < r["heldout_rms_um"] / r["floor_um"] < 3, r
