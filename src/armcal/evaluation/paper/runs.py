"""One calibration of the plan on one dataset, scored against the truth: a run record.

A record (plain data, JSON-able apart from ``history``) carries the run's identity (key,
model, method, reading, dataset, seed), how it stopped (status, iterations, the cap, the
generation at which f <= target was reached or None), f at the start and at the Table 2
iterations [um], and what the paper lacks: f on held-out touches, the workspace error after
the best rigid alignment, the error of the unknowns in the identifiable subspace (RPY and
rpy+, whose truth is known). See docs/paper-repro.md for every field.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from armcal.calib import get_model
from armcal.calib.linalg.subspace import identifiability_share, unknowns_error_split_um
from armcal.calib.problem.artifacts import ArtifactSet
from armcal.calib.problem.geometry import aligned_errors
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.calibrators import calibrate
from armcal.models import nominal_parameters

from .data import PaperData
from .instrument import adaptive_rates
from .plan import TABLE2_ITERATIONS, Plan, RunSpec


def f_at(history, k: int) -> float:
    """f at iteration k (the last entry at or before k; the final one if stopped earlier)."""
    its = [i for i, _ in history]
    idx = int(np.searchsorted(its, k, side="right")) - 1
    return history[max(idx, 0)][1]


class Problems:
    """The fitting and held-out problems of one dataset, per model (built once)."""

    def __init__(self, data: PaperData):
        self.data = data
        self._cache = {}

    def __call__(self, model_name: str) -> tuple[Problem, Problem]:
        if model_name not in self._cache:
            d = self.data
            model, nominal = get_model(model_name), nominal_parameters(model_name)
            art = ArtifactSet.uniform_spheres(d.fit.label_names(), d.radius * 1e3)
            self._cache[model_name] = (Problem(model, d.fit, art, nominal),
                                       Problem(model, d.held, art, nominal))
        return self._cache[model_name]

    def truth(self, model_name: str):
        return {"rpy": self.data.truth_rpy, "rpy+": self.data.truth_rpy_plus}.get(model_name)


def workspace_errors(model, params, data: PaperData) -> np.ndarray:
    """(M,) 3-D probe-centre errors [m] over the workspace after the best rigid alignment."""
    return aligned_errors(model.tips(params, data.work_joints), data.work_tips)


def run_spec(spec: RunSpec, problems: Problems, dataset: int, seed: int, plan: Plan) -> dict:
    """Calibrate ``spec`` on the dataset's fitting touches and score it (a run record)."""
    p, held = problems(spec.model)
    options = spec.options(plan.ga_cap, plan.lm_cap)
    with adaptive_rates() if spec.instrument else contextlib.nullcontext() as rates:
        r = calibrate(p, spec.method, seed=seed, **options)
    history = [(e["iteration"], e["rms_um"]) for e in r.history]
    werr = workspace_errors(p.model, r.params, problems.data)
    rec = {
        "key": spec.key, "model": spec.model, "method": spec.method, "reading": spec.reading,
        "dataset": dataset, "seed": seed, "status": r.status, "fit_status": r.fit_status,
        "converged": r.converged, "iterations": r.iterations,
        "cap": options.get("max_iterations", options.get("max_generations")),
        "generations_to_target": r.iterations if r.status == "target_reached" else None,
        "evaluations": r.evaluations, "seconds": r.seconds, "rms_um": r.rms_um,
        "start_um": history[0][1] if history else None,
        "f_at_um": {str(k): f_at(history, k) for k in TABLE2_ITERATIONS} if history else {},
        "held_out_um": held.sphere_rms(held.initial(r.params)) * 1e6,
        "workspace_um": float(np.sqrt(np.mean(werr**2)) * 1e6),
        "workspace_max_um": float(werr.max() * 1e6),
        "params": r.params.tolist(), "rank": r.rank, "n_unknowns": r.n_unknowns,
        "options": _json_options(r.extra.get("options", options)),
        "pm_mean": _mean_of(r.history, "pm_mean"), "pc_mean": _mean_of(r.history, "pc_mean"),
    }
    if rates is not None:
        rec["rates"] = rates.summary()
    truth = problems.truth(spec.model)
    if truth is not None:
        u_true = p.pack(truth, problems.data.centre[None], np.zeros((0, 3)))
        rec["unknowns_error_id_um"], rec["unknowns_error_unid_um"] = unknowns_error_split_um(
            p, u_true, r.u)
        rec["param_error"] = (r.params - truth).tolist()
    if spec.history:
        rec["history"] = history
    return rec


def _mean_of(history, field: str) -> float | None:
    v = [e[field] for e in history if field in e]
    return float(np.mean(v)) if v else None


def _json_options(options: dict) -> dict:
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in options.items()}


def dataset_info(problems: Problems, models) -> dict:
    """f of the nominal arm per model (fit, held out, workspace) and RPY's identifiability."""
    d = problems.data
    out = {"nominal": {}, "source": d.source, "rpy_exact": d.rpy_exact}
    for name in models:
        p, held = problems(name)
        w0 = workspace_errors(p.model, p.nominal, d)
        out["nominal"][name] = {"rms_um": p.sphere_rms(p.initial()) * 1e6,
                                "held_out_um": held.sphere_rms(held.initial()) * 1e6,
                                "workspace_um": float(np.sqrt(np.mean(w0**2)) * 1e6)}
    if "rpy" in models:
        p, _ = problems("rpy")
        u_true = p.pack(d.truth_rpy, d.centre[None], np.zeros((0, 3)))
        out["ident_rpy"] = {"identifiability": identifiability_share(p, u_true).tolist(),
                            "true_error": (d.truth_rpy - p.nominal).tolist()}
    return out


def task(data: PaperData, dataset: int, g: int | None, plan: Plan) -> dict:
    """Worker task: the per-seed runs of (dataset, GA seed index g), or with g None the
    once-per-dataset runs and the dataset's info. Returns {"records", "info", "seconds"}."""
    from armcal.evaluation.runs.runner import pin_threads

    pin_threads()
    t = time.perf_counter()
    problems = Problems(data)
    specs = plan.once_for(dataset) if g is None else plan.per_seed
    seed = plan.seed(dataset, plan.ga_seeds[0] if g is None else g)
    records = [run_spec(s, problems, dataset, seed, plan) for s in specs]
    info = None
    if g is None:
        info = {"dataset": dataset, **dataset_info(problems, sorted({r.model for r in plan.runs}))}
    return {"records": records, "info": info, "seconds": time.perf_counter() - t}


def data_task(source, dataset: int) -> tuple[int, PaperData, float]:
    """Worker task: the dataset's data (simulated or synthetic) and the seconds it took."""
    from armcal.evaluation.runs.runner import pin_threads

    pin_threads()
    t = time.perf_counter()
    return dataset, source(dataset), time.perf_counter() - t
