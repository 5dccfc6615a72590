"""`armcal iso-plan`: every planned touch is reachable by the arm's kinematics, the
artifacts are spread over the measuring volume by the stated rules, and the artifacts file
it writes is the one `armcal iso` scores the planned touches with."""

from __future__ import annotations

import json

import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.io.data import ProbeData
from armcal.calib.problem.artifacts import read_artifacts
from armcal.cli import main
from armcal.evaluation.design.iso_plan import CLEARANCE, LDIA_ARTICULATIONS, ZONES
from armcal.evaluation.scoring.iso import evaluate
from armcal.models import joint_ranges, nominal_parameters
from armcal.models.arms import load_arm


def _kinematics(arm: str | None):
    if arm is None:
        return get_model("rpy"), nominal_parameters("rpy"), joint_ranges()
    desc = load_arm(arm)
    model = get_model("rpy", desc)
    return model, model.nominal_params, desc.ranges


@pytest.fixture(scope="module", params=[None, "aacmm6"])
def planned(request, tmp_path_factory):
    d = tmp_path_factory.mktemp("isoplan")
    argv = ["iso-plan", "--out", str(d / "plan.json"), "--artifacts-out", str(d / "a.json")]
    if request.param:
        argv += ["--arm", request.param]
    assert main(argv) == 0
    return request.param, json.loads((d / "plan.json").read_text()), d / "a.json"


def test_every_touch_is_reachable(planned):
    arm, plan, _ = planned
    model, params, ranges = _kinematics(arm)
    q = np.array([t["joints"] for t in plan["touches"]])
    target = np.array([t["target_mm"] for t in plan["touches"]]) / 1e3
    assert plan["not_placed"] == [] and len(q) == plan["n_touches"] > 100
    assert np.all((q >= ranges[:, 0]) & (q <= ranges[:, 1]))
    assert np.max(np.linalg.norm(model.tips(params, q) - target, axis=1)) < 1e-8


def test_artifacts_spread_over_the_measuring_volume(planned):
    _, plan, _ = planned
    reach = plan["measuring_volume_mm"]["reach_mm"]
    fixed = plan["artifacts"]
    assert {a["zone"] for a in fixed} == set(ZONES)
    for a in fixed:
        rho = np.hypot(*a["centre_mm"][:2])
        assert rho == pytest.approx(ZONES[a["zone"]] * reach, rel=1e-9)
    for i, a in enumerate(fixed):  # every pair clear of each other
        for b in fixed[i + 1:]:
            gap = np.linalg.norm(np.subtract(a["centre_mm"], b["centre_mm"])) - \
                a["probe_centre_radius_mm"] - b["probe_centre_radius_mm"]
            assert gap >= CLEARANCE * 1e3 - 1e-9
    bars = plan["ball_bar"]["positions"]
    assert [b["orientation"] for b in bars][:3] == ["radial", "tangential", "vertical"]
    assert len({round(b["azimuth_deg"]) for b in bars}) == len(bars)
    for b in bars:
        assert np.linalg.norm(np.subtract(b["b_mm"], b["a_mm"])) == pytest.approx(
            plan["ball_bar"]["length_mm"], rel=1e-9)


def test_articulations_are_distinct(planned):
    arm, plan, _ = planned
    _, _, ranges = _kinematics(arm)
    by = {}
    for t in plan["touches"]:
        by.setdefault(t["label"], []).append(np.array(t["joints"]) / np.ptp(ranges, axis=1))
    seat = np.array(by["spat-mid"])
    assert len(seat) == 12
    dist = np.linalg.norm(seat[:, None] - seat[None], axis=-1)
    assert np.min(dist[np.triu_indices(len(seat), 1)]) >= 0.05
    firsts = np.array([by[f"ldia.a{k}"][0] for k in range(LDIA_ARTICULATIONS)])
    d = np.linalg.norm(firsts[:, None] - firsts[None], axis=-1)
    assert np.min(d[np.triu_indices(len(firsts), 1)]) >= 0.05


def test_artifacts_file_scores_the_planned_touches(planned):
    """The nominal arm measuring its own planned touches: every ISO figure ~0."""
    arm, plan, arts_path = planned
    model, params, _ = _kinematics(arm)
    arts = read_artifacts(arts_path)
    labels = np.array([t["label"] for t in plan["touches"]], dtype=object)
    data = ProbeData(labels, np.array([t["joints"] for t in plan["touches"]]))
    res = evaluate(model, params, data, arts)
    assert res["skipped"] == []
    s = res["summary"]
    assert {"psize_um", "pform_um", "euni_um", "ldia_um", "spat_2sigma_um"} <= set(s)
    assert max(abs(v) for v in s.values()) < 0.05, s
