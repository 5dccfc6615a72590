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
