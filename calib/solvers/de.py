"""Differential evolution (``scipy.optimize.differential_evolution``) on the paper's f.

Search coordinates: normalised z in [-1, 1] of :class:`calib.solvers.population.SearchSpace` (the
GA's box). The whole population is evaluated in one batched call (``vectorized=True``, hence
``updating="deferred"``). scipy's own polishing is off: use the hybrid ``de+lm`` instead.
The start point is put into the initial population (``x0``).
"""

from __future__ import annotations

import time

import numpy as np

from ..problem.residuals import Problem
from .options import DEOptions
from .population import History, PopulationObjective, SearchSpace, start_vector
from .result import CalibrationResult, finish


class _Tracker:
    """The batched f scipy calls, keeping the best individual, and the per-generation
    callback (history; True stops at the target)."""

    def __init__(self, space, objective, hist, target_um):
        self.space, self.objective, self.hist = space, objective, hist
        self.target = target_um
        self.best_f, self.best_u = np.inf, None
        self.gen, self.reached = 0, False

    def f_batch(self, Zt):  # scipy passes (n, S)
        f, U = self.objective.solve(self.space.from_z(np.asarray(Zt).T))
        ib = int(np.argmin(f))
        if f[ib] < self.best_f:
            self.best_f, self.best_u = float(f[ib]), U[ib].copy()
        return f

    def on_generation(self, intermediate_result=None):
        self.gen += 1
        self.hist.record(self.gen, self.best_f, self.objective.evaluations,
                         population_best_um=float(intermediate_result.fun) * 1e6)
        self.reached = self.target is not None and self.best_f * 1e6 <= self.target
        return self.reached


def differential_evolution(problem: Problem, u0: np.ndarray | None = None, *,
                           seed: int | None = None, callback=None, method: str = "de",
                           **options) -> CalibrationResult:
    """Minimise f with scipy's differential evolution (options:
    :class:`calib.solvers.options.DEOptions`; popsize: population = popsize x n_free, scipy's
    convention; tol: scipy's relative convergence tolerance; target_um: stop when f <=
    target)."""
    o = DEOptions.from_kwargs(method, **options)
    started = time.perf_counter()
    u_start = start_vector(problem, u0, method)
    space = SearchSpace(problem, u_start[: problem.n_free], o.half_width, method)
    objective = PopulationObjective(problem)
    t = _Tracker(space, objective, History(callback), o.target_um)
    from scipy.optimize import differential_evolution as _scipy_de  # ~0.3 s: on use

    res = _scipy_de(t.f_batch, [(-1.0, 1.0)] * space.n, strategy=o.strategy,
                    maxiter=o.max_generations, popsize=o.popsize, tol=o.tol,
                    mutation=o.mutation, recombination=o.recombination,
                    rng=np.random.default_rng(seed), callback=t.on_generation, polish=False,
                    init=o.init, updating="deferred", vectorized=True, x0=np.zeros(space.n))
    if t.best_u is None:
        return finish(problem, u_start, method=method, status="failed", message=res.message,
                      fit_status="failed",
                      iterations=0, evaluations=objective.evaluations,
                      history=t.hist.entries, started=started)
    status = ("target_reached" if t.reached else "converged" if res.success
              else "max_iterations" if t.gen >= o.max_generations else "stalled")
    # scipy's success: the population's spread of f below tol x its mean (a range of f)
    fit_status = {"converged": "converged_ftol", "max_iterations": "generation_cap"}.get(
        status, status)
    used = dict(o.as_dict(), half_width=space.half_width.tolist())
    return finish(problem, t.best_u, method=method, status=status, message=str(res.message),
                  iterations=t.gen, evaluations=objective.evaluations,
                  history=t.hist.entries, started=started, extra={"options": used},
                  fit_status=fit_status)
