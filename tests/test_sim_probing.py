"""Probing: touches on their artifacts, equilibrium, determinism across workers, failures."""

import mujoco
import numpy as np
import pytest

from armcal.calib import ArmcalError, get_model
from armcal.scenarios.schema import load_scenario
from armcal.sim import TrueArm, build_world, simulate_scenario, true_tips
from armcal.sim.plans import cap_normals


@pytest.fixture(scope="module")
def complete():
    return simulate_scenario(load_scenario("complete"))


@pytest.fixture(scope="module")
def rigid():
    return simulate_scenario(load_scenario("rigid"))


def test_every_touch_lies_on_its_artifact(complete):
    w, r = complete.world, complete
    rb = w.probe.ball_radius
    worst = 0.0
    for s in w.layout.spheres:
        m = r.labels == s.label
        assert m.sum() > 0
        worst = max(
            worst, np.max(np.abs(np.linalg.norm(r.tips[m] - s.centre, axis=1) - (s.radius + rb)))
        )
    for p in w.layout.points:
        m = r.labels == p.label
        assert m.sum() == 10
        worst = max(worst, np.max(np.linalg.norm(r.tips[m] - p.point, axis=1)))
    assert worst * 1e3 <= 1e-6  # mm


def test_touch_tips_reproduced_by_true_arm_from_true_joints(complete):
    arm = TrueArm(complete.world)
    forces = np.array([t.force for t in complete.touches])
    tips = arm.tip(complete.joints_true[:30], forces[:30])
    assert np.max(np.abs(tips - complete.tips[:30])) <= 1e-12
    # without the probing force the tip moves by the force compliance only (< 5 um at 0.2 N)
    free = arm.tip(complete.joints_true[:30])
    assert 0 < np.max(np.linalg.norm(free - complete.tips[:30], axis=1)) < 5e-6


def test_rigid_tips_equal_rpy_fk_of_truth(rigid):
    fk = get_model("rpy").tips(rigid.world.geometry.rpy, rigid.joints_true)
    assert np.max(np.abs(fk - rigid.tips)) * 1e3 <= 1e-9
    assert np.all(rigid.deflections == 0)


def test_complete_tips_equal_rpy_plus_fk_plus_deflection(complete):
    g = complete.world.geometry
    fk = get_model("rpy+").tips(g.rpy_plus, complete.joints_true)
    assert np.max(np.abs(fk + complete.deflections - complete.tips)) <= 1e-12
    assert np.max(np.linalg.norm(complete.deflections, axis=1)) > 1e-6  # compliance is on


def test_measured_joints_within_encoder_errors(rigid):
    d = rigid.measured - rigid.joints_true
    assert np.max(np.abs(d[:, 1:])) < 2e-5  # quantisation + 0.1" noise
    assert np.max(np.abs(d[:, 0])) < 2e-6
    assert np.any(d != 0)


def test_touches_on_probed_sphere_have_no_gap(rigid):
    # mj_geomDistance between the probe ball and the artifact sphere at true joints
    w = rigid.world
    m = w.spec(with_artifacts=True).compile()
    d = mujoco.MjData(m)
    ball = m.geom("probe_ball").id
    for t in rigid.touches[::10]:
        d.qpos[:] = 0
        for n, v in zip(
            ("d0", "theta1", "theta2", "theta3"), (t.travel, *t.joints_true[1:]), strict=True
        ):
            d.qpos[m.joint(n).qposadr[0]] = v
        mujoco.mj_forward(m, d)
        fromto = np.zeros(6)
        gap = mujoco.mj_geomDistance(m, d, ball, m.geom(t.label).id, 0.01, fromto)
        assert abs(gap) < 1e-9


def test_redundancy_is_spread(rigid):
    q = rigid.joints_true
    assert np.ptp(q[:, 0]) > 0.1  # column heights over > 100 mm
    assert len(np.unique(np.sign(q[:, 3]))) == 2  # both theta3 branches used


def test_same_result_for_any_worker_count():
    sc = load_scenario("compliant").replace(
        {"artifacts": load_scenario("compliant").to_dict()["artifacts"][:2]}
    )
    a = simulate_scenario(sc, seed=11, workers=1)
    b = simulate_scenario(sc, seed=11, workers=2)
    assert np.array_equal(a.measured, b.measured)
    assert np.array_equal(a.tips, b.tips)
    c = simulate_scenario(sc, seed=12, workers=1)
    assert not np.array_equal(a.measured, c.measured)


def test_unreachable_placement_names_it():
    sc = load_scenario("paper")
    d = sc.to_dict()
    d["artifacts"][0]["center_mm"] = [900.0, 0.0, 100.0]
    d["artifacts"][0]["name"] = "far_sphere"
    with pytest.raises(ArmcalError, match="far_sphere.*unreachable"):
        simulate_scenario(sc.replace({"artifacts": d["artifacts"]}))


def test_true_tips_from_measured_joints_remove_encoder_systematics(complete):
    sc = complete.world.scenario
    tips = true_tips(
        sc,
        complete.world.seed,
        complete.measured[:10],
        np.array([t.force for t in complete.touches[:10]]),
    )
    # noise and quantisation remain: about 0.2" at 0.6 m ~ 1 um
    err = np.linalg.norm(tips - complete.tips[:10], axis=1)
    assert np.max(err) < 1e-5


def test_plans():
    iso = cap_normals("iso25", 0, [0, 0, 1.0], np.pi / 2)
    assert iso.shape == (25, 3) and np.allclose(np.linalg.norm(iso, axis=1), 1)
    assert np.isclose(iso[0] @ [0, 0, 1], 1) and np.allclose(iso[-8:, 2], 0, atol=1e-12)
    p40 = cap_normals("paper40", 0, [1.0, 0, 0], np.radians(60))
    assert p40.shape == (40, 3) and np.min(p40 @ [1, 0, 0]) >= np.cos(np.radians(60)) - 1e-12
    rnd = cap_normals("random", 30, [0, 1.0, 0], 0.5, np.random.default_rng(0))
    assert rnd.shape == (30, 3) and np.min(rnd @ [0, 1, 0]) >= np.cos(0.5) - 1e-12


def test_world_draws_are_seeded():
    sc = load_scenario("paper")
    a, b, c = build_world(sc, 1), build_world(sc, 1), build_world(sc, 2)
    assert np.array_equal(a.geometry.rpy, b.geometry.rpy)
    assert not np.array_equal(a.geometry.rpy, c.geometry.rpy)
    # Table 3 sizes: angle errors within 0.07 deg, lengths within 0.06 mm (uniform)
    delta = a.geometry.rpy - a.arm.nominal_rpy
    kinds = np.array([p.kind == "angle" for p in get_model("rpy").parameters])
    assert np.max(np.abs(delta[kinds])) <= np.radians(0.14)
    assert np.max(np.abs(delta[~kinds])) <= 0.12e-3


def test_probe_force_scatter():
    """[probe] force_scatter / force_angle_scatter_deg: none by default (exactly force_n
    along the normal, nothing drawn); with scatter, the magnitude's relative sd and the
    tilt's per-axis sd are the scenario's, and simulated touches carry it."""
    from armcal.sim.world import probe_forces

    sc = load_scenario("complete")
    w = build_world(sc, 2)
    n = cap_normals("random", 2000, np.array([0.0, 0.0, 1.0]), np.radians(60),
                    np.random.default_rng(1))
    rng = np.random.default_rng(5)
    assert np.array_equal(probe_forces(w, n, rng), w.force * n)
    assert rng.standard_normal() == np.random.default_rng(5).standard_normal()  # no draw
    w2 = build_world(sc.replace({"probe": {"force_scatter": 0.1,
                                           "force_angle_scatter_deg": 5.0}}), 2)
    f = probe_forces(w2, n, np.random.default_rng(6))
    size = np.linalg.norm(f, axis=1) / w2.force
    assert np.std(size) == pytest.approx(0.1, rel=0.1) and np.mean(size) == pytest.approx(
        1.0, abs=0.01)
    tilt = np.arccos(np.clip(np.einsum("ni,ni->n", f / np.linalg.norm(f, axis=1)[:, None],
                                       n), -1, 1))
    assert np.sqrt(np.mean(tilt**2)) == pytest.approx(np.sqrt(2) * np.radians(5.0), rel=0.1)
    res = simulate_scenario(w2.scenario, 2, workers=1)
    mags = np.linalg.norm([t.force for t in res.touches], axis=1)
    assert np.std(mags) > 0.05 * w2.force
    base = simulate_scenario(sc, 2, workers=1)
    assert np.allclose(np.linalg.norm([t.force for t in base.touches], axis=1), w.force)
