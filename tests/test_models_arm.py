"""The MuJoCo arm against the kinematic convention, beam theory and trimesh mass properties."""

import mujoco
import numpy as np
import pytest

from armcal.calib import get_model
from armcal.models.arm import load_arm
from armcal.models.builder import ComplianceSpec, ProbeSpec, build_arm_spec
from armcal.models.encoder import ARCSEC, AngleEncoder
from armcal.models.geometry import TrueGeometry
from armcal.models.meshes import tube_mass
from armcal.scenarios.schema import builtin_scenarios, load_scenario
from armcal.sim.statics import ArmSolver
from armcal.sim.world import build_world

ARM = load_arm()
PROBE = ProbeSpec(0.002, 0.03, 0.00125)


def random_joints(rng, n):
    r = ARM.joint_ranges
    return rng.uniform(r[:, 0], r[:, 1], (n, 4))


def perturbed(rng, angle=1e-3, length=1e-3):
    kinds = np.array([p.kind == "angle" for p in get_model("rpy").parameters])
    return ARM.nominal_rpy + np.where(kinds, angle, length) * rng.standard_normal(24)


def test_rigid_mujoco_equals_rpy_fk():
    rng = np.random.default_rng(0)
    for _ in range(3):
        g = TrueGeometry(perturbed(rng))
        solver = ArmSolver(build_arm_spec(ARM, g, PROBE).compile())
        q = random_joints(rng, 50)
        mj = np.array([solver.rigid_tip(qi) for qi in q])
        fk = get_model("rpy").tips(g.rpy, q)
        assert np.max(np.abs(mj - fk)) * 1e3 <= 1e-9  # mm


def test_rigid_compliant_build_at_zero_deflection_equals_rpy_fk():
    rng = np.random.default_rng(1)
    g = TrueGeometry(perturbed(rng))
    spec = build_arm_spec(ARM, g, PROBE, ComplianceSpec(torsion=True, axial=True))
    solver = ArmSolver(spec.compile())
    assert solver.n_compliance == 3 * 4 + 3 * 2
    q = random_joints(rng, 30)
    mj = np.array([solver.rigid_tip(qi) for qi in q])
    assert np.max(np.abs(mj - get_model("rpy").tips(g.rpy, q))) * 1e3 <= 1e-9


def test_tilt_and_scale_mujoco_equals_rpy_plus_fk():
    rng = np.random.default_rng(2)
    g = TrueGeometry(perturbed(rng), tilt_x=3e-4, tilt_y=-5e-4, scale=2e-4)
    solver = ArmSolver(build_arm_spec(ARM, g, PROBE).compile())
    q = random_joints(rng, 50)  # ideal scale readings d0
    travel = q.copy()
    travel[:, 0] *= 1 + g.scale
    mj = np.array([solver.rigid_tip(qi) for qi in travel])
    fk = get_model("rpy+").tips(g.rpy_plus, q)
    assert np.max(np.abs(mj - fk)) * 1e3 <= 1e-9
    # and RPY cannot represent it: the same data differ from plain RPY by many micrometres
    assert np.max(np.abs(mj - get_model("rpy").tips(g.rpy, q))) > 1e-5


def _cantilever_solver(link: int):
    g = TrueGeometry(ARM.nominal_rpy)
    spec = build_arm_spec(ARM, g, PROBE, ComplianceSpec(links=(link,)), gravity=0.0)
    return ArmSolver(spec.compile())


@pytest.mark.parametrize("direction", ["x", "y"])
def test_one_compliant_link_matches_euler_bernoulli(direction):
    # link 3 is a cantilever from joint 3 to the probe centre; load the tip across the link
    solver = _cantilever_solver(3)
    q = np.array([0.2, 0.3, -0.4, 0.9])
    m, d = solver.m, solver.d
    solver.rigid_tip(q)
    j3 = d.xpos[m.body("link3").id].copy()
    tip = d.site_xpos[solver.site].copy()
    u = (tip - j3) / np.linalg.norm(tip - j3)
    a = np.cross(u, [0, 0, 1.0])
    a /= np.linalg.norm(a)
    n = a if direction == "x" else np.cross(u, a)
    f = 5.0
    eq = solver.equilibrium(q, f * n)
    defl = (eq.tip - tip) @ n
    lk = ARM.links[2]
    L = np.linalg.norm(tip - j3)
    expected = f * L**3 / (3 * lk.material.youngs_modulus * lk.second_moment)
    assert abs(defl / expected - 1) <= 0.01
    assert np.linalg.norm(eq.tip - tip - defl * n) <= 1e-3 * abs(defl)  # no side drift


def test_link1_end_load_matches_beam_theory_with_moment():
    # link 1 (horizontal) carries a vertical end force F at the probe: at its end the load is
    # F plus the moment F * lever; deflection and slope combine to the tip displacement.
    solver = _cantilever_solver(1)
    q = np.array([0.2, 0.0, 0.0, np.pi / 2])  # link 3 horizontal along -x... see below
    m, d = solver.m, solver.d
    tip = solver.rigid_tip(q)
    j1 = d.xpos[m.body("link1").id].copy()
    j2 = d.xpos[m.body("link2").id].copy()
    L = np.linalg.norm(j2 - j1)
    x = (j2 - j1) / L
    lever = (tip - j2) @ x  # tip beyond link 1's end, along the link
    f = np.array([0.0, 0.0, -10.0])
    eq = solver.equilibrium(q, f)
    lk = ARM.links[0]
    ei = lk.material.youngs_modulus * lk.second_moment
    F = 10.0
    M = F * lever
    w_end = F * L**3 / (3 * ei) + M * L**2 / (2 * ei)
    slope = F * L**2 / (2 * ei) + M * L / ei
    expected = w_end + slope * lever
    assert abs(-(eq.tip - tip)[2] / expected - 1) <= 0.01


def test_static_equilibrium_balances_mujoco_forces():
    w = build_world(load_scenario("compliant"))
    solver = ArmSolver(w.spec().compile())
    q = np.array([0.15, 0.4, -1.1, 1.5])
    force = np.array([0.1, -0.15, 0.05])
    eq = solver.equilibrium(q, force)
    m, d = solver.m, solver.d
    d.qpos[:] = 0
    d.qpos[solver.q_idx] = q
    d.qpos[solver.c_q] = eq.compliance
    d.qvel[:] = 0
    d.qfrc_applied[:] = 0
    mujoco.mj_forward(m, d)
    mujoco.mj_applyFT(
        m,
        d,
        force,
        np.zeros(3),
        d.site_xpos[solver.site],
        m.site_bodyid[solver.site],
        d.qfrc_applied,
    )
    mujoco.mj_forward(m, d)
    resid = d.qfrc_smooth[solver.c_v]
    assert np.max(np.abs(resid)) <= 1e-9 * np.max(np.abs(solver.k * eq.compliance))


def test_tip_compliance_is_realistic():
    # 1-5 um/N at the tip (metrology notes): check the compliant arm's force response
    w = build_world(load_scenario("compliant"))
    solver = ArmSolver(w.spec().compile())
    rng = np.random.default_rng(3)
    vals = []
    for q in random_joints(rng, 20):
        a = solver.equilibrium(q, np.zeros(3)).tip
        for n in np.eye(3):
            vals.append(np.linalg.norm(solver.equilibrium(q, n).tip - a))
    c = np.array(vals) * 1e6
    assert 0.2 < np.median(c) < 5.0, np.median(c)


def test_tube_mass_properties_match_analytic():
    ro, ri, L, rho = 0.025, 0.022, 0.35, 1600.0
    mp = tube_mass(ro, ri, [0, 0, 0], [L, 0, 0], rho)
    mass = rho * np.pi * (ro**2 - ri**2) * L
    i_axis = 0.5 * mass * (ro**2 + ri**2)
    i_trans = mass * (3 * (ro**2 + ri**2) + L**2) / 12
    assert abs(mp.mass / mass - 1) < 5e-4
    assert np.allclose(mp.com, [L / 2, 0, 0], atol=1e-9)
    assert np.allclose(np.diag(mp.inertia), [i_axis, i_trans, i_trans], rtol=5e-4)


def test_encoder_systematic_error_inverts_and_quantises():
    e = AngleEncoder(2**20, 0.0, (1, 3), (5 * ARCSEC, 1 * ARCSEC), (0.3, 1.2))
    theta = np.linspace(-3, 3, 101)
    r = e.read(theta, None)
    assert np.all(np.abs(r / e.step - np.round(r / e.step)) < 1e-6)
    exact = AngleEncoder(0, 0.0, e.harmonics, e.amplitudes, e.phases)
    assert np.max(np.abs(exact.true_from_reading(exact.read(theta, None)) - theta)) < 1e-15
    assert np.max(np.abs(r - theta)) > 3 * ARCSEC


@pytest.mark.parametrize("name", builtin_scenarios())
def test_shipped_scenes_compile_and_step_without_warnings(name):
    from armcal.sim import ChainWorld
    from armcal.sim import build_world as build_any_world

    w = build_any_world(load_scenario(name))
    for spec in (w.spec(with_artifacts=True), w.nominal_spec(with_artifacts=True)):
        m = spec.compile()
        d = mujoco.MjData(m)
        if isinstance(w, ChainWorld):  # an arm file: every joint off its zero
            for js, v in zip(w.arm.joints, w.arm.ranges.mean(1) + 0.3, strict=True):
                d.qpos[m.joint(js.name).qposadr[0]] = v
        else:
            d.qpos[m.joint("d0").qposadr[0]] = 0.2
            d.qpos[m.joint("theta3").qposadr[0]] = 1.0
        for _ in range(500):
            mujoco.mj_step(m, d)
        assert all(d.warning[i].number == 0 for i in range(len(d.warning))), name
        assert np.all(np.isfinite(d.qpos))


@pytest.mark.parametrize("harmonics", [(2, 3, 4), (2, 5), (3,)])
def test_every_harmonic_the_scenario_lists_is_simulated(harmonics):
    """The reading error of every angle encoder of a scenario has a component at each
    graduation harmonic it lists and at the eccentricity's first, and nowhere else
    (spectrum of the error over one turn)."""
    sc = load_scenario("complete").replace({"encoder": {
        "graduation_harmonics": list(harmonics), "graduation_arcsec": 1.0,
        "eccentricity_arcsec": 5.0}})
    theta = np.linspace(0.0, 2 * np.pi, 512, endpoint=False)
    for e in build_world(sc, 3).encoders.angles:
        amp = np.abs(np.fft.rfft(e.systematic(theta))) * 2 / len(theta) / ARCSEC
        present = {k for k in range(1, 20) if amp[k] > 1e-3}
        assert present == {1, *harmonics}, (present, amp[:8])
        assert amp[1] == pytest.approx(5.0, rel=1e-9)
