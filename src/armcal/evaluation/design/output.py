"""What `armcal plan` reports and writes: the figures of a plan beside those of the scenario's
own plan and of fixed placements, and the plan as a scenario dictionary (PLANNED.toml)."""

from __future__ import annotations

import numpy as np

from armcal.calib.errors import ArmcalError

from .criterion import approximate_optimum
from .planner import Design, Placement, Plan, Setup, plan


# ------------------------------------------------------------------------- evaluation
def touches_of(D: Design) -> tuple[np.ndarray, np.ndarray]:
    """(labels (N,), nominal joints (N, 4)) of a design's touches."""
    labels = np.array([D.placements[i].labels[j] for i, j in D.touches], dtype=object)
    joints = np.array([D.placements[i].joints[j] for i, j in D.touches]).reshape(-1, 4)
    return labels, joints


def assess(st: Setup, labels, joints, artifacts) -> dict:
    """Predicted figures of a touch plan (labels, nominal joints, calib ArtifactSet):
    ``criterion_um`` (sqrt of the I-criterion with the prior: predicted RMS aligned held-out
    error due to the parameters), ``floor_um`` / ``floor_param_um`` / ``floor_reading_um``
    (the suites' floor and its terms, :func:`calib.analysis.floor.floor`: the same function,
    the unweighted fit the suites make, the readings' noise through it, at the design's
    workspace joints -- the suites' held-out sampler), ``reading_um`` (its reading term: what
    the held-out readings' read noise and quantisation add) and ``heldout_um`` (predicted
    held-out RMS = hypot(criterion, reading))."""
    from armcal.calib.analysis.floor import floor
    from armcal.calib.io.data import ProbeData
    from armcal.calib.problem.residuals import Problem

    sp = st.space
    data = ProbeData(np.asarray(labels, dtype=object), np.asarray(joints, float), "plan")
    w = Problem(sp.model, data, artifacts, sp.nominal, sp.free, joint_sigma=sp.joint_sigma,
                length_sigma=sp.length_sigma)
    _, J = w.jacobian(w.initial())
    J = J * w.column_scales
    n = w.n_free
    F = J.T @ J
    F[:n, :n] += np.diag(st.prior**-2.0)
    F[n:, n:] += np.eye(F.shape[0] - n) * 100.0**-2
    K = st.L.T @ np.linalg.inv(F)[:n, :n] @ st.L
    crit = float(np.sqrt(np.trace(K)) * 1e6)
    u = Problem(sp.model, data, artifacts, sp.nominal, sp.free)  # fitted as the suites do
    fl = floor(u, u.initial(), st.workspace, "workspace", joint_sigma=sp.joint_sigma)
    return {"criterion_um": crit, "floor_um": fl.total_um, "floor_param_um": fl.param_um,
            "floor_reading_um": fl.reading_um, "reading_um": st.reading_um,
            "heldout_um": float(np.hypot(crit, st.reading_um)), "n_touches": len(labels)}


def scenario_touches(scenario) -> tuple[np.ndarray, np.ndarray, object]:
    """The scenario's own plan on the nominal arm: (labels, joints, calib ArtifactSet)."""
    from armcal.calib.problem.artifacts import artifacts_from_dict
    from armcal.sim import simulate_scenario

    sc = scenario.replace({"errors": {"mode": "none"}, "compliance": {"enabled": False}})
    res = simulate_scenario(sc, workers=1)
    arts = artifacts_from_dict(res.truth()["artifacts_input"], f"{scenario.source}: artifacts")
    return res.labels, res.joints_true, arts


def design_artifacts(D: Design, ball_radius: float):
    """calib ArtifactSet (probe-centre radii) of a design's placements."""
    from armcal.calib.problem.artifacts import ArtifactSet

    spheres, lengths, points = {}, [], []
    for p in D.placements:
        spheres.update({s.label: s.radius + ball_radius for s in p.layout.spheres})
        lengths += list(p.layout.lengths)
        points += [q.label for q in p.layout.points]
    return ArtifactSet(spheres, tuple(lengths), tuple(points), source="plan")


# ------------------------------------------------------------------------- the planned file
def planned_scenario(st: Setup, P: Plan, name: str | None = None) -> dict:
    """The plan as a scenario dictionary: the scenario with its artifacts replaced by the
    placed ones, each with ``plan = "explicit"`` and its ordered touches."""
    from dataclasses import asdict

    d = st.scenario.to_dict()
    d.pop("session", None)  # a closing check re-probes a planned sphere: not part of a plan
    arts = []
    for i in sorted(range(len(P.design.placements)),
                    key=lambda i: _file_order(st.scenario, P.design.placements[i])):
        p = P.design.placements[i]
        a = asdict(p.artifact)
        a.update(plan="explicit", touches=[_touch(p, j) for j in _ordered(P.design, i)])
        arts.append(a)
    d["artifacts"] = arts
    d["name"] = name or f"{st.scenario.name}-plan{len(P.design.touches)}"
    crit = "I-optimal" if st.criterion == "i" else "D-optimal"
    d["description"] = (f"armcal plan: {len(P.design.touches)} touches for {st.model.name}, "
                        f"{crit}, from scenario {st.scenario.name}")
    return d


def _file_order(scenario, p: Placement) -> tuple:
    names = [a.name for a in scenario.artifacts]
    base, _, k = p.artifact.name.partition("-") if p.artifact.name not in names else \
        (p.artifact.name, "", "1")
    return (names.index(base) if base in names else len(names), int(k or 1))


def _ordered(D: Design, i: int) -> list[int]:
    """Touch indices of placement i in the operator's order: by sphere, then posture
    (wrist, elbow, column height), then direction."""
    p = D.placements[i]
    js = [j for a, j in D.touches if a == i]
    return sorted(js, key=lambda j: (p.parts[j], -p.wrist[j], -p.elbow[j], p.joints[j, 0],
                                     tuple(-p.directions[j])))


def _touch(p: Placement, j: int) -> dict:
    seat = p.rows.shape[1] == 3
    return {"sphere": str(p.parts[j]),
            "direction": [0.0, 0.0, 0.0] if seat else [float(v) for v in p.directions[j]],
            "d0_mm": float(p.joints[j, 0] * 1e3), "elbow": int(p.elbow[j]),
            "wrist": int(p.wrist[j])}


def run_plan(st: Setup, n: int, placements: int = 1, strategy: str = "optimal",
             planner=plan, name: str | None = None) -> dict:
    """The plan with its figures beside those of the scenario's own plan and of the best
    touches on the scenario's own placements: {"scenario", "figures", "record"}."""
    P = planner(st, n, placements, strategy)
    figures = {"scenario's own plan": None, "placements fixed, touches chosen": None}
    try:
        labels, joints, arts = scenario_touches(st.scenario)
        figures["scenario's own plan"] = {**assess(st, labels, joints, arts),
                                          "placements": len(st.scenario.artifacts)}
    except ArmcalError as e:  # e.g. a scenario the simulator cannot run
        figures["scenario's own plan"] = None
        P.record["own_plan_error"] = str(e)
    if strategy == "optimal":
        try:
            F = planner(st, n, 1, strategy, fixed=True)
            figures["placements fixed, touches chosen"] = _figures(st, F)
        except ArmcalError as e:
            P.record["fixed_plan_error"] = str(e)
    figures["plan"] = _figures(st, P)
    if strategy == "optimal" and st.criterion == "i":
        best, bound = approximate_optimum(P.design, n)
        P.record["approximate_optimum_um"] = float(np.sqrt(best) * 1e6)
        P.record["approximate_bound_um"] = float(np.sqrt(max(bound, 0.0)) * 1e6)
    return {"scenario": planned_scenario(st, P, name), "figures": figures, "record": P.record}


def _figures(st: Setup, P: Plan) -> dict:
    arts = design_artifacts(P.design, st.space.ball_radius)
    return {**assess(st, *touches_of(P.design), arts), "placements": len(P.design.placements),
            "candidate_touches": P.record["candidate_touches"]}


def write_plan(scenario_path, touches: int, model: str, out, *, criterion: str = "i",
               placements: int = 1, strategy: str = "optimal", poses: int = 160,
               seed: int = 0, length_sigma: float = 1e-7, name: str | None = None,
               command: str = "", prior_scale: float = 1.0) -> dict:
    """Plan ``scenario_path`` and write ``out`` (a scenario TOML) with its operator's sheet
    (``.md``, ``.png``) and figures (``.json``) beside it; every touch is simulated on the
    nominal arm before anything is written. Returns the figures and the run record."""
    import json
    from pathlib import Path

    from armcal.calib.io.atomic import atomic_write_bytes, atomic_write_text
    from armcal.scenarios.schema import dumps_scenario, load_scenario, scenario_from_dict
    from armcal.sim import simulate_scenario

    from .planner import setup
    from .sheet import picture, sheet

    st = setup(load_scenario(scenario_path), model, criterion, n_poses=poses, seed=seed,
               length_sigma=length_sigma, prior_scale=prior_scale)
    result = run_plan(st, touches, placements, strategy, plan, name)
    out = Path(out)
    planned = scenario_from_dict(result["scenario"], str(out))
    check = planned.replace({"errors": {"mode": "none"}, "compliance": {"enabled": False}})
    sim = simulate_scenario(check, workers=1)  # every touch reachable by the simulator
    command = command or f"armcal plan {scenario_path} --touches {touches} --model {model}"
    header = (f"{planned.description}.\nMade by `{command}`; operator's sheet: "
              f"{out.with_suffix('.md').name}.")
    png = picture(planned, st.space.arm, st.space.table_z)
    md = sheet(planned, result["figures"], result["record"], command,
               out.with_suffix(".png").name, plan_pictures(sim, scenario_path, model, out))
    figures = {"figures": result["figures"], "record": result["record"], "model": model}
    atomic_write_bytes(out.with_suffix(".png"), png)
    atomic_write_text(out.with_suffix(".md"), md)
    atomic_write_text(out.with_suffix(".json"), json.dumps(figures, indent=1) + "\n")
    atomic_write_text(out, dumps_scenario(result["scenario"], header))
    return result


def plan_pictures(sim, scenario_path, model: str, out) -> list[tuple[str, str, str]]:
    """The planned scenario rendered (``OUT-scene.png``: the nominal arm in a few of its touch
    postures) and its identifiability beside the scenario's own plan's
    (``OUT-identifiability.png``): [(title, file name, caption)]."""
    from pathlib import Path

    from armcal.calib.problem.artifacts import artifacts_from_dict
    from armcal.evaluation.reports.pictures import (
        identifiability_png,
        probe_singular_values,
        simulation_scene_png,
    )
    from armcal.scenarios.schema import load_scenario
    from armcal.sim import simulate_scenario

    out = Path(out)
    scene, ident = (out.with_name(f"{out.stem}-{s}.png") for s in ("scene", "identifiability"))
    done = simulation_scene_png(sim, scene)
    own = load_scenario(scenario_path).replace({"errors": {"mode": "none"},
                                               "compliance": {"enabled": False}})

    def svals_of(label, res):
        arts = artifacts_from_dict(res.truth()["artifacts_input"], f"{label} artifacts")
        return {f"{spec}, {label}": s for spec, s in probe_singular_values(
            res.probes(), arts, res.world.scenario, [model]).items()}

    svals, missing = svals_of("plan", sim), ""
    try:  # as in run_plan, the scenario's own plan is a comparison, not a requirement
        svals.update(svals_of("scenario's own plan", simulate_scenario(own)))
    except ArmcalError as e:
        missing = f" The scenario's own plan is not shown: {e}."
    ranks = identifiability_png(svals, ident)
    return [("The plan, rendered", scene.name,
             f"The nominal arm in a few of the plan's touch postures ({done.detail}); red "
             "dots: the touch points."),
            ("Identifiability", ident.name,
             "Singular values of the column-scaled Jacobian at the nominal (rank cut 1e-7 x "
             "largest): " + ", ".join(f"{k} rank {v}" for k, v in ranks.items()) + "."
             + missing)]
