"""Errors outside every model's span (docs/simulation.md): each simulated as its physics says."""

import json

import mujoco
import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.units import ARCSEC
from armcal.models.ballform import draw_ball_form, real_harmonics
from armcal.models.encoder import draw_encoders
from armcal.models.hysteresis import JointPlay, touch_paths
from armcal.models.thermal import time_stamps
from armcal.scenarios.schema import OPTIONAL_SECTIONS, load_scenario
from armcal.sim import build_world, simulate_scenario
from armcal.sim.statics import ArmSolver

ONE_SPHERE = {"artifacts": [{"name": "S1", "center_mm": [300.0, 0.0, 100.0],
                             "pole": [-0.93, 0.0, 0.37], "cap_deg": 65, "plan": "random",
                             "n_points": 12}]}
EXACT_ENCODERS = {"encoder": {"counts_per_rev": 0, "read_noise_arcsec": 0.0,
                              "column_resolution_um": 0.0, "column_noise_um": 0.0}}


def _scenario(**overrides):
    sc = load_scenario("rigid").replace({**ONE_SPHERE, **EXACT_ENCODERS})
    return sc.replace(overrides) if overrides else sc


def test_defaults_leave_scenarios_and_hashes_as_they_were():
    sc = load_scenario("complete")
    assert not set(OPTIONAL_SECTIONS) & set(sc.to_dict())
    explicit = sc.replace({name: {} for name in OPTIONAL_SECTIONS})
    assert explicit.to_dict() == sc.to_dict() and explicit.content_hash() == sc.content_hash()
    on = sc.replace({"backlash.revolute_arcsec": [1.0]})
    assert "backlash" in on.to_dict() and on.content_hash() != sc.content_hash()
    assert not build_world(sc, 1).outside_models


# ------------------------------------------------------------------------ graduation spectrum
def test_spectrum_amplitudes_decay_and_have_the_stated_rms():
    sc = load_scenario("complete").replace({"encoder_spectrum": {
        "rms_arcsec": [2.0], "min_harmonic": 2, "max_harmonic": 40, "decay": 1.0}})
    theta = np.linspace(-np.pi, np.pi, 4001)[:-1]
    rms2, amp = [], np.zeros(39)
    for seed in range(200):
        enc = draw_encoders(sc.encoder, np.random.default_rng(0), (sc.encoder_spectrum, [2.0] * 3),
                            np.random.default_rng(seed)).angles[0]
        ks = np.array(enc.harmonics)
        spec = ks >= 2
        spec[: len(sc.encoder.graduation_harmonics) + 1] = False  # eccentricity, explicit list
        e = sum(a * np.sin(k * theta + p) for k, a, p in zip(
            ks[spec], np.array(enc.amplitudes)[spec], np.array(enc.phases)[spec], strict=True))
        rms2.append(np.mean(e**2))
        amp += np.array(enc.amplitudes)[spec] ** 2
    assert np.sqrt(np.mean(rms2)) / ARCSEC == pytest.approx(2.0, rel=0.05)
    s = np.sqrt(amp / 200 / 2)  # per quadrature component
    k = np.arange(2, 41)
    slope = np.polyfit(np.log(k), np.log(s), 1)[0]
    assert slope == pytest.approx(-1.0, abs=0.1)


def test_spectrum_has_its_own_stream_and_the_truth_records_it():
    base = load_scenario("complete")
    sc = base.replace({"encoder_spectrum.rms_arcsec": [1.0]})
    a, b = build_world(base, 3).encoders.angles, build_world(sc, 3).encoders.angles
    for ea, eb in zip(a, b, strict=True):
        n = len(ea.harmonics)
        assert eb.harmonics[:n] == ea.harmonics and eb.amplitudes[:n] == ea.amplitudes
        assert max(eb.harmonics) == 32
    phys = json.loads(json.dumps(simulate_scenario(sc.replace(ONE_SPHERE), 3).truth()))
    assert max(phys["physical"]["encoders"]["angles"][0]["harmonics"]) == 32
    assert phys["true_terms"]["model"] == "rpy+:compliance,encoder32"  # its highest order


# -------------------------------------------------------------------------------- backlash
def test_play_operator_opposite_approaches_read_the_play_apart():
    h = 3 * ARCSEC
    play = JointPlay(np.array([h]))
    up = play.offsets([np.array([[-0.01], [0.2]])])[0, 0]
    down = play.offsets([np.array([[0.41], [0.2]])])[0, 0]
    assert up == pytest.approx(-h / 2, abs=1e-15) and down == pytest.approx(h / 2, abs=1e-15)
    assert down - up == pytest.approx(h, abs=1e-15)
    small = play.offsets([np.array([[0.2], [0.2 + h / 4]])])[0, 0]  # inside the play
    assert small == pytest.approx(-h / 4, abs=1e-15)


def test_backlash_in_the_simulated_readings():
    h = 2.0
    on = _scenario(backlash={"revolute_arcsec": [h], "prismatic_um": [0.5]})
    a, b = simulate_scenario(_scenario(), 4), simulate_scenario(on, 4)
    assert np.array_equal(a.joints_true, b.joints_true)  # the pose does not change
    off = b.measured - a.measured
    half = np.array([0.25e-6] + [0.5 * h * ARCSEC] * 3)
    assert np.all(np.abs(off) <= half * (1 + 1e-9))
    q = b.joints_true
    approach = np.array([t.approach for t in b.touches])
    # a joint whose approach (2 mm along the normal) moved it by more than the play reads
    # exactly half the play behind the direction it came from
    moved = approach * b.world.play.approach
    full = np.abs(moved[:, 1:]) > h * ARCSEC
    assert full.sum() > 20
    assert np.allclose(off[:, 1:][full], -np.sign(moved[:, 1:][full]) * half[1:].max(),
                       rtol=0, atol=1e-15)
    expected = b.world.play.offsets(touch_paths(q, approach, b.world.play.approach))
    assert np.allclose(off, expected, rtol=0, atol=1e-15)


# ------------------------------------------------------------------------------ temperature
def test_time_stamps_follow_the_plan():
    t = time_stamps(np.array([0, 0, 0, 1, 1, 2]), 5.0, 60.0)
    assert t.tolist() == [0.0, 5.0, 10.0, 75.0, 80.0, 145.0]


def test_thermal_expansion_is_alpha_dt_l():
    alpha, dt = 23.1e-6, 3.0
    sc = _scenario(thermal={"enabled": True, "expansion_ppm_per_k": [alpha * 1e6]},
                   errors={"mode": "none"})
    w = build_world(sc, 1)
    solver = ArmSolver(w.spec().compile())
    q = np.array([0.2, 0.4, -0.7, 1.1])
    p0 = solver.rigid_tip(q)
    solver.set_length_scales(w.thermal.scales(dt))
    travel = q.copy()
    travel[0] *= w.thermal.scales(dt)[0]
    p1 = solver.rigid_tip(travel)
    rpy = get_model("rpy")
    scaled = w.geometry.rpy.copy()
    for name in rpy.names:
        if name[:2] in ("dx", "dy", "dz"):
            scaled[rpy.index(name)] *= 1 + alpha * dt
    expect = rpy.tips(scaled, travel[None])[0]
    assert np.max(np.abs(p1 - expect)) < 1e-12  # 1e-9 mm
    # every length (the travel too) grows by alpha dT about the base origin, where frame 0
    # sits (no errors): the probe moves by alpha dT times its position vector
    assert np.max(np.abs((p1 - p0) - alpha * dt * p0)) < 1e-12
    solver.set_length_scales(np.ones(4))
    assert np.array_equal(solver.rigid_tip(q), p0)


def test_thermal_drift_in_a_session_and_its_time_stamps(tmp_path):
    from armcal.sim import read_dataset, write_dataset

    sc = _scenario(thermal={"enabled": True, "drift_k_per_h": 36.0, "touch_seconds": 1.0})
    res = simulate_scenario(sc, 2)
    times = np.array([t.time for t in res.touches])
    assert times.tolist() == list(range(12))
    from armcal.sim.probing import touch_tasks

    temps = np.array([t.temperature for t in touch_tasks(res.world)])
    assert np.allclose(temps, 0.01 * (times - 5.5), rtol=0, atol=1e-15)  # 36 K/h, 1 s a touch
    path = tmp_path / "d.mcap"
    write_dataset(path, res)
    assert np.array_equal(read_dataset(path).times, times)
    assert read_dataset(path).truth["physical"]["thermal"]["drift_k_per_h"] == 36.0


# -------------------------------------------------------------------------- stylus bending
def test_stylus_bends_as_an_euler_bernoulli_cantilever():
    sc = _scenario(stylus={"bending": True, "youngs_modulus_gpa": 200.0},
                   compliance={"gravity_m_s2": 0.0})
    w = build_world(sc, 1)
    m = w.spec().compile()
    solver = ArmSolver(m)
    q = np.array([0.2, 0.3, 0.5, 0.9])
    rigid = solver.rigid_tip(q)
    d = mujoco.MjData(m)
    d.qpos[:] = 0
    for name, v in zip(("d0", "theta1", "theta2", "theta3"), q, strict=True):
        d.qpos[m.joint(name).qposadr[0]] = v
    mujoco.mj_kinematics(m, d)
    stem = d.site_xpos[m.site("probe").id] - d.xpos[m.body("stylus").id]
    stem /= np.linalg.norm(stem)
    lateral = np.cross(stem, [0.0, 0.0, 1.0])
    lateral /= np.linalg.norm(lateral)
    force = 0.5 * lateral
    tip = solver.equilibrium(q, force).tip
    p = w.probe
    second = np.pi * (2 * p.stylus_radius) ** 4 / 64
    expect = 0.5 * p.stylus_length**3 / (3 * 200e9 * second)
    assert np.linalg.norm(tip - rigid) == pytest.approx(expect, rel=0.01)
    assert np.dot(tip - rigid, lateral) / np.linalg.norm(tip - rigid) > 0.9999
    assert w.stylus.tip_compliance(p) * 0.5 == pytest.approx(expect, rel=1e-12)


# ---------------------------------------------------------------------------- mount tilt
def test_mount_tilts_under_the_moment():
    k = 2e5
    sc = _scenario(mount={"tilt_stiffness_n_m_per_rad": [k]}, compliance={"gravity_m_s2": 0.0})
    w = build_world(sc, 1)
    solver = ArmSolver(w.spec().compile())
    q = np.array([0.2, 0.0, 0.0, np.pi / 2])
    rigid = solver.rigid_tip(q)
    force = np.array([0.0, 0.0, -10.0])
    eq = solver.equilibrium(q, force)
    lever = rigid - np.array([0.0, 0.0, w.mount.pivot_z])
    moment = np.cross(lever, force)  # about the pivot
    m = w.spec().compile()
    names = [m.joint(j).name for j in range(m.njnt) if m.jnt_stiffness[j] > 0]
    tilt = dict(zip(names, eq.compliance, strict=True))
    assert tilt["mount_tilt_x"] == pytest.approx(moment[0] / k, rel=1e-4, abs=1e-12)
    assert tilt["mount_tilt_y"] == pytest.approx(moment[1] / k, rel=1e-4)
    omega = np.array([tilt["mount_tilt_x"], tilt["mount_tilt_y"], 0.0])
    assert np.linalg.norm(eq.tip - rigid - np.cross(omega, lever)) < 1e-3 * np.linalg.norm(
        eq.tip - rigid)


# ------------------------------------------------------------------------------- ball form
def test_real_harmonics_are_orthonormal():
    rng = np.random.default_rng(0)
    v = rng.standard_normal((200000, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    Y = real_harmonics(v, (2, 3, 4))
    gram = 4 * np.pi * Y.T @ Y / len(v)
    assert np.max(np.abs(gram - np.eye(Y.shape[1]))) < 0.02


def test_ball_form_rms_and_the_touch_geometry():
    # mean of dr^2 over the sphere = sum c^2 / (4 pi) for orthonormal harmonics (above)
    ms = [np.sum(draw_ball_form(0.3e-6, (2, 3, 4), np.random.default_rng(s)).coefficients**2)
          / (4 * np.pi) for s in range(2000)]
    assert np.sqrt(np.mean(ms)) == pytest.approx(0.3e-6, rel=0.03)
    sc = _scenario(ball_form={"rms_um": 0.5})
    res = simulate_scenario(sc, 5)
    w = res.world
    s = w.layout.spheres[0]
    solver = ArmSolver(w.spec().compile())
    for t in res.touches:
        rot = solver.site_rotation(_travel(t), t.compliance)
        dr = w.ball_form.radius_error(rot.T @ -t.normal)
        dist = np.linalg.norm(t.tip - s.centre) - (s.radius + w.probe.ball_radius)
        assert dist == pytest.approx(float(dr), abs=1e-12)
    assert np.std([np.linalg.norm(t.tip - s.centre) for t in res.touches]) > 0.05e-6


def _travel(t):
    q = t.joints_true.copy()
    q[0] = t.travel
    return q
