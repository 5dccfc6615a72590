"""The armcal CLI: round trips and bad input (exit 2, one line, nothing written)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.io.calibration import read_calibration
from armcal.calib.io.joints import write_joints_csv
from armcal.calib.io.probes import read_probe_csv, write_probe_csv
from armcal.cli import main

EXAMPLE = Path(__file__).resolve().parents[1] / "scenarios" / "data"


@pytest.fixture()
def probes(tmp_path, noisy_set):
    path = tmp_path / "probes.csv"
    write_probe_csv(path, noisy_set.data)
    return path


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_calibrate_predict_round_trip(tmp_path, probes, noisy_set, capsys, heldout_joints):
    cal = tmp_path / "cal.json"
    code, _, err = run(["calibrate", probes, "--model", "rpy", "--method", "lm",
                        "--sphere-radius-mm", 12.5, "--out", cal, "--quiet"], capsys)
    assert code == 0, err
    d = json.loads(cal.read_text())
    assert d["schema_version"] == 1 and d["model"] == "rpy"
    assert all(set(j) == {"alpha_rad", "beta_rad", "gamma_rad", "dx_mm", "dy_mm", "dz_mm"}
               for j in d["parameters"])
    assert set(d["fit"]) >= {"method", "status", "rms_um", "iterations", "history",
                             "converged", "fit_status"}
    assert d["fit"]["converged"] is True and d["fit"]["fit_status"].startswith("converged_")
    assert {"armcal_version", "input_sha256", "command"} <= set(d["provenance"])
    # rms_um is the paper's f for exactly the parameters and centres in the file
    c = read_calibration(cal)
    tips = c.model.tips(c.params, noisy_set.data.joints)
    centres = np.array([c.centres[lab] for lab in noisy_set.data.labels])
    radii = np.array([c.radii[lab] for lab in noisy_set.data.labels])
    f = np.sqrt(np.mean((np.linalg.norm(tips - centres, axis=1) - radii) ** 2))
    assert d["fit"]["rms_um"] == pytest.approx(f * 1e6, abs=1e-6)
    # predict with uncertainty
    joints = tmp_path / "joints.csv"
    write_joints_csv(joints, heldout_joints[:20])
    tips_csv = tmp_path / "tips.csv"
    code, _, err = run(["predict", "--calibration", cal, joints, "--out", tips_csv,
                        "--uncertainty"], capsys)
    assert code == 0, err
    rows = np.loadtxt(tips_csv, delimiter=",", skiprows=1)
    head = tips_csv.read_text().splitlines()[0]
    assert head == "x_mm,y_mm,z_mm,sx_um,sy_um,sz_um"
    np.testing.assert_allclose(rows[:, :3] / 1e3, c.model.tips(c.params, heldout_joints[:20]),
                               atol=1e-15)
    assert np.all((rows[:, 3:] > 0.01) & (rows[:, 3:] < 20))


def test_calibrate_warns_when_the_fit_did_not_converge(tmp_path, probes, capsys):
    cal = tmp_path / "cal.json"
    code, _, err = run(["calibrate", probes, "--model", "rpy", "--sphere-radius-mm", 12.5,
                        "--max-iterations", 1, "--out", cal], capsys)
    assert code == 0, err
    assert "NOT converged: iteration_cap" in err
    assert "warning: the fit did not converge (iteration_cap" in err
    assert json.loads(cal.read_text())["fit"]["converged"] is False
    code, _, err = run(["calibrate", probes, "--model", "rpy", "--sphere-radius-mm", 12.5,
                        "--out", tmp_path / "ok.json"], capsys)
    assert code == 0 and "(converged," in err and "warning" not in err


def test_calibration_file_round_trip_is_exact(tmp_path, probes, capsys):
    cal = tmp_path / "cal.json"
    assert run(["calibrate", probes, "--model", "poe", "--sphere-radius-mm", 12.5,
                "--out", cal, "--quiet"], capsys)[0] == 0
    c = read_calibration(cal)
    from armcal.calib.io.calibration import write_calibration

    cal2 = tmp_path / "cal2.json"
    write_calibration(cal2, c)
    c2 = read_calibration(cal2)
    assert np.array_equal(c.params * 1.0, c2.params)
    assert json.loads(cal.read_text())["parameters"] == json.loads(cal2.read_text())["parameters"]


def test_csv_round_trip_exact(tmp_path, noisy_set):
    path = tmp_path / "p.csv"
    write_probe_csv(path, noisy_set.data)
    back = read_probe_csv(path)
    assert list(back.labels) == list(noisy_set.data.labels)
    # mm <-> m conversion may differ by its last-bit rounding only: at most one ulp
    orig = noisy_set.data.joints
    assert np.all(np.abs(back.joints - orig) <= np.spacing(np.abs(orig)))


def test_identify_json(probes, capsys):
    code, out, err = run(["identify", probes, "--model", "rpy", "--sphere-radius-mm", 12.5,
                          "--json"], capsys)
    assert code == 0, err
    d = json.loads(out)
    assert (d["rank"], d["n_unknowns"]) == (21, 36)
    assert {"condition_number", "singular_values", "unidentifiable", "observability"} <= set(d)
    assert d["floor_at"] == "workspace" and d["floor_um"] is None  # no noise given


def test_free_fix_and_nominal_from_other_model(tmp_path, probes, capsys):
    cal = tmp_path / "dh.json"
    assert run(["calibrate", probes, "--model", "dh", "--sphere-radius-mm", 12.5,
                "--fix", "theta_0,d_0", "--out", cal, "--quiet"], capsys)[0] == 0
    c = read_calibration(cal)
    assert c.params[get_model("dh").index("theta_0")] == 0.0
    # a DH calibration as the start of an RPY calibration (converted)
    cal2 = tmp_path / "rpy.json"
    code, _, err = run(["calibrate", probes, "--model", "rpy", "--sphere-radius-mm", 12.5,
                        "--nominal", cal, "--out", cal2, "--quiet"], capsys)
    assert code == 0, err


def _bad(tmp_path, text):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    return p


GOOD_HEADER = "artifact,d0_mm,theta1_rad,theta2_rad,theta3_rad\n"


@pytest.mark.parametrize("content,needle", [
    ("artifact,d0_mm,theta1_rad,theta2_rad\nS,1,2,3\n", "missing column(s) theta3_rad"),
    (GOOD_HEADER + "S,1,2,x,4\n", "row 2, field theta2_rad: expected a number"),
    (GOOD_HEADER + "S,1,2,nan,4\n", "row 2, field theta2_rad: expected a finite number"),
    (GOOD_HEADER + "S,1,2\n", "row 2: 3 fields, expected 5"),
    (GOOD_HEADER + "S,1,0.1,0.2,0.3\nS,2,0.1,0.2,0.3\n", "label 'S' has 2 touches"),
    (GOOD_HEADER + "S,1,0.1,0.2,0.3\n" * 8, "they are (nearly) the same point"),
    ("", "empty file"),
    (GOOD_HEADER, "no data rows"),
])
def test_bad_probe_csv(tmp_path, capsys, content, needle):
    p = _bad(tmp_path, content)
    out = tmp_path / "cal.json"
    code, _, err = run(["calibrate", p, "--model", "rpy", "--sphere-radius-mm", 12.5,
                        "--out", out], capsys)
    assert code == 2
    assert needle in err and str(p) in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists() and list(tmp_path.glob(".cal.json*")) == []


@pytest.mark.parametrize("extra,needle", [
    (["--model", "hayati"], "unknown model 'hayati'"),
    (["--model", "rpy", "--method", "simplex"], "unknown method 'simplex'"),
    (["--model", "rpy", "--fix", "alpha_9"], "unknown parameter name 'alpha_9'"),
    (["--model", "rpy", "--loss", "cauchy"], "--loss: expected one of"),
    (["--model", "rpy", "--nominal", "/nonexistent/cal.json"], "cannot read file"),
])
def test_bad_options(tmp_path, probes, capsys, extra, needle):
    out = tmp_path / "cal.json"
    code, _, err = run(["calibrate", probes, "--sphere-radius-mm", 12.5, "--out", out,
                        *extra], capsys)
    assert code == 2, err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_bad_artifacts_and_unknown_label(tmp_path, probes, capsys):
    arts = tmp_path / "a.json"
    arts.write_text('{"spheres": {"S0": {"radius_mm": 12.5}}}')
    code, _, err = run(["calibrate", probes, "--model", "rpy", "--artifacts", arts,
                        "--out", tmp_path / "c.json"], capsys)
    assert code == 2 and "not described in" in err
    arts.write_text('{"spheres": {"S0": {"radius_mm": "big"}}}')
    code, _, err = run(["calibrate", probes, "--model", "rpy", "--artifacts", arts,
                        "--out", tmp_path / "c.json"], capsys)
    assert code == 2 and "spheres.S0.radius_mm" in err
    arts.write_text("{not json")
    code, _, err = run(["calibrate", probes, "--model", "rpy", "--artifacts", arts,
                        "--out", tmp_path / "c.json"], capsys)
    assert code == 2 and "not valid JSON" in err


def test_bad_calibration_file_for_predict(tmp_path, capsys):
    cal = tmp_path / "cal.json"
    cal.write_text('{"schema_version": 1, "model": "rpy", "parameters": [{}, {}, {}, {}]}')
    joints = tmp_path / "j.csv"
    joints.write_text("d0_mm,theta1_rad,theta2_rad,theta3_rad\n1,2,3,4\n")
    out = tmp_path / "t.csv"
    code, _, err = run(["predict", "--calibration", cal, joints, "--out", out], capsys)
    assert code == 2 and "parameters[0] lacks 'alpha_rad'" in err and not out.exists()


def test_console_script_exit_status(tmp_path):
    exe = Path(sys.executable).with_name("armcal")
    p = _bad(tmp_path, GOOD_HEADER + "S,1,2,x,4\n")
    r = subprocess.run([str(exe), "calibrate", str(p), "--model", "rpy",
                        "--sphere-radius-mm", "12.5", "--out", str(tmp_path / "c.json")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.startswith("armcal: error:")


def test_simulate_export_calibrate_iso_through_the_cli(tmp_path, capsys):
    """The simulator's verbs wired into armcal: rigid scenario, exact truth recovered."""
    from armcal.calib.problem.geometry import aligned_errors
    from armcal.scenarios.schema import load_scenario
    from armcal.sim import TrueArm, build_world

    mcap = tmp_path / "rigid.mcap"
    code, _, err = run(["simulate", "rigid", "--out", mcap, "--seed", 3], capsys)
    assert code == 0, err
    assert "armcal simulate: rigid seed 3" in err
    csv_path, truth = tmp_path / "p.csv", tmp_path / "t.json"
    assert run(["export", mcap, "--csv", csv_path, "--truth", truth], capsys)[0] == 0
    t = json.loads(truth.read_text())
    assert t["rpy_exact"] is True and t["schema_version"] == 1
    arts = tmp_path / "a.json"
    arts.write_text(json.dumps(t["artifacts_input"]))
    cal = tmp_path / "cal.json"
    for probes in (csv_path, mcap):  # CSV and MCAP inputs give the same calibration
        code, _, err = run(["calibrate", probes, "--model", "rpy", "--artifacts", arts,
                            "--out", cal, "--quiet"], capsys)
        assert code == 0, err
    c = read_calibration(cal)
    # an MCAP dataset knows its artifacts: no --artifacts needed, same result
    cal2 = tmp_path / "cal2.json"
    assert run(["calibrate", mcap, "--model", "rpy", "--out", cal2, "--quiet"], capsys)[0] == 0
    np.testing.assert_array_equal(read_calibration(cal2).params, c.params)
    arm = TrueArm(build_world(load_scenario("rigid"), 3))
    q = arm.random_joints(50, np.random.default_rng(0))
    err = aligned_errors(c.model.tips(c.params, q), arm.tip(q))
    assert np.sqrt(np.mean(err**2)) < 3e-6
    # the truth file is a calibration file: iso on the touches with it shows ~no size error
    code, out, err = run(["iso", csv_path, "--calibration", truth, "--artifacts", arts,
                          "--json"], capsys)
    assert code == 0, err
    iso = json.loads(out)
    assert all(abs(v["psize_um"]) < 5 for v in iso["spheres"].values())


def test_iso_needs_described_labels(tmp_path, probes, capsys):
    cal = tmp_path / "cal.json"
    assert run(["calibrate", probes, "--model", "rpy", "--sphere-radius-mm", 12.5,
                "--out", cal, "--quiet"], capsys)[0] == 0
    arts = tmp_path / "a.json"
    arts.write_text('{"spheres": {"S0": {"radius_mm": 12.5}}}')
    code, _, err = run(["iso", probes, "--calibration", cal, "--artifacts", arts], capsys)
    assert code == 2 and "not described" in err


def test_identify_floor_at_workspace_and_touches(probes, capsys):
    base = ["identify", probes, "--model", "rpy", "--sphere-radius-mm", 12.5, "--json",
            "--reading-noise-arcsec", 0.4, "--scale-noise-um", 0.3]
    code, out, err = run(base, capsys)
    assert code == 0, err
    w = json.loads(out)
    assert w["floor_at"] == "workspace" and w["floor_points"] == 300
    assert w["floor_um"] == pytest.approx(np.hypot(w["floor_param_um"], w["floor_reading_um"]))
    code, out, err = run(base + ["--floor-at", "touches"], capsys)
    t = json.loads(out)
    assert t["floor_at"] == "touches" and t["floor_points"] == 160
    assert t["floor_um"] != w["floor_um"]
    # a uniform per-residual sigma gives the parameter term only, and says so
    code, out, err = run(base[:6] + ["--noise-um", 1.0], capsys)
    assert code == 0, err
    assert "reading term not computed" in out
    code, _, err = run(base + ["--noise-um", 1.0], capsys)
    assert code == 2 and "one noise model" in err


def test_iso_refuses_identical_points_and_names_skipped_labels(tmp_path, capsys):
    from armcal.calib.io.data import ProbeData

    cal = EXAMPLE / "example_truth.json"
    q = np.tile([0.2, 0.3, 0.5, 0.7], (40, 1))
    csv = tmp_path / "same.csv"
    write_probe_csv(csv, ProbeData(np.array(["S1"] * 40, dtype=object), q))
    code, out, err = run(["iso", csv, "--calibration", cal, "--sphere-radius-mm", 12.5],
                         capsys)
    assert code == 2 and "'S1'" in err and "one point" in err and "PSize" not in out
    q2 = np.random.default_rng(1).uniform([0.1, -1, -1, -1], [0.3, 1, 1, 1], (3, 4))
    write_probe_csv(csv, ProbeData(np.array(["S2"] * 3, dtype=object), q2))
    code, out, err = run(["iso", csv, "--calibration", cal, "--sphere-radius-mm", 12.5],
                         capsys)
    assert code == 0 and "label 'S2' not evaluated: 3 touches" in err


def test_joints_csv_force_columns_round_trip(tmp_path):
    from armcal.calib.errors import ArmcalError
    from armcal.calib.io.joints import read_joints_csv

    q = np.random.default_rng(2).uniform(-1, 1, (5, 4))
    tips = np.random.default_rng(3).uniform(-0.5, 0.5, (5, 3))
    f = np.random.default_rng(4).normal(size=(5, 3))
    path = tmp_path / "h.csv"
    write_joints_csv(path, q, tips, f)
    assert path.read_text().splitlines()[0].endswith("true_z_mm,fx_n,fy_n,fz_n")
    q2, t2, f2 = read_joints_csv(path, true_tips=True, forces=True)
    assert np.array_equal(f2, f) and np.allclose(t2, tips, rtol=1e-15)
    assert np.allclose(read_joints_csv(path), q, rtol=1e-15, atol=0)
    write_joints_csv(path, q)
    assert not np.any(read_joints_csv(path, forces=True)[1])  # no columns: no load
    path.write_text("d0_mm,theta1_rad,theta2_rad,theta3_rad,fx_n\n1,2,3,4,5\n")
    with pytest.raises(ArmcalError, match="fy_n"):
        read_joints_csv(path, forces=True)
