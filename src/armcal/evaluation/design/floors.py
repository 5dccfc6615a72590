"""What the data can support: Cramér–Rao floors of model specs and what each artifact adds.

:func:`floors` gives, per scenario (``complete``, ``complete-rich``) and spec, the floor of
the held-out error as the suites compute it (workspace floor after rigid alignment,
:func:`calib.analysis.identify.analyse` at the held-out configurations; encoder read noise and
quantisation propagated as the suites do), for plain least squares (no term priors): the floor
the data alone support. The geometry is fitted first and the terms are at nominal where the
Jacobian is taken (what LM starts from). :func:`artifact_study` gives, for
``rpy+:compliance,encoder4``, the floor and rank with subsets of the artifacts (spheres; +
ball bar; + cone; all) and, per term group, the median Cramér–Rao standard deviation of its
parameters: which artifacts identify which terms.
``python -m tools.floor_study [--seeds 1,2,3] [--artifacts] [--json OUT]`` (from the checkout)
prints both as tables.
"""

from __future__ import annotations

import numpy as np

from armcal.calib.analysis.identify import analyse
from armcal.calib.problem.artifacts import artifacts_from_dict
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.lm import levenberg_marquardt
from armcal.calib.solvers.result import scaled_svd
from armcal.calib.terms.priors import UNIT, term_group
from armcal.evaluation.scoring.heldout import reading_sigma_of
from armcal.evaluation.scoring.terms import case_nominal

SPECS = ("rpy+", "rpy+:encoder1", "rpy+:encoder2", "rpy+:encoder4", "rpy+:compliance",
         "rpy+:compliance,encoder1", "rpy+:compliance,encoder2", "rpy+:compliance,encoder4")
SCENARIOS = ("complete", "complete-rich")
SUBSETS = {"spheres": ("sphere",), "spheres+bar": ("sphere", "bar"),
           "spheres+cone": ("sphere", "cone"), "all": ("sphere", "bar", "cone")}


def _dataset(name: str, seed: int, n: int = 300):
    from armcal.scenarios.schema import load_scenario
    from armcal.sim import TrueArm, simulate_scenario

    sc = load_scenario(name)
    res = simulate_scenario(sc, seed, workers=1)
    arm = TrueArm(res.world)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(77,)))
    heldout = res.world.encoders.read(arm.random_joints(n, rng), None)
    return sc, res, heldout


def _kind(label: str, arts: dict) -> str:
    if label in arts["points"]:
        return "cone"
    bar = {x for ln in arts["lengths"] for x in (ln["a"], ln["b"])}
    return "bar" if label in bar else "sphere"


def _problem(sc, res, spec: str, keep=("sphere", "bar", "cone")):
    arts = res.truth()["artifacts_input"]
    labels = [lab for lab in arts["spheres"] if _kind(lab, arts) in keep] + \
             [lab for lab in arts["points"] if "cone" in keep]
    data = res.probes()
    rows = np.isin(data.labels, labels)
    data = data.subset(rows)
    sub = {"spheres": {k: v for k, v in arts["spheres"].items() if k in labels},
           "lengths": [ln for ln in arts["lengths"] if ln["a"] in labels and ln["b"] in labels],
           "points": [p for p in arts["points"] if p in labels]}
    model, x0 = case_nominal(spec, sc)
    prob = Problem(model, data, artifacts_from_dict(sub, "truth"), x0)
    u = prob.initial()
    if model.terms:
        geo = prob.geometric()
        u = prob.lift(geo, levenberg_marquardt(geo).u)
        prob.set_reference(u)
    else:
        u = levenberg_marquardt(prob).u
    js = reading_sigma_of(sc)
    sig = prob.residual_sigma(js, 1e-6)[: len(prob.sphere_rows)]
    return prob, u, float(np.sqrt(np.mean(sig**2)))


def group_std(prob: Problem, u, sigma: float) -> dict:
    """Cramér–Rao standard deviation in the group's unit: the median over each encoder
    harmonic group, every compliance parameter on its own (their loads differ widely)."""
    r, J = prob.jacobian(u)
    U, S, Vt, keep = scaled_svd(prob, J)
    V = Vt[keep].T / S[keep]
    s = prob.column_scales
    std = sigma * np.sqrt(np.sum(V**2, axis=1)) * s
    seen = np.sum(Vt[keep] ** 2, axis=0)  # share of each unknown in the determined subspace
    std[seen < 0.999] = np.inf  # not determined on its own (structurally zero or aliased)
    out: dict = {}
    for i, k in enumerate(prob.unknowns[: prob.n_free]):
        g = term_group(k.name)
        if g == "compliance":
            g = k.name
        if g is not None:
            out.setdefault(g, []).append(std[i] / UNIT[k.kind][0])
    return {g: float(np.median(v)) for g, v in out.items()}


def floors(seeds, specs=SPECS, scenarios=SCENARIOS) -> list[dict]:
    rows = []
    for name in scenarios:
        for seed in seeds:
            sc, res, heldout = _dataset(name, seed)
            for spec in specs:
                prob, u, sigma = _problem(sc, res, spec)
                an = analyse(prob, u, touch_sigma=sigma, eval_joints=heldout)
                rows.append({"scenario": name, "seed": seed, "spec": spec,
                             "n_touches": len(prob.data), "floor_um": an.floor_um,
                             "rank": an.rank, "n_unknowns": an.n_unknowns,
                             "structurally_zero": an.structurally_zero})
    return rows


def artifact_study(seeds, spec="rpy+:compliance,encoder4", scenarios=SCENARIOS) -> list[dict]:
    rows = []
    for name in scenarios:
        for seed in seeds:
            sc, res, heldout = _dataset(name, seed)
            for subset, keep in SUBSETS.items():
                prob, u, sigma = _problem(sc, res, spec, keep)
                an = analyse(prob, u, touch_sigma=sigma, eval_joints=heldout)
                rows.append({"scenario": name, "seed": seed, "artifacts": subset,
                             "floor_um": an.floor_um, "rank": an.rank,
                             "n_unknowns": an.n_unknowns,
                             "group_std": group_std(prob, u, sigma),
                             "not_in_base": [n for n in an.unidentifiable
                                             if term_group(n)]})
    return rows


def floor_table(rows, key, cols) -> str:
    """Markdown: one row per ``key`` value of ``cols``, one column per scenario; cells the
    mean floor [um] over seeds (and each seed's)."""
    names = sorted({r["scenario"] for r in rows})
    out = [f"| {key} | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for c in cols:
        cells = []
        for n in names:
            v = [r["floor_um"] for r in rows if r["scenario"] == n and r[key] == c]
            cells.append(f"{np.mean(v):.2f} ({', '.join(f'{x:.2f}' for x in v)})")
        out.append(f"| `{c}` | " + " | ".join(cells) + " |")
    return "\n".join(out)
