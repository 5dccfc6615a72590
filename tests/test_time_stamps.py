"""The touches' time stamps (``ProbeData.time_s``): the probe CSV's optional ``time_s`` column
(exact round trip, bad values refused in one line, old files unchanged), the simulator's MCAP
carrying them into the data, and the drift diagnostics regressing on them."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.analysis.diagnostics import diagnose, session_clock
from armcal.calib.errors import ArmcalError
from armcal.calib.io.data import ProbeData
from armcal.calib.io.probes import probe_csv_text, read_probe_csv, write_probe_csv
from armcal.calib.problem.artifacts import ArtifactSet
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.lm import levenberg_marquardt
from armcal.calib.units import ARCSEC
from armcal.cli import main
from armcal.models import joint_ranges, nominal_parameters
from armcal.sim.synthetic import DEFAULT_CENTRES, perturb, sphere_touches

HEADER = "artifact,d0_mm,theta1_rad,theta2_rad,theta3_rad"
SIGMA = np.array([1e-6, ARCSEC, ARCSEC, ARCSEC])  # reading noise: d0 [m], angles [rad]


def _data(n: int = 6, seed: int = 0, **optional) -> ProbeData:
    rng = np.random.default_rng(seed)
    labels = np.array(["S1", "S2"] * (n // 2), dtype=object)
    return ProbeData(labels, rng.normal(size=(n, 4)), "t", **optional)


# ----------------------------------------------------------------------------- probe CSV
def test_time_stamps_round_trip_exactly_through_the_probe_csv(tmp_path):
    rng = np.random.default_rng(1)
    t = np.concatenate([[0.0], np.cumsum(rng.exponential(7.3, 5))])  # irregular, not round
    t[-1] = 1.7e9 + 0.123456789  # an epoch time stamp keeps its digits too
    for extra in ({}, {"sigma": rng.uniform(1e-6, 3e-6, 6)},
                  {"measured": np.where(rng.random((6, 1)) < 0.5, np.nan,
                                        rng.normal(size=(6, 3)))}):
        data = _data(time_s=t, **extra)
        p = tmp_path / "p.csv"
        write_probe_csv(p, data)
        assert p.read_text().splitlines()[0].split(",").count("time_s") == 1
        back = read_probe_csv(p)
        assert np.array_equal(back.time_s, t)  # seconds in the file: no unit conversion
        for name in ("joints", "sigma", "measured"):  # through mm / um: to the last bit or so
            a, b = getattr(data, name), getattr(back, name)
            assert (a is None and b is None) or np.allclose(a, b, rtol=4e-16, atol=0,
                                                            equal_nan=True)


def test_a_file_without_time_stamps_reads_as_before(tmp_path):
    data = _data()
    text = probe_csv_text(data)
    assert text.splitlines()[0] == HEADER  # the writer adds nothing without time stamps
    p = tmp_path / "p.csv"
    p.write_text(text)
    back = read_probe_csv(p)
    assert back.time_s is None and np.array_equal(back.joints, data.joints)


@pytest.mark.parametrize(("cell", "needle"), [
    ("abc", "row 4, field time_s: expected a number, got 'abc'"),
    ("nan", "row 4, field time_s: expected a finite number"),
    ("", "row 4, field time_s: expected a number, got ''"),
    ("-5", "data row 3, field time_s: expected a time stamp >= 0 [s], got -5"),
])
def test_bad_time_stamps_are_refused_in_one_line(tmp_path, capsys, cell, needle):
    rows = [f"S{k % 2},{100 + k},0.1,{0.1 * k},0.3,{5.0 * k}" for k in range(8)]
    rows[2] = rows[2].rsplit(",", 1)[0] + "," + cell
    p = tmp_path / "p.csv"
    p.write_text("\n".join([HEADER + ",time_s", *rows]) + "\n")
    with pytest.raises(ArmcalError) as e:
        read_probe_csv(p)
    assert needle in str(e.value) and str(p) in str(e.value) and "\n" not in str(e.value)
    out = tmp_path / "cal.json"
    code = main(["calibrate", str(p), "--model", "rpy", "--sphere-radius-mm", "15.5",
                 "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err
    assert not out.exists()


def test_probe_data_checks_and_keeps_its_time_stamps():
    with pytest.raises(ArmcalError, match="time_s: expected 6 finite values >= 0"):
        _data(time_s=np.arange(5.0))
    with pytest.raises(ArmcalError, match="time_s: expected 6 finite values >= 0"):
        _data(time_s=[0, 1, 2, np.inf, 4, 5])
    d = _data(time_s=np.arange(6.0) * 5, sigma=np.full(6, 1e-6))
    sub = d.subset(d.labels == "S2", "odd rows")
    assert sub.source == "odd rows" and np.array_equal(sub.time_s, [5.0, 15.0, 25.0])
    assert np.array_equal(sub.joints, d.joints[1::2]) and np.array_equal(sub.sigma, d.sigma[:3])


def test_the_session_clock_is_elapsed_time_else_the_row_order():
    assert np.allclose(session_clock(_data(4)), [-1.0, -1 / 3, 1 / 3, 1.0], rtol=0, atol=1e-15)
    t = np.array([100.0, 105.0, 3700.0, 3705.0])  # an hour's pause after the second touch
    assert np.allclose(session_clock(_data(4, time_s=t)), 2 * (t - 100) / 3605 - 1,
                       rtol=0, atol=1e-15)


# ------------------------------------------------------------------------------ simulator
def test_a_simulated_thermal_dataset_carries_its_time_stamps_to_the_csv(tmp_path):
    from armcal.cli.sim_commands import export
    from armcal.scenarios.schema import load_scenario
    from armcal.sim import read_dataset, simulate_scenario, write_dataset

    sphere = {"pole": [-0.93, 0.0, 0.37], "cap_deg": 65, "plan": "random", "n_points": 6}
    sc = load_scenario("rigid").replace({
        "artifacts": [{"name": "S1", "center_mm": [300.0, 0.0, 100.0], **sphere},
                      {"name": "S2", "center_mm": [300.0, 0.0, 250.0], **sphere}],
        "thermal": {"enabled": True, "drift_k_per_h": 1.0, "touch_seconds": 4.0,
                    "placement_seconds": 100.0}})
    res = simulate_scenario(sc, 3)
    expect = [4.0 * k + 100.0 * (k >= 6) for k in range(12)]
    assert res.probes().time_s.tolist() == expect
    write_dataset(tmp_path / "d.mcap", res)
    assert read_dataset(tmp_path / "d.mcap").probes.time_s.tolist() == expect
    export(str(tmp_path / "d.mcap"), str(tmp_path / "d.csv"))
    assert read_probe_csv(tmp_path / "d.csv").time_s.tolist() == expect
    cold = simulate_scenario(sc.replace({"thermal": {"enabled": False}}), 3)
    assert cold.probes().time_s is None  # no thermal section: the file has no time stamps


# ---------------------------------------------------------------------------- diagnostics
@functools.cache
def _true_arm(arm: int):
    """(true parameters, touches of the four default spheres) of a rigid RPY arm drawn from
    ``arm``."""
    rng = np.random.default_rng(arm)
    true = perturb("rpy", nominal_parameters("rpy"), rng)
    return true, sphere_touches("rpy", true, DEFAULT_CENTRES, 0.0155, 24, rng, joint_ranges(),
                                angle_noise=0.0, d0_noise=0.0)


def _grown_readings(model, true, s, eps):
    """The readings of the arm of parameters ``true`` whose every length is (1 + eps_i) times
    its own at touch i, touching what the rigid arm touched at ``s.true_joints``: the rigid
    arm's tip is homogeneous in the lengths, so it must reach target / (1 + eps)."""
    target = model.tips(true, s.true_joints) / (1 + eps)[:, None]
    q = s.true_joints.copy()
    for _ in range(4):
        P, J = model.jacobian_joints(true, q)
        JJt = np.einsum("nki,nli->nkl", J, J)
        q += np.einsum("nki,nk->ni", J, np.linalg.solve(JJt, (target - P)[..., None])[..., 0])
    assert np.max(np.abs(model.tips(true, q) - target)) < 1e-12
    return q


def test_a_growth_across_a_long_pause_is_found_with_the_time_stamps():
    """Every sphere probed half in the morning, half four hours later (the file sorted by
    sphere, each sphere's touches in no time order), the arm 0.5 K warmer in the afternoon
    (aluminium, 23 ppm/K: 12 ppm). The step between the halves is the growth's whole
    signal: with the time stamps the drift test finds it in >= 18 of 20 cases and says it
    drifts with them; with the row order (time stamps ignored) it sees noise."""
    model, nominal = get_model("rpy"), nominal_parameters("rpy")
    timed = ordered = 0
    for seed in range(20):
        true, s = _true_arm(seed % 5)
        rng = np.random.default_rng(300 + seed)
        afternoon = np.zeros(len(s.data), bool)
        for lab in s.data.label_names():
            rows = np.flatnonzero(s.data.labels == lab)
            afternoon[rng.permutation(rows)[: len(rows) // 2]] = True
        t = 5.0 * np.arange(len(afternoon)) + 4 * 3600.0 * afternoon
        warm = 23.1e-6 * 0.5 * (t - t.mean()) / (4 * 3600.0)  # 0.5 K over the pause
        q = _grown_readings(model, true, s, warm) + SIGMA * rng.standard_normal((len(t), 4))
        arts = ArtifactSet.uniform_spheres(s.data.label_names(), 15.5)
        p = Problem(model, ProbeData(s.data.labels, q, "<test>", time_s=t), arts, nominal)
        u = levenberg_marquardt(p).u  # the fit does not use the time stamps
        d = diagnose(p, u, SIGMA, harmonics=4)
        timed += d.fired("drift")
        assert d.fired("drift") == any(
            w.startswith("residuals drift with the time stamps") for w in d.warnings)
        p = Problem(model, ProbeData(s.data.labels, q, "<test>"), arts, nominal)
        ordered += diagnose(p, u, SIGMA, harmonics=4).fired("drift")
    assert timed >= 18, timed
    assert ordered <= 4, ordered


def test_drift_on_time_stamps_keeps_its_level_in_span():
    """60 cases the model spans, probed sphere after sphere, 5 s a touch and after one touch
    in five a pause (exponential, mean 5 minutes): the drift family on the time stamps
    fires in <= 8 (Binomial(60, 0.05) exceeds 8 with probability 0.003)."""
    model, nominal = get_model("rpy"), nominal_parameters("rpy")
    fired = 0
    for seed in range(60):
        true, s = _true_arm(seed % 5)
        rng = np.random.default_rng(500 + seed)
        q = s.true_joints + SIGMA * rng.standard_normal(s.true_joints.shape)
        t = np.cumsum(5.0 + rng.exponential(300.0, len(q)) * (rng.random(len(q)) < 0.2))
        p = Problem(model, ProbeData(s.data.labels, q, "<test>", time_s=t),
                    ArtifactSet.uniform_spheres(s.data.label_names(), 15.5), nominal)
        fired += diagnose(p, levenberg_marquardt(p).u, SIGMA, harmonics=4).fired("drift")
    assert fired <= 8, fired


def test_the_growth_candidate_spans_a_column_and_links_of_two_materials():
    """On the 1P3R arm (a column) the growth candidate is the probe's displacement when the
    column (link 0's lengths and its travel) grows by a0 and the other links by a1, for any
    a0, a1 (a steel column, aluminium tubes: the simulator's thermal section); a uniform
    growth alone misses it by the difference."""
    from armcal.calib.analysis.diagnostics import drift_candidates
    from armcal.calib.analysis.residual_space import ResidualSpace

    model, nominal = get_model("rpy"), nominal_parameters("rpy")
    true, s = _true_arm(0)
    q = s.true_joints + SIGMA * np.random.default_rng(7).standard_normal(s.true_joints.shape)
    p = Problem(model, ProbeData(s.data.labels, q, "<test>"),
                ArtifactSet.uniform_spheres(s.data.label_names(), 15.5), nominal)
    space = ResidualSpace(p, levenberg_marquardt(p).u, SIGMA)
    growth = drift_candidates(space)[0]
    assert growth.subject == "growth" and growth.Xw.shape[1] == 2
    params = space.params[: model.n_params]
    a0, a1 = 11.5e-9, 23.1e-9  # a thousandth of a kelvin: linear to 1e-9
    grown = params.copy()
    for i, par in enumerate(model.parameters):
        if par.kind == "length":
            grown[i] *= 1 + (a0 if par.joint == 0 else a1)
    qg = q.copy()
    qg[:, 0] *= 1 + a0
    d = model.tips(grown, qg) - model.tips(params, q)  # (N, 3)
    t = session_clock(p.data)  # the candidates change linearly over the session
    X = space.whiten(space.touch_columns(d[:, :, None] * t[:, None, None]))[:, 0]
    for cols in (growth.Xw, growth.Xw[:, :1]):
        c, *_ = np.linalg.lstsq(cols, X, rcond=None)
        left = np.linalg.norm(X - cols @ c) / np.linalg.norm(X)
        assert (left < 1e-6) if cols.shape[1] == 2 else (left > 1e-3), left
