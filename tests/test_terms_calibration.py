"""Calibrating with error terms: recovery, no regression, the simulator's truth, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from armcal.calib import ArmcalError, calibrate, get_model
from armcal.calib.problem.artifacts import ArtifactSet, artifacts_from_dict
from armcal.calib.problem.geometry import aligned_errors
from armcal.calib.problem.residuals import Problem
from armcal.calib.terms.loads import Loads
from armcal.calib.units import ARCSEC
from armcal.models import joint_ranges, nominal_parameters
from armcal.models.loads import nominal_for_spec, nominal_loads
from armcal.sim.synthetic import sphere_touches

CENTRES = np.array([[0.30, -0.20, 0.10], [0.10, 0.35, 0.20], [-0.30, 0.10, 0.15],
                    [0.35, 0.25, 0.00], [-0.25, -0.30, 0.05], [0.0, -0.40, 0.25],
                    [-0.40, -0.05, -0.05], [0.45, -0.05, 0.25]])
RADIUS = 0.0125


def _rms_um(e):
    return float(np.sqrt(np.mean(e**2)) * 1e6)


def _heldout(model, params, truth_model, truth, n=300, seed=9):
    jr = joint_ranges()
    q = np.random.default_rng(seed).uniform(jr[:, 0], jr[:, 1], (n, 4))
    return _rms_um(aligned_errors(model.tips(params, q), truth_model.tips(truth, q)))


def _harmonic_arm(noise: float):
    m = get_model("rpy:encoder2")
    rng = np.random.default_rng(11)
    x = m.nominal(nominal_parameters("rpy"))
    x[: 24] += np.where([p.kind == "angle" for p in m.parameters[:24]], 5e-4, 1e-4) * \
        rng.standard_normal(24)
    for i in (1, 2, 3):
        for k, amp in ((1, 5.0), (2, 1.0)):
            for c in "ab":
                x[m.index(f"encoder.theta{i}.{c}{k}")] = amp * ARCSEC * rng.standard_normal()
    data = sphere_touches("rpy:encoder2", x, CENTRES, RADIUS, 40, rng, joint_ranges(),
                          angle_noise=noise * ARCSEC, d0_noise=noise * 1.5e-6)
    return m, x, data


@pytest.fixture(scope="module")
def harmonic_set():
    """8 spheres x 40 touches of an RPY arm whose encoders have 1st and 2nd harmonics."""
    return _harmonic_arm(0.0)


def test_priors_estimate_the_size_of_the_terms():
    """Type-II maximum likelihood finds the spread of the true coefficients per harmonic
    order and holds the column scale the arm does not have."""
    m, truth, s = _harmonic_arm(0.2)
    arts = ArtifactSet.uniform_spheres(s.data.label_names(), RADIUS * 1e3)
    res = calibrate(Problem(m, s.data, arts, m.nominal(nominal_parameters("rpy"))), "lm")
    groups = res.extra["term_priors"]["groups"]
    for k in (1, 2):
        coef = [truth[m.index(f"encoder.theta{i}.{c}{k}")] / ARCSEC for i in (1, 2, 3)
                for c in "ab"]
        rms = float(np.sqrt(np.mean(np.square(coef))))
        assert groups[f"encoder.harmonic{k}"]["tau_arcsec"] == pytest.approx(rms, rel=0.25)
    assert groups["encoder.scale"]["held"]
    assert _heldout(m, res.params, m, truth) < 1.0


@pytest.mark.parametrize("term_priors", ["auto", "none"])
def test_encoder_harmonics_are_recovered(harmonic_set, term_priors):
    m, truth, s = harmonic_set
    arts = ArtifactSet.uniform_spheres(s.data.label_names(), RADIUS * 1e3)
    res = calibrate(Problem(m, s.data, arts, m.nominal(nominal_parameters("rpy"))), "lm",
                    term_priors=term_priors)
    assert res.rms_um < 0.01
    assert _heldout(m, res.params, m, truth) < 0.05
    plain = calibrate(Problem(get_model("rpy"), s.data, arts, nominal_parameters("rpy")), "lm")
    assert _heldout(get_model("rpy"), plain.params, m, truth) > 20 * 0.05


def test_terms_the_data_do_not_show_are_held(noisy_set):
    """Rigid arm, exact encoders: every term group is held and the model predicts as its
    base (the `no regression` property)."""
    arts = ArtifactSet.uniform_spheres(noisy_set.data.label_names(), 12.5)
    plain = calibrate(Problem(get_model("rpy"), noisy_set.data, arts,
                              nominal_parameters("rpy")), "lm")
    model, x0 = nominal_for_spec("rpy:compliance,encoder4", nominal_loads(probe_force_n=0.0))
    res = calibrate(Problem(model, noisy_set.data, arts, x0), "lm")
    held = {g for g, v in res.extra["term_priors"]["groups"].items() if v["held"]}
    assert held == set(res.extra["term_priors"]["groups"])
    assert np.all(res.params[24:] == 0.0)
    m = get_model("rpy")
    t = noisy_set.true_params
    assert abs(_heldout(model, res.params, m, t) - _heldout(m, plain.params, m, t)) < 0.05


def test_population_methods_refuse_terms_and_hybrids_accept_them(harmonic_set):
    m, _, s = harmonic_set
    arts = ArtifactSet.uniform_spheres(s.data.label_names(), RADIUS * 1e3)
    p = Problem(m, s.data, arts, m.nominal(nominal_parameters("rpy")))
    with pytest.raises(ArmcalError, match="use lm or cmaes\\+lm"):
        calibrate(p, "cmaes")
    res = calibrate(p, "cmaes+lm", seed=1, max_iterations=15, population=12)
    assert res.model_name == "rpy:encoder2" and res.rms_um < 0.01


# --------------------------------------------------------------------- the simulator
@pytest.fixture(scope="module")
def compliant_world():
    from armcal.scenarios.schema import load_scenario
    from armcal.sim import build_world

    return build_world(load_scenario("complete"), 3)


def test_truth_is_expressed_in_the_calibrators_terms(compliant_world):
    from armcal.sim.truth import truth_dict

    d = truth_dict(compliant_world)
    t = d["true_terms"]
    assert t["model"] == "rpy+:compliance,encoder4"
    r = t["residual"]
    assert r["encoder_max_arcsec"] < 1e-3
    # the beam model with the simulated hinges' compliances and the true mass model: what
    # no geometry absorbs agrees to < 1 % of the configuration-dependent deflection
    assert r["compliance_rms_after_geometry_um"] < 0.01 * r["deflection_rms_after_geometry_um"]
    assert r["deflection_rms_after_geometry_um"] > 5.0
    link1 = t["terms"]["compliance"]["link1"]
    assert link1["bend_a_urad_per_n_m"] == link1["bend_b_urad_per_n_m"] > 0
    assert link1["torsion_urad_per_n_m"] > 10 * link1["bend_a_urad_per_n_m"]  # CFRP, G << E


def test_compliance_calibration_on_the_simulated_arm():
    """The compliant arm at stiffness x0.25 (MuJoCo): the compliance term takes the held-out
    error from tens of um to the level of the geometry alone on a rigid arm."""
    from armcal.scenarios.schema import load_scenario
    from armcal.sim import TrueArm, simulate_scenario

    sc = load_scenario("compliant").replace({"compliance.stiffness_scale": 0.25})
    res = simulate_scenario(sc, 2, workers=1)
    arts = artifacts_from_dict(res.truth()["artifacts_input"], "truth")
    arm = TrueArm(res.world)
    q = arm.random_joints(200, np.random.default_rng(4))
    true = arm.tip(q)
    out = {}
    for spec in ("rpy", "rpy:compliance"):
        loads = nominal_loads(probe_force_n=res.world.force)
        model, x0 = nominal_for_spec(spec, loads)
        r = calibrate(Problem(model, res.probes(), arts, x0), "lm")
        out[spec] = _rms_um(aligned_errors(model.tips(r.params, q), true))
    assert out["rpy"] > 10.0
    assert out["rpy:compliance"] < 3.0


# ---------------------------------------------------------------------------- the CLI
def test_cli_calibrate_predict_identify_with_terms(tmp_path, capsys):
    from armcal.calib.io.calibration import read_calibration
    from armcal.calib.io.joints import write_joints_csv
    from armcal.cli import main
    from armcal.cli.sim_commands import simulate

    mcap = tmp_path / "d.mcap"
    simulate("compliant", str(mcap), seed=1, progress=False)
    cal = tmp_path / "cal.json"
    argv = ["calibrate", str(mcap), "--model", "rpy:encoder,compliance", "--out", str(cal),
            "--quiet"]
    assert main(argv) == 0, capsys.readouterr().err
    d = json.loads(cal.read_text())
    assert d["model"] == "rpy:compliance,encoder2" and d["loads"]["probe_force_n"] == 0.2
    c = read_calibration(cal)
    jr = joint_ranges()
    q = np.random.default_rng(1).uniform(jr[:, 0], jr[:, 1], (5, 4))
    f = np.array([[0.0, 0.0, 2.0]] * 5)
    joints = tmp_path / "j.csv"
    write_joints_csv(joints, q, forces=f)
    tips = tmp_path / "t.csv"
    assert main(["predict", "--calibration", str(cal), str(joints), "--out", str(tips),
                 "--uncertainty"]) == 0
    rows = np.loadtxt(tips, delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows[:, :3] * 1e-3, c.model.tips(c.params, q, f), atol=1e-15)
    assert not np.allclose(rows[:, :3] * 1e-3, c.model.tips(c.params, q), atol=1e-9)
    capsys.readouterr()
    assert main(["identify", str(mcap), "--model", "rpy:compliance", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert "compliance.link1.bend_b" in rep["base_parameters"]
    assert main(["calibrate", str(mcap), "--model", "rpy:bogus", "--out",
                 str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "compliance" in err and "encoder" in err
    assert not (tmp_path / "x.json").exists()


def test_loads_need_a_probe_force(tmp_path, capsys):
    from armcal.cli import main

    probes = tmp_path / "p.csv"
    probes.write_text("artifact,d0_mm,theta1_rad,theta2_rad,theta3_rad\n"
                      + "".join(f"S,{100 + i},0.{i},0.2,0.3\n" for i in range(6)))
    code = main(["calibrate", str(probes), "--model", "rpy:compliance", "--sphere-radius-mm",
                 "12", "--out", str(tmp_path / "c.json")])
    assert code == 2 and "--probe-force-n" in capsys.readouterr().err


def test_mass_factors_scale_only_the_masses():
    loads = Loads([1, 2, 3, 4], np.ones((4, 3)), [0, 0, -9.81], 0.2)
    s = loads.with_mass_factors([1, 1.2, 1, 0.8])
    assert s.mass.tolist() == [1, 2.4, 3, 3.2] and np.array_equal(s.com, loads.com)


def test_suite_scores_terms_against_the_truth(tmp_path):
    """A suite case with terms: nominal from the nominal arm, loaded held-out points, the
    deflection field and encoder curves against TRUTH.true_terms, the mass sensitivity."""
    from armcal.evaluation.runs.runner import read_results, run_suite
    from armcal.evaluation.runs.suite import suite_from_dict

    spheres = [{"name": n, "center_mm": c, "pole": p, "cap_deg": 60.0, "plan": "random",
                "n_points": 20} for n, c, p in (
        ("S1", [300.0, 0.0, 100.0], [-0.93, 0.0, 0.37]),
        ("S2", [0.0, -380.0, 300.0], [0.0, 0.92, 0.39]),
        ("S3", [200.0, 300.0, -50.0], [-0.45, -0.62, 0.64]))]
    d = {"name": "t", "base": "compliant", "seeds": [1], "methods": ["lm"],
         "models": ["rpy", "rpy:encoder1,compliance"], "overrides": {"artifacts": spheres},
         "score": {"heldout": 20, "iso": False, "mass_sensitivity": True}}
    suite = suite_from_dict(d, "t.toml")
    assert [c.model for c in suite.cases] == ["rpy", "rpy:compliance,encoder1"]
    run_suite(suite, tmp_path / "r", progress=False)
    plain, terms = sorted(read_results(tmp_path / "r" / "results.jsonl"),
                          key=lambda r: r["model"])
    assert plain["status"] == terms["status"] == "ok", (plain.get("error"), terms.get("error"))
    for r in (plain, terms):
        assert np.isfinite(r["heldout_rms_um"]) and r["deflection_field_um"] > 1.0
    assert plain["deflection_error_um"] == pytest.approx(plain["deflection_field_um"])
    assert terms["deflection_error_um"] < 0.5 * terms["deflection_field_um"]
    assert terms["heldout_rms_um"] < plain["heldout_rms_um"]
    assert set(terms["mass_sensitivity_heldout_um"]) == {
        f"{w}x{f}" for w in ("link1", "link2", "link3", "all") for f in ("0.8", "1.2")}
    assert terms["floor_lsq_um"] >= 0.99 * terms["floor_um"]
    assert "compliance.link1.torsion" in terms["compliance_estimates"]


def test_harmonics_beyond_what_the_data_carry_are_refused(harmonic_set):
    """A Problem whose touches have fewer than 2K + 1 distinct readings of a joint refuses
    encoderK in one line; the same touches take the largest K they carry."""
    _, _, s = harmonic_set
    arts = ArtifactSet.uniform_spheres(s.data.label_names(), RADIUS * 1e3)
    nom = nominal_parameters("rpy")
    from armcal.calib.io.data import ProbeData
    from armcal.calib.terms.model import harmonics_supported

    q = s.data.joints.copy()
    q[:, 2] = np.round(q[:, 2], 1)  # theta2 on a 0.1 rad grid: few distinct readings
    data = ProbeData(s.data.labels, q, "coarse.csv")
    most = harmonics_supported(q)
    assert 1 <= most < 40
    m = get_model(f"rpy:encoder{most + 1}")
    with pytest.raises(ArmcalError) as e:
        Problem(m, data, arts, m.nominal(nom))
    assert "\n" not in str(e.value) and "coarse.csv" in str(e.value)
    assert f"encoder{most}" in str(e.value)
    m = get_model(f"rpy:encoder{most}")
    Problem(m, data, arts, m.nominal(nom))


def test_truth_carries_every_schema_harmonic():
    """Graduation harmonics above 8 (up to the schema's 64) are simulated and expressed
    exactly in the truth's encoderK model."""
    from armcal.scenarios.schema import load_scenario, scenario_from_dict
    from armcal.sim import build_world
    from armcal.sim.truth import truth_dict

    d = load_scenario("complete").to_dict()
    d["encoder"]["graduation_harmonics"] = [2, 9, 64]
    t = truth_dict(build_world(scenario_from_dict(d, "hi-harmonics"), 3))["true_terms"]
    assert t["model"] == "rpy+:compliance,encoder64"
    assert t["residual"]["encoder_max_arcsec"] < 5e-3  # first order: ~ k A^2
    coef = t["terms"]["encoder"]["theta2"]
    assert coef["a9_arcsec"] != 0.0 and coef["b64_arcsec"] != 0.0 and coef["a5_arcsec"] == 0.0


def test_tau_upper_is_where_the_likelihood_ratio_reaches_the_threshold():
    """tau_upper of every group: the profile likelihood (sigma profiled, the other groups
    at their estimates) is LR_THRESHOLD / 2 above its minimum there, unless at the range."""
    from armcal.calib.terms import priors as P

    m, _, s = _harmonic_arm(0.2)
    arts = ArtifactSet.uniform_spheres(s.data.label_names(), RADIUS * 1e3)
    res = calibrate(Problem(m, s.data, arts, m.nominal(nominal_parameters("rpy"))), "lm")
    prob = res.problem  # as solved: its priors
    pri = prob.priors
    geo = prob.geometric()
    u0 = prob.lift(geo, calibrate(geo, "lm").u)
    prob.set_priors(None)
    nll, gnames, units, s2_0 = P._linearised(prob, u0)
    prob.set_priors(pri)
    bounds = [(s2_0 - 30.0, s2_0 + 5.0)] + [tuple(np.log(P.TAU_RANGE))] * len(gnames)
    held = [k for k, g in enumerate(gnames) if pri.tau[g] == 0.0]
    best = np.array([np.log(pri.sigma**2)] + [np.log(max(pri.tau[g], 1e-30) / units[g][0])
                                               for g in gnames])
    for k, g in enumerate(gnames):
        others = [h for h in held if h != k]
        up = np.log(pri.tau_upper[g] / units[g][0])
        if up >= bounds[1][1] - 1e-9:
            continue
        p = best.copy()
        p[1 + k] = up
        at_up = P._profile_sigma(nll, p, others, bounds)
        grid = [P._profile_sigma(nll, np.r_[best[0], np.where(np.arange(len(gnames)) == k,
                                                              t, best[1:])], others, bounds)
                for t in np.linspace(bounds[1][0], up, 200)]
        low = min(min(grid), P._profile_sigma(nll, best, others + [k], bounds))
        assert 2 * (at_up - low) == pytest.approx(P.LR_THRESHOLD, abs=0.05), g
    assert res.extra["term_priors"]["groups"]["encoder.harmonic1"]["tau_upper_arcsec"] > \
        res.extra["term_priors"]["groups"]["encoder.harmonic1"]["tau_arcsec"]


def test_bias_response_is_the_refit_of_perturbed_readings():
    """E = M_d J - I of the estimator as used (calib/analysis/estimator.py): a change of the
    truth's harmonic a_k of joint i by delta moves the readings by delta cos(k theta) and the
    refit (priors held) by (E + I) e delta -- for a free and for a held group, compared where
    it matters, at aligned workspace points."""
    from armcal.calib.analysis.estimator import bias_response, estimator_map
    from armcal.calib.io.data import ProbeData
    from armcal.calib.solvers import lm
    from armcal.calib.terms import priors as P

    m, _, s = _harmonic_arm(0.2)
    arts = ArtifactSet.uniform_spheres(s.data.label_names(), RADIUS * 1e3)
    x0 = m.nominal(nominal_parameters("rpy"))
    res = calibrate(Problem(m, s.data, arts, x0), "lm")
    prob = res.problem  # as solved: its priors and gauge
    pri = prob.priors
    held = [g for g, t in pri.tau.items() if t == 0.0]
    idx, E = bias_response(prob, res.u, estimator_map(prob, res.u))
    nf = prob.n_free
    q = np.random.default_rng(5).uniform(joint_ranges()[:, 0], joint_ranges()[:, 1], (200, 4))
    names = [k.name for k in prob.unknowns[:nf]]
    assert "encoder.scale" in held and pri.tau["encoder.harmonic1"] > 0
    cases = [("encoder.theta2.a1", 1, 2), ("encoder.d0.scale", 0, 0)]
    orig = lm.estimate_priors
    lm.estimate_priors = lambda p, u: pri
    try:
        for name, k, i in cases:
            j = names.index(name)
            joints = s.data.joints.copy()
            if k:  # reading = theta + delta cos(k theta)
                delta = 0.5 * ARCSEC
                joints[:, i] += delta * np.cos(k * joints[:, i])
            else:  # travel = (1 + delta) reading
                delta = 50e-6
                joints[:, 0] /= 1.0 + delta
            pp = Problem(m, ProbeData(s.data.labels, joints, "perturbed"), arts, x0)
            moved = calibrate(pp, "lm").params - res.params
            pred = np.zeros(m.n_params)  # (E + I) e_j delta
            pred[prob.free] = (E[:, list(idx).index(j)] + np.eye(nf)[j]) * delta
            err = aligned_errors(m.tips(res.params + pred, q), m.tips(res.params + moved, q))
            size = aligned_errors(m.tips(res.params + pred, q), m.tips(res.params, q))
            assert _rms_um(err) < 0.05 * _rms_um(size) + 1e-4, (name, _rms_um(err),
                                                                 _rms_um(size))
    finally:
        lm.estimate_priors = orig
    assert P.LR_THRESHOLD == 2.71


@pytest.mark.parametrize("method", ["lm", "de+lm"])
def test_calibrating_never_changes_the_problem(harmonic_set, method):
    """The calibrators work on a copy: the problem given keeps its residual vector, priors,
    reference and gauge (a terms fit used to append its prior rows to it: 240 -> 252), so a
    second fit of the same problem gives the same result; the result carries the problem as
    solved, with the priors it used."""
    m, _, s = harmonic_set
    arts = ArtifactSet.uniform_spheres(s.data.label_names(), RADIUS * 1e3)
    p = Problem(m, s.data, arts, m.nominal(nominal_parameters("rpy")))
    u0 = p.initial()
    before = (p.residuals(u0).copy(), p.reference.copy(), p.gauge.copy(), p.priors)
    options = {"max_generations": 5, "popsize": 8} if method != "lm" else {}
    first = calibrate(p, method, seed=1, **options)
    after = (p.residuals(u0), p.reference, p.gauge, p.priors)
    assert after[0].shape == before[0].shape and np.array_equal(after[0], before[0])
    assert np.array_equal(after[1], before[1]) and np.array_equal(after[2], before[2])
    assert after[3] is None
    assert first.problem is not p and first.problem.priors is not None
    assert len(first.problem.residuals(first.u)) > len(p.residuals(first.u))  # prior rows
    again = calibrate(p, method, seed=1, **options)
    assert np.array_equal(again.params, first.params)
