"""The errors outside every model's span on an arm file (the 7-axis AACMM): each simulated as
its physics says, and the in-span dataset unchanged by their code paths."""

import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.units import ARCSEC
from armcal.models.hysteresis import touch_paths
from armcal.scenarios.schema import load_scenario
from armcal.sim import simulate_scenario
from armcal.sim.chain.statics import ChainSolver
from armcal.sim.chain.world import build_chain_world

ONE_SPHERE = {"artifacts": [{"name": "S1", "center_mm": [700.0, 0.0, 150.0],
                             "radius_mm": 12.7, "plan": "random", "n_points": 10,
                             "pole": [0.0, 0.0, 1.0], "cap_deg": 100.0}]}


def _scenario(**overrides):
    sc = load_scenario("aacmm7").replace(ONE_SPHERE)
    return sc.replace(overrides) if overrides else sc


def test_spectrum_on_every_angle_encoder_from_its_own_stream():
    base = _scenario()
    on = base.replace({"encoder_spectrum": {"rms_arcsec": [2.0], "min_harmonic": 9,
                                            "max_harmonic": 32}})
    w0, w1 = build_chain_world(base, 3), build_chain_world(on, 3)
    assert not w1.rpy_exact and w0.rpy_exact
    for e in w1.encoders.angles:
        assert e.harmonics == tuple(range(9, 33))
    # the expected mean square over a revolution is rms^2: over 7 encoders within a factor
    th = np.linspace(0, 2 * np.pi, 4096, endpoint=False)
    q = np.zeros((len(th), 7))
    ms = []
    for j in range(7):
        qj = q.copy()
        qj[:, j] = th
        ms.append(np.mean(w1.encoders.systematic(qj)[:, j] ** 2))
    assert 0.3 < np.sqrt(np.mean(ms)) / (2.0 * ARCSEC) < 1.7
    a, b = simulate_scenario(base, 3), simulate_scenario(on, 3)
    assert np.array_equal(a.joints_true, b.joints_true)  # the same postures and draws
    err = b.measured - a.measured  # noise and (no) quantisation cancel
    assert np.allclose(err, w1.encoders.systematic(b.joints_true), rtol=0, atol=1e-15)


def test_joint_play_in_the_chain_readings_and_held_out_set():
    h = 3.0
    on = _scenario(backlash={"revolute_arcsec": [h]})
    a, b = simulate_scenario(_scenario(), 4), simulate_scenario(on, 4)
    assert np.array_equal(a.joints_true, b.joints_true)
    off = b.measured - a.measured
    assert np.all(np.abs(off) <= 0.5 * h * ARCSEC * (1 + 1e-9))
    approach = np.array([t.approach for t in b.touches])
    expected = b.world.play.offsets(touch_paths(b.joints_true, approach, 2e-3))
    assert np.allclose(off, expected, rtol=0, atol=1e-15)
    assert np.mean(np.abs(off) > 0.49 * h * ARCSEC) > 0.3  # most joints moved through it
    # the approach: 1 m of probe travel along -normal, the minimum-norm joint change
    s = ChainSolver(b.world.spec().compile(), b.world.arm.joint_names)
    t = b.touches[0]
    q = t.joints_true + 1e-6 * t.approach
    moved = s.rigid_tip(q) - s.rigid_tip(t.joints_true)
    assert np.allclose(moved / 1e-6, -t.normal, atol=1e-4)
    from armcal.evaluation.scoring.heldout import heldout_set

    r0, tips0, _ = heldout_set(build_chain_world(_scenario(), 4), 20)
    r1, tips1, _ = heldout_set(build_chain_world(on, 4), 20)
    assert np.array_equal(tips0, tips1)
    assert 0 < np.max(np.abs(r1 - r0)) <= 0.5 * h * ARCSEC * (1 + 1e-9)


def test_thermal_expansion_of_the_chain_is_alpha_dt_l():
    alpha, dt = 23.1e-6, 3.0
    sc = _scenario(thermal={"enabled": True, "expansion_ppm_per_k": [alpha * 1e6]},
                   errors={"mode": "none"})
    w = build_chain_world(sc, 1)
    solver = ChainSolver(w.spec().compile(), w.arm.joint_names)
    rng = np.random.default_rng(0)
    lo, hi = np.array(w.arm.ranges).T
    for q in rng.uniform(lo, hi, (5, 7)):
        solver.set_length_scales(np.ones(8))
        p0 = solver.rigid_tip(q)
        solver.set_length_scales(w.thermal.scales(dt))
        p1 = solver.rigid_tip(q)
        # every length grows by alpha dT about the base origin: the probe moves by alpha dT
        # times its position vector; and it is the rpy FK of the scaled geometry
        assert np.max(np.abs((p1 - p0) - alpha * dt * p0)) < 1e-12
        model = get_model("rpy", w.arm)
        x = np.array(model.nominal_params, float)
        for i, name in enumerate(model.names):
            if name.split(".")[-1] in ("x", "y", "z"):
                x[i] *= 1 + alpha * dt
        assert np.max(np.abs(model.tips(x, q[None])[0] - p1)) < 1e-12


def test_thermal_drift_of_a_chain_session():
    sc = _scenario(thermal={"enabled": True, "drift_k_per_h": 36.0, "touch_seconds": 1.0,
                            "expansion_ppm_per_k": [23.1]})
    res = simulate_scenario(sc, 2)
    times = np.array([t.time for t in res.touches])
    assert times.tolist() == list(range(10))
    base = simulate_scenario(_scenario(), 2)
    # the true probe centres are the same targets; the arm's joints differ as it grows
    d = np.linalg.norm(res.joints_true - base.joints_true, axis=1)
    assert d[0] > 0 and d[-1] > 0 and abs(d[4] - d[5]) < max(d[0], d[-1])
    assert res.truth()["physical"]["thermal"]["drift_k_per_h"] == 36.0


def test_ball_form_moves_the_contact_and_stylus_and_mount_bend():
    on = _scenario(ball_form={"rms_um": 2.0, "degrees": [2, 3]})
    a, b = simulate_scenario(_scenario(), 5), simulate_scenario(on, 5)
    shift = np.linalg.norm(b.tips - a.tips, axis=1)  # the centre moves with the radius error
    assert 0 < np.max(shift) < 20e-6
    st = _scenario(stylus={"bending": True, "youngs_modulus_gpa": 200.0},
                   probe={"force_n": 0.5})
    w = build_chain_world(st, 1)
    p = w.probe
    solver = ChainSolver(w.spec().compile(), w.arm.joint_names)
    q = np.array([0.1, 0.4, 0.2, 1.0, -0.3, 0.8, 0.5])
    eq = solver.equilibrium(q, np.zeros(3))
    _, rot = solver.site_frame(eq.joints, eq.compliance)
    lateral = rot[:, 0]  # normal to the stylus (along the last link's z)
    tip = solver.equilibrium(q, 0.5 * lateral).tip
    second = np.pi * (2 * p.stylus_radius) ** 4 / 64
    expect = 0.5 * p.stylus_length**3 / (3 * 200e9 * second)
    assert np.linalg.norm(tip - eq.tip) == pytest.approx(expect, rel=0.01)
    k = 1e5
    mt = _scenario(mount={"tilt_stiffness_n_m_per_rad": [k]}, compliance={"gravity_m_s2": 0.0})
    w = build_chain_world(mt, 1)
    solver = ChainSolver(w.spec().compile(), w.arm.joint_names)
    f = np.array([0.0, 10.0, 0.0])
    eq = solver.equilibrium(q, f)
    rigid = solver.rigid_tip(q)
    # a force along y at height z tilts the mount about x by -F z / k: the tip moves by it
    # times the lever, to first order
    angle = -f[1] * rigid[2] / k
    expect = np.cross([angle, 0.0, 0.0], rigid)
    assert np.allclose(eq.tip - rigid, expect, rtol=0, atol=1e-3 * np.linalg.norm(expect))
