"""ISO verification layout: away from the calibration, in other articulations, spanning the
arm's redundancy at the single-point articulation seats."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.evaluation.scoring import iso_layout as L
from armcal.scenarios.schema import Scenario, load_scenario


def _scenario(name="multi-sphere") -> Scenario:
    return load_scenario(name)


@pytest.fixture(scope="module")
def multi_sphere():
    sc = _scenario()
    return sc, L.iso_touches(sc, 1)


def _calibration_centres(sc, seed=1):
    ctx, occupied = L.context(sc, seed)
    return occupied


def test_every_test_is_placed_clear_of_the_calibration(multi_sphere):
    sc, (data, arts, errors, layout) = multi_sphere
    assert errors == {}
    assert set(layout["tests"]) == {s[1] for s in L.SLOTS}
    # every touch's probe centre: >= 50 mm from every calibration probe-centre sphere
    tips_nominal = np.array([t for t in _touch_targets(sc)])
    for c, r in _calibration_centres(sc):
        assert np.min(np.linalg.norm(tips_nominal - c, axis=1)) - r >= L.CLEARANCE - 1e-9
    assert layout["closest_touch_to_calibration_mm"] >= 50.0
    assert len(data) == sum(t["touches"] for t in layout["tests"].values())


def _touch_targets(sc):
    """The targets of every planned ISO touch (replanned: the planning is deterministic)."""
    ctx, _ = L.context(sc, 1)
    out = []
    for i, slot in enumerate(L.SLOTS):
        g = next(L.candidates(ctx, slot, L._stream(ctx.seed, 81, i)))
        ctx.occupied += g.occupied
        out += [t.target for t in g.touches]
    return out


def test_spat_spans_elbows_wrists_and_heights(multi_sphere):
    _, (data, arts, _, layout) = multi_sphere
    seats = [n for n in layout["tests"] if n.startswith("spat")]
    assert len(seats) == 3 and set(arts["points"]) == set(seats)
    for n in seats:
        t = layout["tests"][n]
        assert t["touches"] >= 10
        assert {b // 2 for b in t["branches"]} == {0, 1}  # both wrists (sign of theta3)
        assert {b % 2 for b in t["branches"]} == {0, 1}  # both elbows
        assert len(t["column_heights_mm"]) >= 3
        # the readings show it: theta3 of both signs at the seat
        q = data.joints[data.labels == n]
        assert np.any(q[:, 3] > 0) and np.any(q[:, 3] < 0)
        assert np.ptp(q[:, 2]) > 0.5  # elbows differ by more than ~30 deg in theta2


def test_ldia_five_articulations_and_euni_seven_positions(multi_sphere):
    _, (data, arts, _, layout) = multi_sphere
    assert len(arts["articulations"]["ldia"]) == 5
    assert len(layout["tests"]["ldia"]["branches"]) >= 2
    assert len(arts["lengths"]) == 7
    assert {len(data.joints[data.labels == lab]) for lab in arts["spheres"]} <= {5, 25}


def test_a_calibration_artifact_on_a_test_position_moves_the_test():
    """A calibration sphere exactly where psA would go: psA goes elsewhere, 50 mm clear."""
    sc = _scenario()
    ctx, _ = L.context(sc, 1)
    first = next(L.candidates(ctx, L.SLOTS[0], np.random.default_rng(0)))
    c = np.array(first.artifacts[0]["center_mm"])
    sc = sc.replace({"artifacts": sc.to_dict()["artifacts"] + [
        {"name": "S9", "center_mm": list(c), "pole": [0, 0, 1], "cap_deg": 40,
         "plan": "paper40"}]})
    ctx2, occupied = L.context(sc, 1)
    assert any(np.linalg.norm(o - c * 1e-3) < 1e-9 for o, _ in occupied)
    moved = next(L.candidates(ctx2, L.SLOTS[0], np.random.default_rng(0)))
    m = np.array(moved.artifacts[0]["center_mm"]) * 1e-3
    assert np.linalg.norm(m - c * 1e-3) >= 2 * 0.0145 + L.CLEARANCE
    assert L.clear_of(moved.occupied, occupied)
    assert not L.clear_of([(c * 1e-3, 0.0145)], occupied)


@pytest.mark.parametrize("name", ["complete", "rigid"])
def test_shipped_scenarios_place_every_test(name):
    sc = _scenario(name)
    ctx, occupied = L.context(sc, 1)
    for i, slot in enumerate(L.SLOTS):
        g = next(L.candidates(ctx, slot, L._stream(ctx.seed, 81, i)), None)
        assert g is not None, slot
        assert L.clear_of(g.occupied, occupied)
        ctx.occupied += g.occupied
