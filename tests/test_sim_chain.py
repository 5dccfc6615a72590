"""The simulator of any arm read from a file: MuJoCo against calib's FK of the true geometry,
each link's bending against Euler-Bernoulli, joint elasticity, the planner's postures, the
scenario keys per joint, datasets of N-joint arms."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.errors import ArmcalError
from armcal.models.builder import ProbeSpec
from armcal.models.chain.builder import ChainCompliance, build_chain_spec, link_ends
from armcal.models.chain.geometry import ChainErrors, true_arm
from armcal.models.chain.physics import BUILTIN_ARMS, load_chain_arm
from armcal.scenarios.schema import load_scenario
from armcal.sim.chain.statics import ChainSolver
from armcal.sim.chain.world import build_chain_world

ARMS = [a for a in BUILTIN_ARMS if a != "paper_arm"]
PROBE = ProbeSpec(0.003, 0.04, 0.002)


def random_errors(n: int, rng, angle=1e-3, length=1e-3) -> ChainErrors:
    return ChainErrors(length * rng.standard_normal((n, 3)), angle * rng.standard_normal((n, 3)),
                       angle * rng.standard_normal(n), np.zeros(n),
                       length * rng.standard_normal(3))


def joints_in_range(arm, rng, n):
    r = arm.ranges
    return rng.uniform(r[:, 0], r[:, 1], (n, arm.n_joints))


@pytest.mark.parametrize("name", ARMS)
def test_mujoco_fk_equals_calib_fk_of_the_true_geometry(name):
    """The rigid MuJoCo arm with injected errors (origins, zeros, tool) puts its probe site
    where calib's rpy model of the nominal arm, at the true parameters, puts the tool point
    (to 1e-9 mm), also when the compliance dofs exist (at zero)."""
    chain = load_chain_arm(name)
    rng = np.random.default_rng(7)
    true = true_arm(chain.arm, random_errors(chain.n_joints, rng))
    x_true = np.array(get_model("rpy", true).nominal_params)
    model = get_model("rpy", chain.arm)
    q = joints_in_range(chain.arm, rng, 60)
    n = chain.n_joints
    comp = ChainCompliance((True,) * n, tuple(0.0 if k == "prismatic" else 1e-5
                                              for k in chain.arm.joint_kinds), torsion=True)
    for compliance in (None, comp):
        solver = ChainSolver(build_chain_spec(chain, true, PROBE, compliance).compile(),
                             chain.arm.joint_names)
        mj = np.array([solver.rigid_tip(qi) for qi in q])
        assert np.max(np.abs(mj - model.tips(x_true, q))) * 1e3 <= 1e-9
    assert solver.n_compliance > 2 * n


def _bending_links(chain):
    ends = link_ends(chain.arm)
    return [j for j, lp in enumerate(chain.links)
            if lp.tube is not None and np.linalg.norm(ends[j]) > 0.05]


@pytest.mark.parametrize("name", ARMS)
def test_every_link_bends_as_euler_bernoulli(name):
    """One link compliant at a time, no gravity, a force on the probe: the link's end moves
    by F L^3/(3EI) + (M x u) L^2/(2EI) (F, M: force and moment at the end, normal to the link
    of direction u), within 1 %."""
    chain = load_chain_arm(name)
    rng = np.random.default_rng(3)
    n = chain.n_joints
    links = _bending_links(chain)
    assert links
    for j in links:
        bend = tuple(k == j for k in range(n))
        comp = ChainCompliance(bend, (0.0,) * n)
        m = build_chain_spec(chain, chain.arm, PROBE, comp, gravity=(0, 0, 0)).compile()
        solver = ChainSolver(m, chain.arm.joint_names)
        tube = chain.links[j].tube
        ei = tube.material.youngs_modulus * tube.second_moment
        for qi in joints_in_range(chain.arm, rng, 3):
            force = 20.0 * rng.standard_normal(3)
            eq = solver.equilibrium(qi, force)
            end_name = chain.arm.joint_names[j + 1] if j + 1 < n else None
            solver._pose(qi, eq.compliance)
            bent = (solver.d.xpos[m.body(end_name).id] if end_name
                    else solver.d.site_xpos[solver.site]).copy()
            tip = solver.d.site_xpos[solver.site].copy()
            solver._pose(qi, np.zeros(solver.n_compliance))
            rigid = (solver.d.xpos[m.body(end_name).id] if end_name
                     else solver.d.site_xpos[solver.site]).copy()
            start = solver.d.xpos[m.body(chain.arm.joint_names[j]).id]
            u = (rigid - start) / np.linalg.norm(rigid - start)
            L = float(np.linalg.norm(rigid - start))
            moment = np.cross(tip - bent, force)
            f_perp = force - (force @ u) * u
            m_perp = moment - (moment @ u) * u
            expect = L**3 / (3 * ei) * f_perp + L**2 / (2 * ei) * np.cross(m_perp, u)
            assert np.linalg.norm((bent - rigid) - expect) <= 0.01 * np.linalg.norm(expect), \
                (name, j)


def test_joint_elasticity_turns_by_elasticity_times_torque():
    """An elastic joint's hinge settles at c x (the torque about its axis) [rad]."""
    chain = load_chain_arm("ur5e")
    n = chain.n_joints
    c = np.array([lp.elasticity for lp in chain.links])
    comp = ChainCompliance((False,) * n, tuple(c))
    m = build_chain_spec(chain, chain.arm, PROBE, comp).compile()
    solver = ChainSolver(m, chain.arm.joint_names)
    rng = np.random.default_rng(5)
    q = joints_in_range(chain.arm, rng, 1)[0]
    force = np.array([10.0, 5.0, -30.0])
    eq = solver.equilibrium(q, force)
    solver._pose(q, eq.compliance)
    bias = np.zeros(m.nv)
    import mujoco

    mujoco.mj_rne(m, solver.d, 0, bias)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, solver.d, jac, None, solver.site)
    tau = jac.T @ force - bias
    for k, name in enumerate(chain.arm.joint_names):
        dof = m.joint(f"{name}_elastic").dofadr[0]
        qc = eq.compliance[list(solver.c_v).index(dof)]
        assert qc == pytest.approx(c[k] * tau[dof], rel=1e-9, abs=1e-15)
        if k < n - 1:  # the last joint's axis carries the probe: no torque about it
            assert abs(qc) > 1e-7


def test_planner_spreads_postures_over_the_redundancy():
    """Forty touches of one point of a sphere by the 7-axis arm: every posture feasible (the
    stylus within the largest shank angle of the normal, inside the ranges) and spread over
    the redundancy (the elbow swivel's angle varies by tens of degrees)."""
    sc = load_scenario("aacmm7")
    w = build_chain_world(sc)
    from armcal.sim.chain.probing import ChainProber
    from armcal.sim.probing import TouchTask

    prober = ChainProber(w)
    target, normal = np.array([0.7, 0.0, 0.1627]), np.array([0.0, 0.0, 1.0])
    postures, shank = [], np.radians(sc.probe.max_shank_angle_deg)
    for t in range(40):
        task = TouchTask(t, 0, t, "S1", "sphere", target, normal, shank)
        rec = prober.run(task)
        assert np.linalg.norm(rec.tip - target) < 1e-12
        p, u = w.nominal_arm().tips(rec.joints_true)
        assert -u @ normal >= np.cos(shank) - 1e-3
        postures.append(rec.joints_true)
    q = np.array(postures)
    r = w.arm.ranges
    assert np.all((q >= r[:, 0]) & (q <= r[:, 1]))
    assert np.degrees(np.std(q[:, 2])) > 20  # the upper-arm swivel (the elbow's angle)


def test_scenario_joint_tables_are_checked_against_the_arm():
    sc = load_scenario("aacmm7")
    ok = sc.replace({"errors": {"mode": "explicit", "joints": {"j3": {"zero_deg": 0.01},
                                                              "4": {"xyz_mm": [0.1, 0, 0]}},
                                "tool_mm": [0.0, 0.0, 0.05]}})
    w = build_chain_world(ok)
    assert w.errors.zeros[2] == pytest.approx(np.radians(0.01))
    assert w.errors.xyz[4, 0] == pytest.approx(1e-4)
    assert w.errors.tool[2] == pytest.approx(5e-5)
    bad = sc.replace({"errors": {"mode": "explicit", "joints": {"elbow": {"zero_deg": 0.01}}}})
    with pytest.raises(ArmcalError, match=r"errors\.joints\.elbow: no such joint"):
        build_chain_world(bad)
    with pytest.raises(ArmcalError, match=r"compliance\.links: the paper arm's"):
        build_chain_world(sc.replace({"compliance": {"enabled": True, "links": [1]}}))
    comp = build_chain_world(sc.replace({"compliance": {
        "enabled": True, "joints": {"j3": {"rigid": True}, "j5": {"elasticity_urad_per_nm": 3}}
    }})).compliance
    assert comp.bending[2] is False and comp.bending[4] is True
    assert comp.elasticity[4] == pytest.approx(3e-6)
    with pytest.raises(ArmcalError, match="not a built-in arm"):
        build_chain_world(sc.replace({"arm": "nosucharm"}))
    with pytest.raises(ArmcalError, match="column tilt is the paper arm's"):
        build_chain_world(sc.replace({"errors": {"column_tilt_deg": 0.01}}))


def test_dataset_of_an_n_joint_arm_round_trips(tmp_path):
    from armcal.sim import read_dataset, simulate_scenario, write_dataset

    sc = load_scenario("ur5e").replace({"artifacts": [
        {"name": "S1", "center_mm": [500.0, 0.0, 100.0], "plan": "random", "n_points": 6,
         "pole": [0.0, 0.0, 1.0], "cap_deg": 60.0}]})
    res = simulate_scenario(sc, workers=1)
    write_dataset(tmp_path / "d.mcap", res)
    ds = read_dataset(tmp_path / "d.mcap")
    assert ds.columns == tuple(f"{n}_rad" for n in res.world.arm.joint_names)
    assert ds.arm["sha256"] == res.world.arm.sha256 and ds.arm["source"] == "ur5e"
    assert np.max(np.abs(ds.measured - res.measured)) < 1e-15
    assert np.max(np.abs(ds.tips - res.tips)) < 1e-15
    assert ds.truth["rpy_exact"] and ds.truth["arm"]["name"] == "ur5e"
    two = simulate_scenario(sc, workers=2)
    assert np.array_equal(two.measured, res.measured)
