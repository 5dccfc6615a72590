"""What a file says in millimetres or arcseconds is that many 1e-3 m or pi / 648000 rad.

Round trips cannot show a conversion factor that is wrong the same way in both directions;
these tests read what armcal writes with Python's own csv/json and compare with the SI values
using constants of their own (``MM``, ``ARCSEC_RAD``), never armcal's."""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.io.calibration import Calibration
from armcal.calib.io.data import ProbeData
from armcal.calib.io.joints import write_joints_csv
from armcal.calib.io.probes import probe_csv_text, read_probe_csv
from armcal.calib.problem.artifacts import artifacts_from_dict
from armcal.calib.units import ARCSEC
from armcal.models import nominal_parameters

MM = 1e-3  # m
ARCSEC_RAD = math.pi / 648000.0  # 360 * 3600 arcseconds are 2 pi rad


def test_an_arcsecond_is_its_definition():
    assert ARCSEC == pytest.approx(ARCSEC_RAD, rel=1e-15)


def test_probe_csv_carries_millimetres_and_radians(tmp_path):
    joints = np.array([[0.25, 0.5, -1.25, 2.0], [-0.125, 1.0, 0.25, -0.5]])
    text = probe_csv_text(ProbeData(np.array(["S1", "S1"], dtype=object), joints, "t"))
    rows = list(csv.DictReader(io.StringIO(text)))
    got = np.array([[float(r[k]) for k in ("d0_mm", "theta1_rad", "theta2_rad", "theta3_rad")]
                    for r in rows])
    assert np.allclose(got[:, 0] * MM, joints[:, 0], rtol=1e-15, atol=0)
    assert np.allclose(got[:, 1:], joints[:, 1:], rtol=1e-15, atol=0)
    p = tmp_path / "p.csv"
    p.write_text("artifact,d0_mm,theta1_rad,theta2_rad,theta3_rad\nS1,250,0.5,-1.25,2\n")
    assert read_probe_csv(p).joints[0] == pytest.approx([250 * MM, 0.5, -1.25, 2.0], rel=1e-15)


def test_joints_csv_true_tips_are_millimetres(tmp_path):
    q = np.array([[0.1, 0.2, 0.3, 0.4]])
    tips = np.array([[0.3, -0.2, 0.125]])
    write_joints_csv(tmp_path / "j.csv", q, tips)
    row = next(csv.DictReader((tmp_path / "j.csv").open()))
    assert float(row["d0_mm"]) * MM == pytest.approx(0.1, rel=1e-15)
    xyz = [float(v) for k, v in row.items() if k.endswith("_mm") and k != "d0_mm"]
    assert np.allclose(np.array(xyz) * MM, tips[0], rtol=1e-15, atol=0)


def test_calibration_file_lengths_angles_and_harmonics():
    """The calibration file: lengths in mm, angles in rad, encoder harmonics in arcsec,
    centres and radii in mm."""
    m = get_model("rpy:encoder1")
    x = m.nominal(nominal_parameters("rpy"))
    x[m.index("encoder.theta2.a1")] = 3e-5
    cal = Calibration(m, x, {"S1": np.array([0.3, -0.1, 0.2])}, {"S1": 0.0125})
    d = json.loads(json.dumps(cal.to_dict()))
    rpy = get_model("rpy")
    for p, v in zip(rpy.parameters, x[: rpy.n_params], strict=True):
        assert p.key.endswith("_mm" if p.kind == "length" else "_rad")
        unit = MM if p.kind == "length" else 1.0
        assert d["parameters"][p.joint][p.key] * unit == pytest.approx(v, rel=1e-14, abs=1e-300)
    harmonics = [v for v in _numbers(d["terms"]) if v]
    assert len(harmonics) == 1 and harmonics[0] * ARCSEC_RAD == pytest.approx(3e-5, rel=1e-12)
    a = d["artifacts"]["S1"]
    assert np.allclose(np.array(a["center_mm"]) * MM, [0.3, -0.1, 0.2], rtol=1e-15, atol=0)
    assert a["radius_mm"] * MM == pytest.approx(0.0125, rel=1e-15)


def _numbers(obj):
    if isinstance(obj, dict):
        return [v for x in obj.values() for v in _numbers(x)]
    if isinstance(obj, list):
        return [v for x in obj for v in _numbers(x)]
    return [obj] if isinstance(obj, int | float) and not isinstance(obj, bool) else []


def test_artifacts_file_radii_and_lengths_are_millimetres():
    arts = artifacts_from_dict({"spheres": {"A": {"radius_mm": 12.5}, "B": {"radius_mm": 9.5}},
                                "lengths": [{"a": "A", "b": "B", "length_mm": 300.0}]}, "t")
    assert arts.spheres["A"] == pytest.approx(12.5 * MM, rel=1e-15)
    assert arts.lengths[0][2] == pytest.approx(300.0 * MM, rel=1e-15)


def test_scenario_units_reach_the_simulator_in_si():
    """Scenario files: *_mm are millimetres, *_arcsec arcseconds, *_ppm parts per million."""
    from armcal.scenarios.schema import load_scenario
    from armcal.sim import build_world

    sc = load_scenario("complete").replace({"encoder": {"read_noise_arcsec": 0.5,
                                                        "column_noise_um": 2.0}})
    w = build_world(sc, 1)
    assert w.encoders.angles[0].noise == pytest.approx(0.5 * ARCSEC_RAD, rel=1e-15)
    assert w.encoders.column.noise == pytest.approx(2.0e-6, rel=1e-15)
    assert w.probe.ball_radius == pytest.approx(sc.probe.ball_radius_mm * MM, rel=1e-15)
    s1 = next(s for s in w.layout.spheres if s.label == "S1")
    assert np.allclose(s1.centre, np.array(sc.artifacts[0].center_mm) * MM, rtol=0,
                       atol=1e-15)
