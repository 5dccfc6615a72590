"""The held-out set is measured as a real point is: the true probe centres are those of the
true arm pushed by the probing force (docs/suites.md, "Held-out set")."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.evaluation.scoring.heldout import heldout_set, stream
from armcal.scenarios.schema import load_scenario
from armcal.sim import TrueArm, build_world

N = 12


def _deflections(force_n: float):
    """(forces (N, 3) [N], tip displacement by the probe force (N, 3) [m]) of the held-out
    set of the compliant arm (gravity alone is taken out: it is there at any force)."""
    sc = load_scenario("compliant").replace({"probe.force_n": force_n})
    world = build_world(sc, 4)
    _, tips, forces = heldout_set(world, N)
    arm = TrueArm(world)
    q_true = arm.random_joints(N, stream(world.seed, 77))  # the set's own joints
    return forces, tips - arm.tip(q_true)


def test_the_truth_is_pushed_by_the_probing_force():
    """The probe force moves every true centre the way it pushes (positive work: the arm's
    compliance is positive definite), by a few tenths of a micrometre at 0.2 N, and twice as
    far at twice the force (linear elasticity)."""
    forces, d = _deflections(0.2)
    assert np.allclose(np.linalg.norm(forces, axis=1), 0.2, rtol=1e-12)
    work = np.einsum("ni,ni->n", forces, d)
    assert np.all(work > 0), work
    assert 0.05e-6 < np.sqrt(np.mean(np.sum(d**2, axis=1))) < 20e-6
    forces2, d2 = _deflections(0.4)
    assert np.allclose(forces2, 2 * forces, rtol=1e-12)
    assert np.allclose(d2, 2 * d, rtol=0.02, atol=1e-9)


def test_without_force_the_truth_is_the_arm_under_gravity():
    forces, d = _deflections(0.0)
    assert not np.any(forces)
    assert np.max(np.abs(d)) == pytest.approx(0.0, abs=1e-12)


def test_the_loads_lie_on_the_cap_around_the_stylus():
    """Each held-out load is along the normal of a surface touched roughly against the
    stylus: within probe.max_shank_angle_deg of the stylus's outward direction, spread over
    that cap (not all along the axis)."""
    sc = load_scenario("compliant")
    world = build_world(sc, 2)
    _, _, forces = heldout_set(world, 40)
    q_true = TrueArm(world).random_joints(40, stream(world.seed, 77))
    outward = -world.nominal_arm().points(q_true)[4]  # joint 3 -> tip, reversed
    cos = np.einsum("ni,ni->n", forces, outward) / (
        np.linalg.norm(forces, axis=1) * np.linalg.norm(outward, axis=1))
    angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    cap = sc.probe.max_shank_angle_deg
    assert np.all(angle <= cap + 1e-9), angle.max()
    assert angle.max() > cap / 2


def test_the_floors_force_term_is_the_cost_of_the_users_force():
    """force_term_um (the floor's force term of a compliance model) predicts the RMS aligned
    difference between the model's points under the simulator's own probing forces
    (sim.world.probe_forces on normals drawn by the held-out set's sampler, other streams)
    and under the force a user knows, within 10 %; it scales with the force (linear
    compliance) and is None for a model without a compliance term."""
    from armcal.calib import get_model
    from armcal.calib.problem.geometry import aligned_errors
    from armcal.calib.terms.compliance import stylus_directions
    from armcal.evaluation.scoring.heldout import force_term_um, probing_normals, user_forces
    from armcal.evaluation.scoring.terms import case_nominal, predict
    from armcal.models.nominal import joint_ranges, nominal_parameters
    from armcal.sim.world import probe_forces

    sc = load_scenario("compliant")
    model, x = case_nominal("rpy:compliance", sc)
    x = np.array(x, float)
    for name in model.names:
        if name.startswith("compliance."):
            x[model.index(name)] = 2e-4  # [rad/(N m)]: deflections of a few um at 0.2 N
    rng = np.random.default_rng(3)
    jr = joint_ranges()
    q = rng.uniform(jr[:, 0], jr[:, 1], size=(300, 4))
    term = force_term_um(model, x, q, sc, seed=5)
    world = build_world(sc, 4)
    s = stylus_directions(model.base, x, q)
    base = predict(model, x, q, user_forces(model, x, q, sc))
    cap = np.radians(sc.probe.max_shank_angle_deg)
    ms = [np.mean(aligned_errors(predict(model, x, q, probe_forces(
        world, probing_normals(s, cap, stream(k, 79)), stream(k, 81))), base) ** 2)
        for k in range(20)]
    assert term > 0.3 and term == pytest.approx(np.sqrt(np.mean(ms)) * 1e6, rel=0.1)
    double = force_term_um(model, x, q, sc.replace({"probe.force_n": 2 * sc.probe.force_n}), 5)
    assert double == pytest.approx(2 * term, rel=1e-4)  # linear to the rotations' 2nd order
    assert force_term_um(get_model("rpy"), nominal_parameters("rpy"), q, sc, 5) is None
