"""What the population methods (GAs, CMA-ES, DE) share: the search space and a batched f.

The population methods search only the *free model parameters*. The remaining unknowns of a
:class:`calib.problem.residuals.Problem` -- sphere centres, fixed points, a shared radius -- are
solved for each individual (its best sphere fit), as the paper's f implies: f of a parameter
set is the RMS residual of its tips against their own best-fitting sphere(s).

:class:`SearchSpace` maps normalised coordinates ``z`` in [-1, 1] (or genes ``s = (z + 1) / 2``
in [0, 1], the paper's normalisation) to free parameters: ``x = centre + z * half_width``.

:class:`PopulationObjective` evaluates f for a whole population at once: one compiled call
(:mod:`calib.solvers.popkernel`: FK with the touches' joint terms computed once, then the
per-individual fits).
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import ArmcalError
from ..problem.residuals import Problem
from .popkernel import FIT, PopulationEvaluator

#: default half-width of the search range around the start, per parameter kind [SI]
DEFAULT_HALF_WIDTH = {"angle": np.radians(0.2), "length": 0.2e-3, "ratio": 5e-4}


# ------------------------------------------------------------------------------ start
def start_vector(problem: Problem, u0, method: str) -> np.ndarray:
    """``u0`` checked (shape, finite) or the problem's default start."""
    if problem.external_labels:
        raise ArmcalError(f"{method}: the population methods do not solve the registration of "
                          "external measurements; use lm")
    if u0 is None:
        return problem.initial()
    u0 = np.asarray(u0, dtype=float)
    if u0.shape != (problem.n_unknowns,) or not np.all(np.isfinite(u0)):
        raise ArmcalError(f"{method}: u0 must be {problem.n_unknowns} finite unknowns, "
                          f"got shape {u0.shape}")
    return u0


# ---------------------------------------------------------------------------- search space
class SearchSpace:
    """Box around ``centre`` (the free parameters of the start) of half-widths ``half_width``.

    half_width: None (defaults per kind, :data:`DEFAULT_HALF_WIDTH`), a dict kind -> value
    [SI], or an array (n_free,) [SI] for the free parameters.
    """

    def __init__(self, problem: Problem, centre: np.ndarray, half_width=None,
                 method: str = "search"):
        kinds = [p.kind for p, f in zip(problem.model.parameters, problem.free, strict=True)
                 if f]
        if half_width is None or isinstance(half_width, dict):
            hw = dict(DEFAULT_HALF_WIDTH)
            if half_width:
                bad = set(half_width) - set(hw)
                if bad:
                    raise ArmcalError(f"{method}: half_width kinds {sorted(bad)}; expected "
                                      f"some of {sorted(hw)}")
                hw.update(half_width)
            w = np.array([hw[k] for k in kinds], dtype=float)
        else:
            w = np.asarray(half_width, dtype=float)
            if w.shape != (len(kinds),):
                raise ArmcalError(f"{method}: half_width must be a dict per kind or "
                                  f"{len(kinds)} values (one per free parameter)")
        if not np.all(np.isfinite(w) & (w > 0)):
            raise ArmcalError(f"{method}: half_width values must be finite and > 0")
        self.centre = np.asarray(centre, dtype=float).copy()
        self.half_width = w

    @property
    def n(self) -> int:
        return self.centre.size

    def from_z(self, z: np.ndarray) -> np.ndarray:
        """Free parameters (..., n) from normalised z (..., n) in [-1, 1]."""
        return self.centre + np.asarray(z) * self.half_width

    def from_genes(self, s: np.ndarray) -> np.ndarray:
        """Free parameters (..., n) from genes s (..., n) in [0, 1] (s = 0.5 is the centre)."""
        return self.from_z(2.0 * np.asarray(s) - 1.0)


# ----------------------------------------------------------------------------- objective
class PopulationObjective:
    """The paper's f for many parameter sets at once, inner unknowns solved per individual.

    ``f(x)`` for free parameters x (B, n_free) is the RMS of all unweighted residuals with the
    individual's best-fitting sphere centres (shared radius if fitted) and fixed points (mean
    of its tips); for sphere-only problems this is exactly the paper's f. Calibrated lengths,
    if any, are evaluated at those per-sphere centres (not jointly optimised). Problem weights
    (``joint_sigma``) are not used: the population methods minimise the paper's unweighted f.
    The work is one compiled call (:mod:`calib.solvers.popkernel`).
    """

    def __init__(self, problem: Problem, fit: tuple = FIT, capacity: int = 64):
        self.problem = problem
        self.fit = fit
        self.evaluations = 0
        self._capacity = int(capacity)
        self._evaluator = None

    def evaluator(self, capacity: int) -> PopulationEvaluator:
        """The compiled evaluator, with room for at least ``capacity`` individuals."""
        if self._evaluator is None or self._evaluator.capacity < capacity:
            self._capacity = max(self._capacity, int(capacity))
            self._evaluator = PopulationEvaluator(self.problem, self._capacity, self.fit)
        return self._evaluator

    def _evaluate(self, x: np.ndarray):
        """x as (B, n_free) and the evaluator's (f, centres, radii, points) for it."""
        p = self.problem
        x = np.atleast_2d(np.asarray(x, dtype=float))
        params = np.repeat(p.nominal[None], x.shape[0], axis=0)
        params[:, p.free] = x
        self.evaluations += x.shape[0]
        return x, *self.evaluator(x.shape[0]).evaluate(params)

    def solve(self, x: np.ndarray):
        """(f (B,), u (B, n_unknowns)) for free parameters x (B, n_free) [SI]."""
        x, f, centres, rad, points = self._evaluate(x)
        B = x.shape[0]
        parts = [x, centres.reshape(B, -1), points.reshape(B, -1)]
        if self.problem.fit_radius:
            parts.append(rad[:, :1])
        return f, np.concatenate(parts, axis=1)

    def solve_best(self, x: np.ndarray):
        """(f (B,), index of the smallest f, its unknowns (n_unknowns,)) for free parameters
        x (B, n_free): :meth:`solve` without building every individual's unknowns."""
        x, f, centres, rad, points = self._evaluate(x)
        ib = int(np.argmin(f))
        parts = [x[ib], centres[ib].ravel(), points[ib].ravel()]
        if self.problem.fit_radius:
            parts.append(rad[ib, :1])
        return f, ib, np.concatenate(parts)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.solve(x)[0]


class History:
    """Per-generation history entries (and the user's callback)."""

    def __init__(self, callback=None):
        self.entries: list[dict] = []
        self.callback = callback
        self.started = time.perf_counter()
        self.best = np.inf

    def record(self, iteration: int, best_f: float, evaluations: int, seconds=None,
               **extra) -> dict:
        """Append the entry of ``iteration`` (seconds: since the start, default now)."""
        self.best = min(self.best, best_f)
        if seconds is None:
            seconds = time.perf_counter() - self.started
        entry = dict(iteration=int(iteration), rms_um=self.best * 1e6,
                     evaluations=int(evaluations), seconds=float(seconds), **extra)
        self.entries.append(entry)
        if self.callback:
            self.callback(entry)
        return entry
