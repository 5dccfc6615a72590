"""armcal plan: explicit touch plans, the design criterion, the exchange, the planned file."""

import re
import tomllib

import numpy as np
import pytest

from armcal.calib import ArmcalError
from armcal.cli import main
from armcal.evaluation.design.criterion import Design
from armcal.evaluation.design.output import (
    assess,
    design_artifacts,
    planned_scenario,
    scenario_touches,
    touches_of,
)
from armcal.evaluation.design.planner import own_pose, plan, setup
from armcal.evaluation.design.space import feasible, spiral
from armcal.scenarios.schema import dumps_scenario as dumps_toml
from armcal.scenarios.schema import load_scenario, scenario_from_dict
from armcal.sim import build_world, simulate_scenario
from armcal.sim.planner import candidates
from armcal.sim.postures import FixedHeights, branch_of


@pytest.fixture(scope="module")
def paper_setup():
    return setup(load_scenario("paper"), "rpy", n_poses=12, n_directions=32)


@pytest.fixture(scope="module")
def paper_plan(paper_setup):
    return plan(paper_setup, 30)


def test_feasible_equals_the_planners_candidates(paper_setup):
    sp = paper_setup.space
    world = build_world(load_scenario("complete"))
    obs = world.layout.obstacles
    rng = np.random.default_rng(3)
    targets = rng.uniform([-0.6, -0.6, -0.25], [0.6, 0.6, 0.6], (120, 3))
    normals = spiral(120)[rng.permutation(120)]
    idx, q = feasible(sp.arm, targets, normals, np.full(120, 1.1), obs, 7, **sp.search)
    ref = [candidates(sp.arm, t, n, obs, FixedHeights(), n_heights=7, max_shank=1.1,
                      **sp.search) for t, n in zip(targets, normals, strict=True)]
    assert len(q) > 50
    assert np.array_equal(idx, np.concatenate([[i] * len(r) for i, r in enumerate(ref)]))
    np.testing.assert_allclose(q, np.vstack(ref), atol=1e-12)


@pytest.mark.parametrize("criterion", ["i", "d"])
def test_gains_equal_the_change_of_the_criterion(paper_setup, criterion):
    st = paper_setup
    p = plan(st, 30).design.placements[0]
    world = build_world(load_scenario("complete"))
    cone = [a for a in world.scenario.artifacts if a.type == "cone"][0]
    seat = st.space.place(1, cone, own_pose(cone), strict=False)
    D = Design(st.L, np.diag(st.prior**-2.0), criterion)
    D.add_placement(p)
    D.add_placement(seat)
    for j in range(6):
        D.add(0, j)
    D.add(1, 0)
    D.add(1, 1)  # the seat point determined: no touch below has leverage 1
    for i, j in ((0, 9), (1, 2)):
        phi0, g = D.phi(), D.gains(i)[j]
        D.update(i, j, +1)
        assert D.phi() - phi0 == pytest.approx(g, rel=1e-7, abs=1e-12 * abs(phi0))
        back = D.gains(i, sign=-1)[j]
        D.update(i, j, -1)
        # removing a touch of leverage near 1 (its information dwarfs what the prior -- the
        # arm's tolerances -- knew along it) loses ~1e-6 to round-off in the downdate
        assert D.phi() == pytest.approx(phi0 + g + back, rel=1e-5, abs=1e-9 * abs(phi0))


def test_criterion_penalises_directions_left_unidentified(paper_setup, paper_plan):
    """A plan that leaves the most tip-moving direction unidentified keeps its prior
    variance there: the criterion rises to the prior's size, while the Cramér-Rao floor of
    the identifiable part (which ignores that direction) does not rise."""
    st = paper_setup
    D = paper_plan.design
    base = D.predicted_um()
    lam, U = np.linalg.eigh(st.L @ st.L.T)
    v = U[:, -1]
    prior_um = np.sqrt(lam[-1] / (v @ np.diag(st.prior**-2.0) @ v)) * 1e6
    blind = D.copy()
    blind.placements = [_without(p, v) for p in D.placements]
    blind.refresh()
    assert base < 0.1 * prior_um
    assert blind.predicted_um() >= 0.7 * prior_um
    floor = np.trace(st.L.T @ np.linalg.pinv(D.information()[:st.L.shape[0], :st.L.shape[0]]
                                             - np.diag(st.prior**-2.0), rcond=1e-9) @ st.L)
    Fb = blind.information()[:st.L.shape[0], :st.L.shape[0]] - np.diag(st.prior**-2.0)
    floor_blind = np.trace(st.L.T @ np.linalg.pinv(Fb, rcond=1e-9) @ st.L)
    assert floor_blind <= floor * 1.5  # the CR floor cannot see what was left out


def _without(p, v):
    from dataclasses import replace

    rows = p.rows.copy()
    n = len(v)
    rows[..., :n] -= (rows[..., :n] @ v)[..., None] * v
    return replace(p, rows=rows)


def test_plan_moves_the_artifacts_and_beats_fixed_placements(paper_setup, paper_plan):
    st = paper_setup
    fixed = plan(st, 30, fixed=True)
    moved = paper_plan.design.placements[0].pose["center_mm"]
    assert np.linalg.norm(np.subtract(moved, st.scenario.artifacts[0].center_mm)) > 20.0
    assert paper_plan.record["candidate_touches"] > 10 * fixed.record["candidate_touches"]
    assert paper_plan.design.predicted_um() < fixed.design.predicted_um()
    own = assess(st, *scenario_touches(st.scenario))
    new = assess(st, *touches_of(paper_plan.design),
                 design_artifacts(paper_plan.design, st.space.ball_radius))
    assert new["criterion_um"] < own["criterion_um"]  # 30 planned touches beat the 40 shipped


def test_planned_file_round_trips_and_simulates_its_postures(paper_setup, paper_plan, tmp_path):
    d = planned_scenario(paper_setup, paper_plan, "t")
    text = dumps_toml(d, "a test plan")
    sc = scenario_from_dict(tomllib.loads(text), "t.toml")
    assert sc.to_dict() == scenario_from_dict(d).to_dict()
    rigid = sc.replace({"errors": {"mode": "none"}})
    res = simulate_scenario(rigid)
    touches = sc.artifacts[0].touches
    assert len(res.touches) == len(touches) == 30
    q = res.joints_true
    np.testing.assert_allclose(q[:, 0] * 1e3, [t.d0_mm for t in touches], atol=1e-9)
    elbow, wrist = branch_of(build_world(sc).nominal_arm(), q)
    assert elbow.tolist() == [t.elbow for t in touches]
    assert wrist.tolist() == [t.wrist for t in touches]
    c = np.array(sc.artifacts[0].center_mm) * 1e-3
    n = (res.tips - c) / np.linalg.norm(res.tips - c, axis=1)[:, None]
    np.testing.assert_allclose(n, [t.direction for t in touches], atol=1e-9)
    two = simulate_scenario(rigid, workers=2)  # workers rebuild the scenario from its dict
    np.testing.assert_array_equal(two.measured, res.measured)


@pytest.mark.parametrize("edit, message", [
    ({"plan": "explicit", "touches": []}, "needs a non-empty touches list"),
    ({"touches": [{"direction": [0, 0, 1], "d0_mm": 100.0, "elbow": 1, "wrist": 1}]},
     "needs a non-empty touches list"),
    ({"plan": "explicit", "touches": [{"direction": [0, 0, 1], "elbow": 1, "wrist": 1}]},
     "missing key(s) d0_mm"),
    ({"plan": "explicit",
      "touches": [{"direction": [0, 0, 1], "d0_mm": 100.0, "elbow": 0, "wrist": 1}]},
     "elbow and wrist"),
    ({"plan": "explicit",
      "touches": [{"direction": [0, 0, 2], "d0_mm": 100.0, "elbow": 1, "wrist": 1}]},
     "expected a number in [-1.0, 1.0]"),
    ({"plan": "explicit", "touches": [
        {"sphere": "a", "direction": [0, 0, 1], "d0_mm": 100.0, "elbow": 1, "wrist": 1}]},
     "touches[0].sphere"),
])
def test_schema_rejects_bad_explicit_touches(edit, message):
    d = load_scenario("paper").to_dict()
    d["artifacts"][0].update(edit)
    with pytest.raises(ArmcalError, match=None) as e:
        scenario_from_dict(d, "bad.toml")
    assert message in str(e.value) and "bad.toml" in str(e.value)


def test_infeasible_explicit_posture_fails_with_the_touch_named():
    d = load_scenario("paper").to_dict()
    d["artifacts"][0].update(plan="explicit", touches=[
        {"direction": [0.0, 0.0, 1.0], "d0_mm": 395.0, "elbow": 1, "wrist": 1}])
    with pytest.raises(ArmcalError, match="touch 0.*not feasible"):
        simulate_scenario(scenario_from_dict(d, "p.toml"))


def test_cli_plan_writes_a_scenario_and_its_sheet(tmp_path, capsys):
    out = tmp_path / "p.toml"
    code = main(["plan", "paper", "--touches", "30", "--model", "rpy", "--poses", "8",
                 "--out", str(out)])
    assert code == 0
    for suffix in (".toml", ".md", ".png", ".json"):
        assert out.with_suffix(suffix).stat().st_size > 100
    sheet = out.with_suffix(".md").read_text()
    assert sheet.count("\n| ") >= 30 + 3 + 1  # touches, figures, artifacts
    assert "scenario's own plan" in sheet and "placements fixed" in sheet
    assert main(["simulate", str(out), "--out", str(tmp_path / "p.mcap")]) == 0
    assert main(["plan", "paper", "--touches", "3", "--model", "rpy", "--out",
                 str(tmp_path / "q.toml")]) == 2
    assert "need at least 4 touches" in capsys.readouterr().err
    assert not (tmp_path / "q.toml").exists()


@pytest.mark.slow
def test_done_command_complete_100_rpy_plus(tmp_path):
    out = tmp_path / "p.toml"
    assert main(["plan", "complete", "--touches", "100", "--model", "rpy+", "--out",
                 str(out)]) == 0
    assert main(["simulate", str(out), "--out", str(tmp_path / "p.mcap")]) == 0


def test_design_suites_expand_with_planned_variant_bases():
    from armcal.evaluation.runs.suite import load_suite

    s = load_suite("design")
    assert len(s.cases) == 4 * 3 * 10  # families x budgets x seeds
    planned = [c for c in s.cases if c.variant == "plan4-80"]
    arts = planned[0].scenario.artifacts
    assert len(arts) == 4 and all(a.plan == "explicit" for a in arts)
    assert sum(len(a.touches) for a in arts) == 80
    paper = [c for c in s.cases if c.variant == "paper-160"][0].scenario.artifacts
    assert paper[0].n_points == 160 and paper[0].plan == "random"
    c = load_suite("design-complete")
    plan100 = [x for x in c.cases if x.variant == "plan-100"][0].scenario
    assert plan100.compliance.enabled is False  # the suite's overrides apply
    assert sum(len(a.touches) for a in plan100.artifacts) == 100


def test_budget_plots_draw_families_against_budget(tmp_path):
    from armcal.evaluation.reports.budget import budget_plots, budget_table

    recs = [{"variant": f"{fam}-{b}", "heldout_rms_um": h * (40 / b) ** 0.5 + 0.01 * s,
             "floor_um": h * 0.8, "seed": s}
            for fam, h in (("paper", 2.0), ("plan1", 1.0)) for b in (40, 80, 160)
            for s in range(3)]
    made = budget_plots(recs, tmp_path)
    assert made and (tmp_path / made[0][1]).stat().st_size > 1000
    table = budget_table(recs)
    assert table.count("\n") == 2 + 6 - 1 and "| plan1 | 160 | 3 |" in table
    # the gain over the paper plan at the same budget is the ratio of the mean held-out errors
    paper = np.mean([r["heldout_rms_um"] for r in recs if r["variant"] == "paper-80"])
    mine = np.mean([r["heldout_rms_um"] for r in recs if r["variant"] == "plan1-80"])
    row = [line for line in table.splitlines() if line.startswith("| plan1 | 80 |")][0]
    gain, lo, hi = (float(x) for x in re.findall(r"([\d.]+)", row.split("|")[7]))
    assert gain == pytest.approx(paper / mine, abs=0.005) and lo < gain < hi
    assert budget_plots([{"variant": "rigid", "heldout_rms_um": 1.0}], tmp_path) == []


def test_toml_writer_round_trips_nested_tables_and_arrays():
    d = load_scenario("complete").replace({"errors": {"mode": "explicit", "frames": [
        {"alpha_deg": 0.1, "dx_mm": -0.2}] * 4, "scale_ppm": 12.5}}).to_dict()
    d["description"] = 'quotes " and \\ backslash, unicode µm'
    back = scenario_from_dict(tomllib.loads(dumps_toml(d, "header\nline two")), "x")
    assert back.to_dict() == d


@pytest.mark.parametrize("model, criterion", [("rpy+", "i"), ("dh", "i"), ("mdh", "d"),
                                               ("poe", "d")])
def test_every_model_and_both_criteria_give_a_plan_better_than_the_scenarios(model, criterion):
    st = setup(load_scenario("paper"), model, criterion, n_poses=8, n_directions=24)
    P = plan(st, 40)
    new = assess(st, *touches_of(P.design), design_artifacts(P.design, st.space.ball_radius))
    own = assess(st, *scenario_touches(st.scenario))
    assert len(P.design.touches) == 40 and np.isfinite(new["criterion_um"])
    assert new["criterion_um"] < own["criterion_um"]


def test_approximate_optimum_bounds_the_exact_design(paper_setup, paper_plan):
    from armcal.evaluation.design.criterion import approximate_optimum

    D = paper_plan.design
    best, bound = approximate_optimum(D, 30)
    assert 0 < bound <= best <= D.phi() * 1.0001
    assert bound > 0.5 * D.phi()  # the exchange is not far from the optimum


@pytest.mark.parametrize("kind", ["ball_bar", "cone"])
def test_candidate_rows_equal_the_problems_jacobian(kind):
    from armcal.calib.io.data import ProbeData
    from armcal.calib.problem.artifacts import ArtifactSet
    from armcal.calib.problem.residuals import Problem

    sc = load_scenario("complete")
    st = setup(sc, "rpy+", n_poses=8)
    sp = st.space
    a = next(x for x in sc.artifacts if x.type == kind)
    p = sp.place(0, a, own_pose(a), strict=False)
    lay = p.layout
    arts = ArtifactSet({s.label: s.radius + sp.ball_radius for s in lay.spheres}, lay.lengths,
                       tuple(x.label for x in lay.points))
    reps = 1 if p.size * p.rows.shape[1] > 40 else 8  # Problem needs enough residuals
    prob = Problem(sp.model, ProbeData(np.tile(p.labels, reps), np.tile(p.joints, (reps, 1))),
                   arts, sp.nominal, sp.free, joint_sigma=sp.joint_sigma,
                   length_sigma=sp.length_sigma)
    _, J = prob.jacobian(prob.initial())
    J = (J * prob.column_scales)
    ns, nl = len(prob.sphere_rows), len(prob.length_values)
    if kind == "cone":
        got = J[ns + nl:][: 3 * p.size].reshape(p.size, 3, -1)
    else:
        got = J[:ns][:p.size, None]
        np.testing.assert_allclose(p.fixed, J[ns: ns + nl], rtol=1e-9, atol=1e-9)
    scale = np.abs(got).max()
    np.testing.assert_allclose(p.rows, got, rtol=0, atol=1e-9 * scale)


def test_prior_is_the_nominal_arms_tolerance_not_the_scenarios_errors():
    """The planner's prior comes from the arm's [tolerances] (models/data), whatever errors
    the scenario injects; --prior-scale multiplies it (the design checks' 1/3 and 3)."""
    from armcal.calib import get_model
    from armcal.evaluation.design.criterion import prior_sd
    from armcal.models.nominal import tolerances

    t = tolerances("paper_arm")
    m = get_model("rpy+:compliance,encoder2")
    free = np.ones(m.n_params, bool)
    sd = prior_sd(m, t, free)
    assert sd[m.index("scale_0")] == pytest.approx(t["column_scale_ppm"] * 1e-3)
    assert sd[m.index("dx_1")] == pytest.approx(t["frame_length_mm"])
    assert sd[m.index("encoder.theta1.a1")] == pytest.approx(
        np.radians(t["encoder_eccentricity_arcsec"] / 3600) * 1e3 / np.sqrt(2))
    assert np.allclose(prior_sd(m, t, free, 3.0), 3.0 * sd)
    a = setup(load_scenario("complete"), "rpy+", n_poses=8, n_directions=16)
    b = setup(load_scenario("paper"), "rpy+", n_poses=8, n_directions=16)
    assert np.array_equal(a.prior, b.prior)  # complete injects errors, paper does not
    assert not np.allclose(a.prior[0], np.radians(0.03) * 1e3)  # not complete's 0.03 deg


def test_tolerances_are_checked(tmp_path):
    from armcal.models.nominal import tolerances

    p = tmp_path / "arm.toml"
    p.write_text("[tolerances]\nframe_angle_deg = -1\n")
    with pytest.raises(ArmcalError, match="tolerances.frame_angle_deg: expected a positive"):
        tolerances(p)
    q = tmp_path / "arm2.toml"  # (arm files are read once per path)
    q.write_text("[joint_ranges]\n")
    with pytest.raises(ArmcalError, match="no \\[tolerances\\] table"):
        tolerances(q)


def test_plans_floor_is_the_suites_floor(paper_setup):
    """assess() computes the floor with the suites' function and noise: the floor of a plan's
    touches equals calib.analysis.floor.floor of the unweighted problem at the same joints."""
    from armcal.calib.analysis.floor import floor
    from armcal.calib.problem.residuals import Problem

    labels, joints, arts = scenario_touches(paper_setup.scenario)
    a = assess(paper_setup, labels, joints, arts)
    sp = paper_setup.space
    from armcal.calib.io.data import ProbeData

    p = Problem(sp.model, ProbeData(labels, joints, "x"), arts, sp.nominal, sp.free)
    fl = floor(p, p.initial(), paper_setup.workspace, "workspace", joint_sigma=sp.joint_sigma)
    assert (a["floor_um"], a["floor_param_um"], a["floor_reading_um"]) == (
        fl.total_um, fl.param_um, fl.reading_um)
    assert a["reading_um"] == pytest.approx(fl.reading_um, rel=1e-12)
