"""CMA-ES (the ``cma`` package, ask/tell) on the paper's f, centres solved per individual.

Search coordinates are the normalised z of :class:`calib.population.SearchSpace`
(``x = start + z * half_width``), started at z = 0 (the start point) with step ``sigma0``.
``bounds=True`` confines z to [-1, 1] (the GA's box); by default the search is unbounded, as
CMA-ES needs no box. f of a whole generation is one batched evaluation.

Seeds: cma treats seed 0/None as "from the clock", so the cma seed is drawn from
``numpy.random.default_rng(seed)`` (always >= 1); the same seed gives the same run. Note that
cma seeds numpy's *global* generator with it.
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from .errors import ArmcalError
from .population import (
    History,
    PopulationObjective,
    SearchSpace,
    check_options,
    check_range,
    start_vector,
)
from .residuals import Problem
from .result import CalibrationResult, finish

#: cma stop reasons that mean "converged" (everything else but maxiter/ftarget: "stalled")
_CONVERGED = {"tolfun", "tolx", "tolfunhist", "tolfunrel", "tolflatfitness"}


def cma_es(problem: Problem, u0: np.ndarray | None = None, *, seed: int | None = None,
           callback=None, max_generations: int = 1000, population: int | None = None,
           sigma0: float = 0.3, target_um: float | None = None, tolfun_um: float = 1e-6,
           tolx: float = 1e-9, bounds: bool = False, half_width=None,
           cma_options: dict | None = None, method: str = "cmaes",
           **unknown) -> CalibrationResult:
    """Minimise f with CMA-ES.

    population: offspring per generation (default cma's 4 + 3 ln n); sigma0: initial step in
    units of the half-widths; target_um: stop when f <= target (default: none);
    tolfun_um: stop when f changes less than this [um] (cma ``tolfun``); tolx: in z units;
    cma_options: passed to ``cma.CMAOptions`` last (e.g. ``{"tolstagnation": 0}``).
    """
    import cma

    if "max_iterations" in unknown:  # the common interface's name for the cap
        max_generations = unknown.pop("max_iterations")
    check_options(method, unknown)
    gmax = check_range(method, "max_generations", max_generations, 1, 10**7, integer=True)
    lam = None if population is None else check_range(method, "population", population, 2,
                                                      100000, integer=True)
    sigma0 = check_range(method, "sigma0", sigma0, 1e-12, 1e6)
    target = None if target_um is None else check_range(method, "target_um", target_um, 0.0)
    tolfun = check_range(method, "tolfun_um", tolfun_um, 0.0) * 1e-6
    tolx = check_range(method, "tolx", tolx, 0.0)
    if cma_options is not None and not isinstance(cma_options, dict):
        check_options(method, {"cma_options (must be a dict)": cma_options})
    started = time.perf_counter()
    u_start = start_vector(problem, u0, method)
    space = SearchSpace(problem, u_start[: problem.n_free], half_width, method)
    objective = PopulationObjective(problem)
    rng = np.random.default_rng(seed)
    opts = {
        "seed": int(rng.integers(1, 2**31 - 1)),
        "maxiter": gmax,
        "tolfun": tolfun,
        "tolx": tolx,
        "verbose": -9,
        "verb_disp": 0,
        "verb_log": 0,
        "verb_filenameprefix": "",
    }
    if target is not None:
        opts["ftarget"] = target * 1e-6
    if lam is not None:
        opts["popsize"] = lam
    if bounds:
        opts["bounds"] = [-1.0, 1.0]
    opts.update(cma_options or {})
    hist = History(callback)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            es = cma.CMAEvolutionStrategy(np.zeros(space.n), sigma0, opts)
        except ValueError as e:  # cma's message lists every valid option: keep one line
            raise ArmcalError(f"{method}: cma_options: {str(e).splitlines()[0]}") from None
    best_f, best_u = np.inf, None
    gen = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # cma warns on flat fitness, which sphere data has
        while not es.stop():
            Z = np.asarray(es.ask())
            f, U = objective.solve(space.from_z(Z))
            es.tell(list(Z), f.tolist())
            gen += 1
            ib = int(np.argmin(f))
            if f[ib] < best_f:
                best_f, best_u = float(f[ib]), U[ib].copy()
            hist.record(gen, best_f, objective.evaluations,
                        population_best_um=float(f[ib]) * 1e6, sigma=float(es.sigma))
    reasons = dict(es.stop())
    if "ftarget" in reasons:
        status = "target_reached"
    elif "maxiter" in reasons:
        status = "max_iterations"
    elif set(reasons) & _CONVERGED:
        status = "converged"
    else:
        status = "stalled"
    if best_u is None or not np.isfinite(best_f):
        status = "failed"
        best_u = u_start
    message = "cma stop: " + ", ".join(f"{k}={v}" for k, v in reasons.items())
    return finish(problem, best_u, method=method, status=status, message=message,
                  iterations=gen, evaluations=objective.evaluations, history=hist.entries,
                  started=started,
                  extra={"options": dict(max_generations=gmax, population=es.popsize,
                                         sigma0=sigma0, target_um=target, tolfun_um=tolfun_um,
                                         tolx=tolx, bounds=bounds,
                                         half_width=space.half_width.tolist())})
