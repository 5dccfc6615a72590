"""Calibration of any serial arm: recovery of known errors on a synthetic Panda (fixed
points and lengths between them, external instrument points with their registration, the
joint-elasticity term), and the command line on the shipped MUKCa data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.analysis.identify import base_parameter_mask
from armcal.calib.io.data import ProbeData
from armcal.calib.kinematics.arm import ArmDescription, JointSpec
from armcal.calib.problem.artifacts import ArtifactSet
from armcal.calib.problem.geometry import aligned_errors
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.calibrators import calibrate
from armcal.cli.main import main
from armcal.models.arms import load_arm
from armcal.sim.synthetic import perturb_model, point_touches

MUKCA = str(Path(__file__).resolve().parents[1] / "scenarios/data/mukca")
PANDA = f"{MUKCA}/urdf/panda.urdf"
#: sockets in pairs 50 mm apart (four tool positions) in the Panda's workspace [m]
SOCKETS = np.array([[0.5, 0.0, 0.2], [0.5, 0.05, 0.2], [0.4, -0.3, 0.1], [0.45, -0.3, 0.1],
                    [0.3, 0.4, 0.3], [0.3, 0.45, 0.3], [0.6, 0.2, 0.05], [0.6, 0.25, 0.05]])


@pytest.fixture(scope="module")
def panda():
    return load_arm(PANDA, "ball_link")


def _socket_problem(model, truth, rng, per=25, noise=0.0, sigma=None):
    s = point_touches(model, truth, SOCKETS, per, rng, model.arm.ranges, angle_noise=noise)
    labs = s.labels
    arts = ArtifactSet({}, tuple((labs[2 * i], labs[2 * i + 1], 0.05) for i in range(4)),
                       labs)
    data = s.data if sigma is None else ProbeData(s.data.labels, s.data.joints,
                                                  s.data.source, sigma)
    return Problem(model, data, arts, model.nominal_params)


def _workspace_error(model, arm, x, truth, seed=9):
    q = np.random.default_rng(seed).uniform(0.8 * arm.ranges[:, 0], 0.8 * arm.ranges[:, 1],
                                            (300, arm.n_joints))
    e = aligned_errors(model.tips(x, q), model.tips(truth, q))
    return float(np.sqrt(np.mean(e**2)))


def test_exact_recovery_on_a_synthetic_panda_from_ball_in_socket_data(panda):
    """No noise: every identifiable combination of the 45 rpy parameters is recovered (the
    aligned workspace error goes from ~1 mm to below 1 nm); the rest is left where LM
    started, and the rank rule says how many directions that is."""
    m = get_model("rpy", panda)
    rng = np.random.default_rng(0)
    truth = perturb_model(m, m.nominal_params, rng)
    p = _socket_problem(m, truth, rng)
    assert _workspace_error(m, panda, m.nominal_params, truth) > 3e-4
    res = calibrate(p, "lm")
    assert res.status == "converged" and res.rms < 1e-10
    assert _workspace_error(m, panda, res.params, truth) < 1e-9
    # the rank rule at the start: 17 singular values at rounding level (< 1e-15 x the
    # largest; the next is 1e-5): the base frame's 6 and 11 redundant parameter directions;
    # a base set of 45 - 17 = 28 parameters with the 24 socket coordinates
    from armcal.calib.analysis.identify import analyse

    rep = analyse(p)
    assert rep.rank == p.n_unknowns - 17
    s = rep.singular_values / rep.singular_values[0]
    assert s[rep.rank - 1] > 1e-6 and s[rep.rank] < 1e-14
    assert int(base_parameter_mask(p).sum()) == 28


def test_noisy_recovery_and_per_touch_sigma(panda):
    """Reading noise 2 urad (sigma given per touch): the aligned workspace error falls from
    ~1 mm to a few um, within 3 x the floor the covariance predicts."""
    m = get_model("rpy", panda)
    rng = np.random.default_rng(1)
    truth = perturb_model(m, m.nominal_params, rng)
    noise = 2e-6
    p = _socket_problem(m, truth, rng, per=30, noise=noise)
    sigma = np.full(len(p.data), 2e-6)
    pw = Problem(m, ProbeData(p.data.labels, p.data.joints, "w", sigma), p.artifacts,
                 m.nominal_params)
    nl = len(pw.length_values)  # residual order: lengths, then 3 per point touch
    assert np.allclose(pw.weights[:nl], 1 / 1e-6) and np.allclose(pw.weights[nl:], 1 / 2e-6)
    res = calibrate(pw, "lm")
    err = _workspace_error(m, panda, res.params, truth)
    assert err < 10e-6, err


def test_external_points_with_their_registration(panda):
    """A laser tracker in its own frame (rotated and moved): the registration is solved with
    the arm; without noise the arm's identifiable geometry is exact."""
    m = get_model("rpy", panda)
    rng = np.random.default_rng(2)
    truth = perturb_model(m, m.nominal_params, rng)
    q = rng.uniform(0.7 * panda.ranges[:, 0], 0.7 * panda.ranges[:, 1], (150, 7))
    a = np.radians([30.0, -20.0, 100.0])
    from armcal.calib.kinematics.arm import matrix_from_rpy

    R, t = matrix_from_rpy(a), np.array([1.5, -0.3, 0.8])
    meas = m.tips(truth, q) @ R.T + t
    data = ProbeData(np.array(["tracker"] * 150, dtype=object), q, "trk", None, meas)
    p = Problem(m, data, ArtifactSet(externals=("tracker",)), m.nominal_params)
    res = calibrate(p, "lm")
    assert res.rms < 1e-10
    Rf, tf = res.registrations["tracker"]
    assert _workspace_error(m, panda, res.params, truth) < 1e-9
    # the registration and base frame trade off; their product maps the arm exactly
    assert np.abs(m.tips(res.params, q) @ Rf.T + tf - meas).max() < 1e-9


def _massive(arm: ArmDescription) -> ArmDescription:
    """The arm with link masses (kg) and centres of mass (m) put in."""
    rng = np.random.default_rng(4)
    js = [JointSpec(j.name, j.kind, j.xyz, j.rpy, j.axis, j.lower, j.upper, m,
                    rng.uniform(-0.05, 0.05, 3))
          for j, m in zip(arm.joints, (4.0, 4.0, 3.0, 3.0, 2.0, 1.5, 1.0), strict=True)]
    return ArmDescription(arm.name, tuple(js), arm.tool_xyz, arm.tool_rpy, "<massive>", "x",
                          arm.tool_link)


@pytest.mark.parametrize("masses", [True, False])
def test_elastic_term_jacobians_match_finite_differences(panda, masses):
    arm = _massive(panda) if masses else panda
    m = get_model("rpy:elastic", arm)
    n_el = m.n_params - m.n_base
    assert n_el == (7 if masses else 3 * 28)  # a gain per joint, or 3 per joint and link
    rng = np.random.default_rng(3)
    x = m.nominal(m.base.nominal_params)
    x[m.n_base:] = 1e-5 * rng.normal(size=n_el) * (1 if not masses else 1e1)
    q = rng.uniform(-1, 1, (6, 7))
    P, Jp = m.jacobian_params(x, q)
    h = 1e-6
    for k in list(range(m.n_base - 3, m.n_params)):
        e = np.zeros(m.n_params)
        e[k] = h
        fd = (m.tips(x + e, q) - m.tips(x - e, q)) / (2 * h)
        assert np.abs(fd - Jp[..., k]).max() < 1e-8, m.parameters[k].name
    _, Jq = m.jacobian_joints(x, q)
    for j in range(7):
        e = np.zeros(7)
        e[j] = h
        fd = (m.tips(x, q + e) - m.tips(x, q - e)) / (2 * h)
        assert np.abs(fd - Jq[..., j]).max() < 1e-8


def test_elastic_gains_are_recovered_with_known_masses(panda):
    """True arm: nominal geometry errors and joint gains of 2-5 urad/(N m); the fit of
    rpy:elastic recovers the gains the data carry (joint 1, a vertical axis, carries no
    torque; the last joint's torque is tiny) and its workspace error beats plain rpy."""
    arm = _massive(panda)
    m = get_model("rpy:elastic", arm)
    rng = np.random.default_rng(5)
    x = m.nominal(perturb_model(m.base, m.base.nominal_params, rng))
    gains = np.array([0.0, 5.0, 4.0, 3.0, 2.0, 3.0, 0.0]) * 1e-6
    names = [p.name for p in m.parameters[m.n_base:]]
    x[m.n_base:] = [gains[int(n.split(".")[1][-1]) - 1] for n in names]
    p_true = point_touches(m, x, SOCKETS, 30, rng, arm.ranges, angle_noise=0.0)
    labs = p_true.labels
    arts = ArtifactSet({}, tuple((labs[2 * i], labs[2 * i + 1], 0.05) for i in range(4)),
                       labs)
    pe = Problem(m, p_true.data, arts, m.nominal(m.base.nominal_params))
    res = calibrate(pe, "lm", term_priors="none")
    got = res.params[m.n_base:]
    for name, g, want in zip(names, got, x[m.n_base:], strict=True):
        if name.split(".")[1] in ("panda_joint2", "panda_joint3", "panda_joint4"):
            assert abs(g - want) < 0.05e-6, (name, g, want)
    q = np.random.default_rng(6).uniform(0.8 * arm.ranges[:, 0], 0.8 * arm.ranges[:, 1],
                                         (200, 7))
    true_tips = m.tips(x, q)
    plain = calibrate(Problem(m.base, p_true.data, arts, m.base.nominal_params), "lm")
    e_el = np.sqrt(np.mean(aligned_errors(m.tips(res.params, q), true_tips) ** 2))
    e_plain = np.sqrt(np.mean(aligned_errors(m.base.tips(plain.params, q), true_tips) ** 2))
    assert e_el < 0.2 * e_plain, (e_el, e_plain)


@pytest.mark.parametrize("method", ["cmaes+lm", "nga+lm"])
def test_population_methods_and_hybrids_on_a_general_chain(panda, method):
    m = get_model("rpy", panda)
    rng = np.random.default_rng(7)
    truth = perturb_model(m, m.nominal_params, rng, angle_sigma=2e-4, length_sigma=5e-5)
    p = _socket_problem(m, truth, rng, per=12)
    free = base_parameter_mask(p)
    pf = Problem(m, p.data, p.artifacts, m.nominal_params, free)
    from armcal.calib.solvers.population import PopulationObjective

    obj = PopulationObjective(pf)
    f, u = obj.solve(pf.nominal[free][None])
    r = pf.raw_residuals(u[0])
    assert f[0] == pytest.approx(np.sqrt(np.mean(r**2)), rel=1e-12)  # lengths between points
    res = calibrate(pf, method, seed=1, max_iterations=5)
    assert res.rms < 1e-9


# ------------------------------------------------------------------ the command line
def test_mukca_from_import_to_export_round_trip(tmp_path, capsys):
    unit, out = f"{MUKCA}/data/panda_3", tmp_path
    probes, arts, cal = out / "p.csv", out / "a.json", out / "cal.json"
    arm = ["--arm", PANDA, "--tool-link", "ball_link"]
    assert main(["import", "mukca", unit, *arm, "--out", str(probes), "--artifacts",
                 str(arts)]) == 0
    a = json.loads(arts.read_text())
    assert len(a["points"]) == 12 and len(a["lengths"]) == 6
    assert a["lengths"][0]["length_mm"] == 50.0
    assert main(["calibrate", str(probes), *arm, "--model", "rpy", "--artifacts", str(arts),
                 "--out", str(cal), "--quiet"]) == 0
    d = json.loads(cal.read_text())
    assert d["arm"]["name"] == "panda" and set(d["parameters"]) == {
        *(f"panda_joint{i}" for i in range(1, 8)), "tool"}
    assert d["fit"]["status"] == "converged" and d["fit"]["rms_um"] < 500
    from armcal.calib.io.joints import write_joints_csv

    pa = load_arm(PANDA, "ball_link")
    q = np.random.default_rng(0).uniform(pa.ranges[:, 0], pa.ranges[:, 1], (40, 7))
    write_joints_csv(out / "j.csv", q, arm=pa)
    assert main(["export-model", str(cal), *arm, "--urdf", str(out / "c.urdf"), "--mjcf",
                 str(out / "c.xml")]) == 0
    tips = {}
    for name, c in (("json", cal), ("urdf", out / "c.urdf"), ("mjcf", out / "c.xml")):
        assert main(["predict", *arm, "--calibration", str(c), str(out / "j.csv"), "--out",
                     str(out / f"t_{name}.csv")]) == 0
        tips[name] = np.loadtxt(out / f"t_{name}.csv", delimiter=",", skiprows=1)
    assert np.abs(tips["urdf"] - tips["json"]).max() <= 1e-9  # mm
    assert np.abs(tips["mjcf"] - tips["json"]).max() <= 1e-9
    assert main(["iso", str(probes), "--calibration", str(cal), "--artifacts", str(arts),
                 "--out", str(out / "iso.json")]) == 0
    iso = json.loads((out / "iso.json").read_text())
    assert len(iso["lengths"]) == 6 and len(iso["points"]) == 12
    # --arm left out: the file's recorded arm is at hand
    assert main(["predict", "--calibration", str(cal), str(out / "j.csv"), "--out",
                 str(out / "t2.csv")]) == 0
    assert np.array_equal(np.loadtxt(out / "t2.csv", delimiter=",", skiprows=1), tips["json"])
    # the exported URDF keeps everything but the chain's origins
    src, new = open(PANDA).read(), (out / "c.urdf").read_text()
    assert new.count("<joint ") == src.count("<joint ") and "panda_finger_joint2" in new
    capsys.readouterr()
    other = f"{MUKCA}/calibrated_urdf/panda_3/panda_calibrated.urdf"
    assert main(["predict", "--arm", other, "--tool-link", "ball_link", "--calibration",
                 str(cal), str(out / "j.csv"), "--out", str(out / "t3.csv")]) == 2
    err = capsys.readouterr().err
    assert "a different arm file" in err and len(err.strip().splitlines()) == 1
    paper = str(Path(MUKCA).parents[1] / "models/data/paper_arm.toml")
    assert main(["predict", "--calibration", str(cal), str(out / "j.csv"), "--out",
                 str(out / "t4.csv"), "--arm", paper]) == 2


@pytest.mark.parametrize("slide", [False, True])
def test_compliance_on_a_general_arm_with_masses(panda, slide):
    """compliance bends every link of a general arm: its Jacobians (parameters and joints,
    the loads' lever arms held) match finite differences, and it needs the masses. (slide:
    joint 3 made prismatic: points beyond it move without turning.)"""
    from armcal.calib.errors import ArmcalError
    from armcal.calib.terms.loads import loads_of_arm

    arm = _massive(panda)
    if slide:
        js = list(arm.joints)
        j = js[2]
        js[2] = JointSpec(j.name, "prismatic", j.xyz, j.rpy, j.axis, -0.1, 0.1, j.mass, j.com)
        arm = ArmDescription("slide", tuple(js), arm.tool_xyz, arm.tool_rpy, "<slide>", "y",
                             arm.tool_link)
    m = get_model("rpy:compliance", arm)
    assert m.n_params - m.n_base == 3 * 7
    assert m.names[m.n_base] == "compliance.panda_joint1.bend_a"
    m = m.with_loads(loads_of_arm(arm))
    rng = np.random.default_rng(8)
    x = m.nominal(m.base.nominal_params)
    x[m.n_base:] = 2e-6 * rng.uniform(0.5, 1.5, m.n_params - m.n_base)
    q = rng.uniform(-1, 1, (5, 7))
    ref = x[: m.n_base]
    basis = m.basis(q, None, ref, derivative=True)
    P, Jp = m.jacobian_params(x, q, basis=basis)
    h = 1e-7
    for k in range(m.n_base, m.n_params):
        e = np.zeros(m.n_params)
        e[k] = h
        fd = (m.tips(x + e, q, basis=basis) - m.tips(x - e, q, basis=basis)) / (2 * h)
        assert np.abs(fd - Jp[..., k]).max() < 1e-8 * max(1.0, np.abs(Jp[..., k]).max()), \
            m.parameters[k].name
    _, Jq = m.jacobian_joints(x, q, basis=basis)
    for j in range(7):
        e = np.zeros(7)
        e[j] = 1e-6
        tp = m.tips(x, q + e, basis=m.basis(q + e, None, ref))
        tm = m.tips(x, q - e, basis=m.basis(q - e, None, ref))
        assert np.abs((tp - tm) / 2e-6 - Jq[..., j]).max() < 1e-8, j
    with pytest.raises(ArmcalError, match="needs every link's mass"):
        loads_of_arm(panda)


def test_encoder_harmonics_of_any_order_on_every_revolute_joint(panda):
    from armcal.calib.errors import ArmcalError

    m = get_model("poe:encoder12", panda)
    assert m.n_params - m.n_base == 7 * 2 * 12
    assert m.names[m.n_base: m.n_base + 2] == ["encoder.panda_joint1.a1",
                                                "encoder.panda_joint1.b1"]
    rng = np.random.default_rng(10)
    x = m.nominal(m.base.nominal_params)
    x[m.n_base:] = 1e-5 * rng.normal(size=m.n_params - m.n_base)
    q = rng.uniform(-1, 1, (4, 7))
    _, Jq = m.jacobian_joints(x, q)
    for j in range(7):
        e = np.zeros(7)
        e[j] = 1e-6
        fd = (m.tips(x, q + e) - m.tips(x, q - e)) / 2e-6
        assert np.abs(fd - Jq[..., j]).max() < 1e-8
    with pytest.raises(ArmcalError, match="valid terms"):
        get_model("rpy:encoder0", panda)
    with pytest.raises(ArmcalError, match="valid terms"):
        get_model("rpy:encoder65")  # the 1P3R arm: K = 1..64, the scenario schema's


def test_probe_csv_with_sigma_and_external_measurements_round_trips(tmp_path, panda):
    from armcal.calib.io.probes import read_probe_csv, write_probe_csv

    rng = np.random.default_rng(11)
    q = rng.uniform(-1, 1, (5, 7))
    meas = rng.normal(size=(5, 3))
    meas[:2] = np.nan  # rows that are not external measurements
    data = ProbeData(np.array(["P", "P", "T", "T", "T"], dtype=object), q, "x",
                     rng.uniform(1e-6, 1e-5, 5), meas)
    write_probe_csv(tmp_path / "p.csv", data, arm=panda)
    back = read_probe_csv(tmp_path / "p.csv", panda)
    assert np.array_equal(back.joints, data.joints) and list(back.labels) == list(data.labels)
    assert np.allclose(back.sigma, data.sigma, rtol=1e-15, atol=0)
    assert np.array_equal(np.isnan(back.measured), np.isnan(meas))
    assert np.allclose(back.measured[2:], meas[2:], rtol=1e-15, atol=0)


def test_calibration_file_of_an_arm_round_trips_with_a_registration(tmp_path, panda):
    from armcal.calib.errors import ArmcalError
    from armcal.calib.io.calibration import Calibration, read_calibration, write_calibration

    m = get_model("rpy:elastic", panda)
    x = m.nominal(m.base.nominal_params)
    x[m.n_base:] = np.linspace(-1e-5, 1e-5, m.n_params - m.n_base)
    R = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    cal = Calibration(m, x, points={"a/hole_0": np.array([0.5, 0.1, 0.2])},
                      registrations={"tracker": (R, np.array([1.0, 2.0, 3.0]))})
    write_calibration(tmp_path / "c.json", cal)
    back = read_calibration(tmp_path / "c.json", panda)
    assert back.model.name == "rpy:elastic" and np.allclose(back.params, x, rtol=1e-15)
    Rb, tb = back.registrations["tracker"]
    assert np.allclose(Rb, R, atol=1e-15) and np.allclose(tb, [1, 2, 3], atol=1e-15)
    with pytest.raises(ArmcalError, match="give --arm"):
        read_calibration(tmp_path / "c.json")


def test_block_path_equals_dense_path_on_a_general_chain(panda, monkeypatch):
    """Spheres on a 7-joint arm (general mdh): LM through the block (Schur) path gives the
    dense path's solution and rank."""
    from armcal.calib.problem import linearise
    from armcal.sim.synthetic import solve_ik_chain

    m = get_model("mdh", panda)
    rng = np.random.default_rng(12)
    truth = perturb_model(m, m.nominal_params, rng)
    labels, qs = [], []
    centres = rng.uniform([0.3, -0.4, 0.0], [0.6, 0.4, 0.4], (6, 3))
    for k, c in enumerate(centres):
        v = rng.normal(size=(60, 3))
        v /= np.linalg.norm(v, axis=1)[:, None]
        q0 = rng.uniform(0.3 * panda.ranges[:, 0], 0.3 * panda.ranges[:, 1], (60, 7))
        q, ok = solve_ik_chain(m, truth, c + 0.02 * v, q0, panda.ranges)
        qs.append(q[ok][:12])
        labels += [f"S{k}"] * len(qs[-1])
    data = ProbeData(np.array(labels, dtype=object), np.vstack(qs))
    p = Problem(m, data, ArtifactSet.uniform_spheres(data.label_names(), 20.0),
                m.nominal_params)
    dense = calibrate(p, "lm")
    monkeypatch.setattr(linearise, "BLOCK_MIN_LOCAL", 0)
    assert linearise.use_blocks(p)
    block = calibrate(p, "lm")
    assert dense.rms < 1e-9 and block.rms < 1e-9
    assert np.abs(block.params - dense.params).max() < 1e-9
    assert block.rank == dense.rank


def test_import_mukca_refuses_a_folder_without_positions_and_ragged_rows(tmp_path, capsys):
    out = ["--out", str(tmp_path / "p.csv"), "--artifacts", str(tmp_path / "a.json")]
    arm = ["--arm", PANDA, "--tool-link", "ball_link"]
    assert main(["import", "mukca", str(tmp_path), *arm, *out]) == 2
    assert "no tool position folder" in capsys.readouterr().err
    pos = tmp_path / "unit" / "front"
    pos.mkdir(parents=True)
    (pos / "hole_0.csv").write_text("0.1,0.2,0.3\n")
    (pos / "hole_1.csv").write_text(",".join(["0.1"] * 7) + "\n")
    assert main(["import", "mukca", str(tmp_path / "unit"), *arm, *out]) == 2
    err = capsys.readouterr().err
    assert "hole_0.csv: line 1: 3 values, expected 7" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "p.csv").exists()


def test_problem_jacobian_with_points_lengths_and_an_instrument_matches_differences(panda):
    """The residual Jacobian of a problem with fixed points, a length between two of them
    and external instrument points (registration angles away from zero) against central
    differences of the residuals."""
    m = get_model("dh", panda)
    rng = np.random.default_rng(13)
    q = rng.uniform(-1, 1, (30, 7))
    labels = np.array(["A"] * 10 + ["B"] * 10 + ["T"] * 10, dtype=object)
    meas = np.full((30, 3), np.nan)
    meas[20:] = rng.normal(size=(10, 3))
    data = ProbeData(labels, q, "mix", rng.uniform(1e-6, 3e-6, 30), meas)
    p = Problem(m, data, ArtifactSet({}, (("A", "B", 0.05),), ("A", "B"), externals=("T",)),
                m.nominal_params)
    u = p.initial() + 1e-3 * p.column_scales * rng.normal(size=p.n_unknowns)
    _, J = p.jacobian(u)
    h = 0.1 * p.column_scales  # 100 urad, 0.1 mm: rounding of the weighted residuals small
    for k in range(p.n_unknowns):
        e = np.zeros(p.n_unknowns)
        e[k] = h[k]
        fd = (p.residuals(u + e) - p.residuals(u - e)) / (2 * h[k])
        assert np.abs(fd - J[:, k]).max() <= 1e-6 * max(1.0, np.abs(J[:, k]).max()), \
            p.unknowns[k].name
