"""CMA-ES on the paper's f, centres solved per individual: the ``cmaes`` or the ``cma`` package.

Search coordinates are the normalised z of :class:`calib.solvers.population.SearchSpace`
(``x = start + z * half_width``), started at z = 0 (the start point) with step ``sigma0``.
``bounds=True`` confines z to [-1, 1] (the GA's box); by default the search is unbounded, as
CMA-ES needs no box. f of a whole generation is one batched evaluation.

Library (option ``library``). Default ``"cmaes"`` (the ``cmaes`` package, ask/tell): over 20
seeds of the paper's problem, with the same population (13) and generations, it reaches
1.01 x the LM floor and 10 um in as many generations as ``cma`` (medians 329 vs 332 and
120 vs 143, 95 % bootstrap intervals overlapping) in 0.6 x the time per generation
(``benchmarks/cmaes_compare.py``; docs/calibration.md). ``"cma"`` keeps the ``cma`` package
(``cma_options`` is passed to ``cma.CMAOptions``; only with this library).

Stopping: ``max_generations``, ``target_um`` and the library's own rules (``library_stops``;
False: none of them). ``tolfun_um`` [um] and ``tolx`` (z units) are the libraries' function-
range and step tolerances (cma: ``tolfun``, ``tolx``; cmaes: its ``_tolfun``, ``_tolx``
thresholds, set on the optimiser as it has no constructor argument for them).

Seeds: cma treats seed 0/None as "from the clock", so the library seed is drawn from
``numpy.random.default_rng(seed)`` (always >= 1); the same seed gives the same run. (cma
seeds numpy's *global* generator with it.)
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from ..errors import ArmcalError
from ..problem.residuals import Problem
from .options import CMAESOptions
from .population import History, PopulationObjective, SearchSpace, start_vector
from .result import CalibrationResult, finish

#: cma stop reasons that mean "converged" (everything else but maxiter/ftarget: "stalled"),
#: and the ``fit_status`` each gives
_CONVERGED = {"tolfun": "converged_ftol", "tolx": "converged_xtol",
              "tolfunhist": "converged_ftol", "tolfunrel": "converged_ftol",
              "tolflatfitness": "converged_ftol"}
#: ``status`` -> ``fit_status`` for the stops both libraries share
_SHARED_FIT = {"target_reached": "target_reached", "max_iterations": "generation_cap",
               "failed": "failed", "stalled": "stalled"}
#: cma's rules switched off (``library_stops=False``)
_CMA_NO_STOP = {"tolfun": 0, "tolx": 0, "tolfunhist": 0, "tolfunrel": 0,
                "tolstagnation": 10**9, "tolflatfitness": 10**9, "tolconditioncov": 0,
                "tolupsigma": 1e300}


def cma_es(problem: Problem, u0: np.ndarray | None = None, *, seed: int | None = None,
           callback=None, method: str = "cmaes", **options) -> CalibrationResult:
    """Minimise f with CMA-ES (options: :class:`calib.solvers.options.CMAESOptions`).

    population: offspring per generation (default 4 + 3 ln n); sigma0: initial step in
    units of the half-widths; target_um: stop when f <= target (default: none).
    """
    opts = CMAESOptions.from_kwargs(method, **options)
    if opts.cma_options is not None and opts.library != "cma":
        raise ArmcalError(f"{method}: option cma_options needs library='cma'")
    started = time.perf_counter()
    u_start = start_vector(problem, u0, method)
    space = SearchSpace(problem, u_start[: problem.n_free], opts.half_width, method)
    objective = PopulationObjective(problem)
    lib_seed = int(np.random.default_rng(seed).integers(1, 2**31 - 1))
    es = (_CmaStrategy if opts.library == "cma" else _CmaesStrategy)(space.n, opts, lib_seed,
                                                                     method)
    hist = History(callback)
    best_f, best_u, gen = _iterate(es, space, objective, hist, opts)
    status, message, fit_status = es.status(gen, best_f, opts)
    if best_u is None or not np.isfinite(best_f):
        status, best_u, fit_status = "failed", u_start, "failed"
    used = dict(opts.as_dict(), population=es.popsize, half_width=space.half_width.tolist())
    return finish(problem, best_u, method=method, status=status, message=message,
                  iterations=gen, evaluations=objective.evaluations, history=hist.entries,
                  started=started, extra={"options": used}, fit_status=fit_status)


def _iterate(es, space, objective, hist, opts):
    """Ask/tell until a rule stops: (best f, its unknowns, generations)."""
    best_f, best_u, gen = np.inf, None, 0
    target = None if opts.target_um is None else opts.target_um * 1e-6
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # cma warns on flat fitness, which sphere data has
        while gen < opts.max_generations and not (target is not None and best_f <= target):
            if opts.library_stops and es.stop():
                break
            Z = es.ask()
            f, ib, u = objective.solve_best(space.from_z(Z))
            es.tell(Z, f)
            gen += 1
            if f[ib] < best_f:
                best_f, best_u = float(f[ib]), u
            hist.record(gen, best_f, objective.evaluations,
                        population_best_um=float(f[ib]) * 1e6, sigma=es.sigma)
    return best_f, best_u, gen


def _status_common(gen, best_f, opts):
    if opts.target_um is not None and best_f * 1e6 <= opts.target_um:
        return "target_reached"
    if gen >= opts.max_generations:
        return "max_iterations"
    return None


class _CmaesStrategy:
    """The ``cmaes`` package's CMA driven ask/tell (one generation = population asks)."""

    def __init__(self, n: int, opts: CMAESOptions, seed: int, method: str):
        from cmaes import CMA

        bounds = np.tile([-1.0, 1.0], (n, 1)) if opts.bounds else None
        self.opt = CMA(mean=np.zeros(n), sigma=opts.sigma0, bounds=bounds, seed=seed,
                       population_size=opts.population)
        self.opt._tolfun = opts.tolfun_um * 1e-6  # no constructor argument for these
        self.opt._tolx = opts.tolx
        self.popsize = self.opt.population_size
        self.stopped = False

    @property
    def sigma(self) -> float:
        return float(self.opt._sigma)

    def stop(self) -> bool:
        self.stopped = bool(self.opt.should_stop())
        return self.stopped

    def ask(self) -> np.ndarray:
        return np.array([self.opt.ask() for _ in range(self.popsize)])

    def tell(self, Z, f) -> None:
        self.opt.tell(list(zip(Z, f.tolist(), strict=True)))

    def status(self, gen, best_f, opts):
        """(status, message, fit_status) after ``gen`` generations."""
        common = _status_common(gen, best_f, opts)
        if common:
            return common, f"cmaes: {common} after {gen} generations", _SHARED_FIT[common]
        rule = self.stop_rule()
        fit = {"tolfun": "converged_ftol", "tolx": "converged_xtol"}.get(rule, "stalled")
        return ("converged" if fit != "stalled" else "stalled",
                f"cmaes stop rule {rule} after {gen} generations", fit)

    def stop_rule(self) -> str:
        """Which of the ``cmaes`` package's stopping rules (``CMA.should_stop``, in its
        order) holds: tolfun (range of recent f), tolx (step), tolxup (divergence),
        noeffect (steps below the mean's resolution), conditioncov, or none."""
        o = self.opt
        B, D = o._eigen_decomposition()
        dC = np.diag(o._C)
        if o.generation > o._funhist_term and np.ptp(o._funhist_values) < o._tolfun:
            return "tolfun"
        if np.all(o._sigma * dC < o._tolx) and np.all(o._sigma * o._pc < o._tolx):
            return "tolx"
        if o._sigma * np.max(D) > o._tolxup:
            return "tolxup"
        if np.any(o._mean == o._mean + 0.2 * o._sigma * np.sqrt(dC)):
            return "noeffect"
        if np.max(D) / np.min(D) > o._tolconditioncov:
            return "conditioncov"
        return "none"


class _CmaStrategy:
    """The ``cma`` package's CMAEvolutionStrategy, ask/tell."""

    def __init__(self, n: int, opts: CMAESOptions, seed: int, method: str):
        import cma

        o = {"seed": seed, "maxiter": opts.max_generations, "tolfun": opts.tolfun_um * 1e-6,
             "tolx": opts.tolx, "verbose": -9, "verb_disp": 0, "verb_log": 0,
             "verb_filenameprefix": ""}
        if opts.target_um is not None:
            o["ftarget"] = opts.target_um * 1e-6
        if opts.population is not None:
            o["popsize"] = opts.population
        if opts.bounds:
            o["bounds"] = [-1.0, 1.0]
        if not opts.library_stops:
            o.update(_CMA_NO_STOP)
        o.update(opts.cma_options or {})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                self.es = cma.CMAEvolutionStrategy(np.zeros(n), opts.sigma0, o)
            except ValueError as e:  # cma's message lists every valid option: keep one line
                raise ArmcalError(f"{method}: cma_options: {str(e).splitlines()[0]}") from None
        self.popsize = self.es.popsize

    @property
    def sigma(self) -> float:
        return float(self.es.sigma)

    def stop(self) -> bool:
        return bool(self.es.stop())

    def ask(self) -> np.ndarray:
        return np.asarray(self.es.ask())

    def tell(self, Z, f) -> None:
        self.es.tell(list(Z), f.tolist())

    def status(self, gen, best_f, opts):
        reasons = dict(self.es.stop())
        message = "cma stop: " + ", ".join(f"{k}={v}" for k, v in reasons.items())
        common = _status_common(gen, best_f, opts)
        if common or "ftarget" in reasons or "maxiter" in reasons:
            status = common or ("target_reached" if "ftarget" in reasons else "max_iterations")
            return status, message, _SHARED_FIT[status]
        hit = [_CONVERGED[k] for k in reasons if k in _CONVERGED]
        return ("converged", message, hit[0]) if hit else ("stalled", message, "stalled")
