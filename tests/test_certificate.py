"""The certificate and what it rests on: the predicted point uncertainty against Monte Carlo
and against the true error of simulated arms (coverage), predict's frame, the ISO 14253-1
decision, SPEC.toml, and the page itself (strict HTML, offline)."""

from __future__ import annotations

import json
import re

import html5lib
import numpy as np
import pytest
from coverage_study import coverage, simulated_arm

from armcal.calib import get_model
from armcal.calib.analysis.points import alignment_map, reference_joints, rigid_generators
from armcal.calib.analysis.summary import calibration_from_result
from armcal.calib.errors import ArmcalError
from armcal.calib.io.probes import write_probe_csv
from armcal.calib.problem.geometry import aligned_errors, rigid_align
from armcal.cli import main
from armcal.cli.predict_commands import predict_tips
from armcal.evaluation.certificate.decision import NO_SPEC, decide, decide_one
from armcal.evaluation.certificate.spec import Spec, spec_from_dict
from armcal.models import joint_ranges, nominal_parameters
from armcal.sim.synthetic import ARCSEC, perturb, sphere_touches

#: the fast coverage check: arms, and the acceptance (wider than the slow test's 92-98 %:
#: 12 arms of 100 points, correlated within an arm)
FAST_ARMS, FAST_BOUND = range(1, 13), (0.88, 0.995)
SLOW_ARMS, SLOW_BOUND = range(1, 201), (0.92, 0.98)


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def repeated():
    """One true arm calibrated from 10 independent noisy data sets (1 arcsec, 1 um)."""
    truth = perturb("rpy", nominal_parameters("rpy"), np.random.default_rng(42))
    return truth, [simulated_arm(100 + k, truth, 1.0) for k in range(10)]


def _whitened_errors(truth, res, ref) -> np.ndarray:
    """The true tip error over the reference workspace (after the rigid alignment), stacked
    (3R,), in the principal directions of its predicted covariance (A C A') that carry 99 %
    of it, each divided by its predicted standard deviation: N(0, 1) each if C is right."""
    rpy = get_model("rpy")
    tips, J = rpy.jacobian_params(res.params, ref)
    A = (J - rigid_generators(tips) @ alignment_map(rpy, res.params, ref)).reshape(-1, J.shape[-1])
    w, E = np.linalg.eigh(res.covariance)
    U, s, _ = np.linalg.svd(A @ (E * np.sqrt(np.maximum(w, 0.0))), full_matrices=False)
    keep = np.cumsum(s**2) <= 0.99 * np.sum(s**2)
    keep[0] = True
    true = rpy.tips(truth, ref)
    R, t = rigid_align(true, tips)
    return U[:, keep].T @ (tips - (true @ R.T + t)).reshape(-1) / s[keep]


def test_point_uncertainty_matches_monte_carlo(repeated):
    """The predicted covariance of the workspace tips (after the rigid alignment) against
    Monte Carlo: the same arm calibrated from 10 independent data sets; the true errors in
    the predicted principal directions, whitened, have mean square 1 (about 70 values:
    within [0.6, 1.5]). The certificate's figures are built from it: rms = hypot(calibration
    part, reading part), and the reading noise estimated from the residuals is the 1 arcsec
    simulated."""
    truth, arms = repeated
    ref = reference_joints(joint_ranges())
    z = np.concatenate([_whitened_errors(truth, res, ref) for _, _, res in arms])
    assert len(z) >= 50
    assert 0.6 < np.mean(z**2) < 1.5, np.mean(z**2)
    for rec, _, _ in arms:
        pu = rec["point_uncertainty_um"]
        assert pu["rms"] == pytest.approx(np.hypot(pu["parameters_rms"], pu["reading_rms"]),
                                          rel=1e-9)
        assert pu["reading_noise"]["scale"] == pytest.approx(1.0, abs=0.2)
        assert pu["p95"] > pu["rms"]


def test_predict_uncertainty_is_that_of_tips_in_the_calibration_frame(repeated):
    """predict's tips are off the truth by a rigid motion far larger than their stated
    uncertainty (the frame is defined up to one: the file and predict say so); after the
    rigid alignment the error matches the stated standard deviations (pooled over 10 data
    sets), which are exactly the certificate's calibration part over the workspace."""
    truth, arms = repeated
    rpy, ref = get_model("rpy"), reference_joints(joint_ranges())
    raw, aligned, stated = [], [], []
    for rec, _, res in arms:
        cal = calibration_from_result(res, res.problem, joint_ranges(), {})
        assert cal.extra["frame"]["undetermined_rigid_motions"] == 6
        tips, sigma = predict_tips(cal, ref, np.zeros((len(ref), 3)), "cal", True)
        true = rpy.tips(truth, ref)
        raw.append(np.mean(np.sum((tips - true) ** 2, axis=1)))
        aligned.append(np.mean(aligned_errors(tips, true) ** 2))
        stated.append(np.mean(np.sum(sigma**2, axis=1)))
        assert np.sqrt(stated[-1]) * 1e6 == pytest.approx(
            rec["point_uncertainty_um"]["parameters_rms"], rel=1e-9)
    assert np.sqrt(np.mean(raw)) > 20 * np.sqrt(np.mean(stated))
    assert 0.5 < np.sqrt(np.mean(aligned) / np.mean(stated)) < 1.5  # 10 draws: see above


def test_predicted_p95_covers_the_true_error_fast():
    """Fresh measurements over the workspace of 12 simulated arms: the share within the
    certificate's p95 is 95 % within FAST_BOUND (slow test: 200 arms, 92-98 %)."""
    pooled, shares = coverage(FAST_ARMS)
    assert FAST_BOUND[0] <= pooled <= FAST_BOUND[1], (pooled, shares)


@pytest.mark.slow
def test_predicted_p95_covers_the_true_error_over_200_arms():
    """The target of issue 23: over 200 simulated arms the 95 % bound covers 92-98 %."""
    pooled, shares = coverage(SLOW_ARMS)
    assert SLOW_BOUND[0] <= pooled <= SLOW_BOUND[1], pooled


# ------------------------------------------------------------------ decision and spec
@pytest.mark.parametrize("value, U, result", [(7.9, 2.0, "conforms"), (8.0, 2.0, "conforms"),
                                              (8.1, 2.0, "not proven"),
                                              (12.0, 2.0, "not proven"),
                                              (12.1, 2.0, "does not conform"),
                                              (-8.0, 2.0, "conforms")])
def test_decision_rule_guard_band(value, U, result):
    """ISO 14253-1: conforms inside MPE - U, does not conform beyond MPE + U (MPE 10)."""
    r = decide_one(value, U, 10.0)
    assert r["result"] == result
    assert r["acceptance_limit_um"] == pytest.approx(10.0 - U)


def test_overall_decision():
    spec = Spec("s", {"psize": 10.0, "pform": 10.0}, 2.0, "s.toml")
    assert decide({"psize": (1.0, 1.0), "pform": (2.0, 1.0)}, spec)["overall"] == "conforms"
    assert decide({"psize": (1.0, 1.0)}, spec)["overall"] == "conformance not proven"
    assert decide({"psize": (1.0, 1.0), "pform": (20.0, 1.0)}, spec)["overall"] == \
        "does not conform"
    assert decide({}, None) == NO_SPEC


@pytest.mark.parametrize("d, needle", [
    ({}, "[mpe_um]"), ({"mpe_um": {}}, "[mpe_um]"),
    ({"mpe_um": {"psize": -1}}, "mpe_um.psize: expected a number > 0"),
    ({"mpe_um": {"psize": "10"}}, "mpe_um.psize"),
    ({"mpe_um": {"flatness": 3}}, "mpe_um.flatness: unknown figure"),
    ({"mpe_um": {"psize": 3}, "coverage_factor": 9}, "coverage_factor"),
    ({"mpe_um": {"psize": 3}, "mpe": 3}, "unknown key 'mpe'")])
def test_bad_spec_fields_are_named(d, needle):
    with pytest.raises(ArmcalError) as e:
        spec_from_dict(d, "spec.toml")
    assert needle in str(e.value) and "spec.toml" in str(e.value)
    assert "\n" not in str(e.value)


# ------------------------------------------------------------------ the command
@pytest.fixture(scope="module")
def iso_files(tmp_path_factory):
    """ISO test touches of the conftest truth arm: a 25-point sphere away from the
    calibration spheres, and its artifacts file."""
    d = tmp_path_factory.mktemp("iso")
    truth = perturb("rpy", nominal_parameters("rpy"), np.random.default_rng(42))
    s = sphere_touches("rpy", truth, np.array([[0.25, 0.0, 0.3]]), 0.0125, 25,
                       np.random.default_rng(5), joint_ranges(), angle_noise=ARCSEC,
                       labels=["psA"])
    write_probe_csv(d / "t.iso.csv", s.data)
    (d / "t.iso-artifacts.json").write_text(json.dumps({"spheres": {"psA": {
        "radius_mm": 12.5}}}))
    return d / "t.iso.csv"


def _calibrate(tmp_path, probes, capsys, *extra):
    cal = tmp_path / "cal.json"
    code, _, err = run(["calibrate", probes, "--model", "rpy", "--method", "lm",
                        "--sphere-radius-mm", 12.5, "--out", cal, "--quiet", *extra], capsys)
    assert code == 0, err
    return cal


def test_certificate_page_and_json(tmp_path, noisy_set, iso_files, capsys):
    probes = tmp_path / "p.csv"
    write_probe_csv(probes, noisy_set.data)
    cal = _calibrate(tmp_path, probes, capsys)
    spec = tmp_path / "spec.toml"
    spec.write_text('name = "lab"\n[mpe_um]\npsize = 10\npform = 15\neuni = 20\n'
                    'point_p95 = 30\n')
    html, js = tmp_path / "c.html", tmp_path / "c.json"
    code, _, err = run(["certificate", cal, "--out", html, "--json", js, "--mpe", spec,
                        "--iso", iso_files], capsys)
    assert code == 0, err
    c = json.loads(js.read_text())
    calib = json.loads(cal.read_text())
    assert c["point_uncertainty_um"]["rms"] == calib["point_uncertainty_um"]["rms"]
    assert 0 < c["point_uncertainty_um"]["rms"] < c["point_uncertainty_um"]["p95"] < 20
    figs = c["iso"]["figures"]
    assert set(figs) == {"psize", "pform"} and all(f["U_um"] > 0 for f in figs.values())
    d = c["decision"]
    assert d["figures"]["euni"]["result"] == "not measured"
    assert d["overall"] == "conformance not proven"
    assert d["figures"]["psize"]["acceptance_limit_um"] == pytest.approx(
        10 - figs["psize"]["U_um"])
    page = html.read_text()
    parser = html5lib.HTMLParser(strict=True)
    parser.parse(page)  # raises on any parse error
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", page)  # offline
    assert "<script" not in page and "NOT CONVERGED" not in page
    assert "MPE - U" in page and "ISO 14253-1" in page
    assert "calibration frame" in calib["frame"]["name"]


def test_certificate_without_spec_and_unconverged(tmp_path, noisy_set, capsys):
    probes = tmp_path / "p.csv"
    write_probe_csv(probes, noisy_set.data)
    cal = _calibrate(tmp_path, probes, capsys, "--max-iterations", 1)
    html, js = tmp_path / "c.html", tmp_path / "c.json"
    code, _, err = run(["certificate", cal, "--out", html, "--json", js], capsys)
    assert code == 0, err
    c = json.loads(js.read_text())
    assert c["decision"] == NO_SPEC and c["iso"] is None
    assert not c["fit"]["converged"] and "NOT CONVERGE" in c["warnings"][0]
    assert 'class="warn"' in html.read_text() and "WARNING" in err


def test_certificate_bad_spec_exits_2_and_writes_nothing(tmp_path, noisy_set, capsys):
    probes = tmp_path / "p.csv"
    write_probe_csv(probes, noisy_set.data)
    cal = _calibrate(tmp_path, probes, capsys)
    spec = tmp_path / "spec.toml"
    spec.write_text("[mpe_um]\npsize = 0\n")
    code, _, err = run(["certificate", cal, "--out", tmp_path / "c.html", "--mpe", spec],
                       capsys)
    assert code == 2 and "mpe_um.psize" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "c.html").exists()


def test_combinations_do_not_see_the_undetermined_directions(noisy_set):
    """Every identifiable combination is blind to the directions the data do not determine
    (T dp = 0 along each null direction), and the combinations and null directions together
    span the free parameters (k + null parameter rank = n_free)."""
    from armcal.calib import calibrate
    from armcal.calib.analysis.combinations import combination_rows
    from armcal.calib.analysis.summary import _null_parameters
    from armcal.calib.problem.artifacts import ArtifactSet
    from armcal.calib.problem.linearise import spectrum
    from armcal.calib.problem.residuals import Problem

    arts = ArtifactSet.uniform_spheres(noisy_set.data.label_names(), 12.5)
    res = calibrate(Problem(get_model("rpy"), noisy_set.data, arts,
                            nominal_parameters("rpy")), "lm")
    p = res.problem
    T, base = combination_rows(p, res.u)
    null = _null_parameters(p, spectrum(p, res.u).null)[np.flatnonzero(p.free)]
    scale = p.column_scales[: p.n_free]
    # in column-scaled units (mm, mrad): a combination moves by < 1e-6 per unit of a null step
    Ts = T * scale[None, :] / scale[base][:, None]
    assert np.max(np.abs(Ts @ (null / scale[:, None]))) < 1e-6
    assert len(base) + np.linalg.matrix_rank(null, tol=1e-9) == p.n_free


def test_certificate_iso_without_artifacts_is_refused(tmp_path, noisy_set, capsys):
    probes = tmp_path / "p.csv"
    write_probe_csv(probes, noisy_set.data)
    cal = _calibrate(tmp_path, probes, capsys)
    code, _, err = run(["certificate", cal, "--out", tmp_path / "c.html", "--iso", probes],
                       capsys)
    assert code == 2 and "--iso-artifacts" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "c.html").exists()
