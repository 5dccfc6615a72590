"""Levenberg-Marquardt with analytic Jacobian, column scaling and rank handling.

Steps are taken in the column-scaled unknowns (angles per mrad, lengths per mm) and only in
the span of singular directions above ``rcond`` x the largest: unidentifiable directions
are never moved along (a minimum-norm step), so a rank-deficient model neither diverges nor
drifts. Robust losses (``soft_l1``, ``huber``) are handled by iteratively reweighting. The
linear algebra goes through :mod:`calib.problem.linearise`: dense below its thresholds, the block
(Schur) path for many artifacts, whose cost grows linearly with them.

Models with error terms (:mod:`calib.terms.model`): the geometry is fitted first (the base model),
then the terms' empirical-Bayes priors are estimated from its residuals (``term_priors``),
and everything is fitted together while the loads' reference follows the solution.
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import ArmcalError
from ..problem.linearise import linearise, restricted_system
from ..problem.residuals import REFERENCE_TOL, Problem
from ..terms.priors import estimate_priors
from .options import LOSSES, LMOptions
from .result import CalibrationResult, finish, objective

#: how often the loads of error terms may be moved to the solution (then refitted), and how
#: many of the first steps move them too
MAX_REFERENCE_MOVES = 3
EARLY_REFERENCE_MOVES = 2
#: damping floor (x the largest squared singular value) for models with error terms, whose
#: weakly determined directions would otherwise crawl (geometric models keep 1e-12)
LAMBDA_FLOOR_TERMS = 1e-16
LAMBDA_FLOOR = 1e-12
#: tries of a step with growing damping before the fit counts as at a minimum
STEP_TRIES = 30


def _loss(z: np.ndarray, loss: str):
    """rho(z) and rho'(z) for z = (r / f_scale)^2 (scipy's convention)."""
    if loss == "linear":
        return z, np.ones_like(z)
    if loss == "soft_l1":
        t = np.sqrt(1.0 + z)
        return 2.0 * (t - 1.0), 1.0 / t
    if loss == "huber":
        small = z <= 1.0
        sz = np.sqrt(np.maximum(z, 1e-300))
        return np.where(small, z, 2.0 * sz - 1.0), np.where(small, 1.0, 1.0 / sz)
    raise ArmcalError(f"unknown loss {loss!r}; expected one of: {', '.join(LOSSES)}")


class _Robust:
    """The robust cost 0.5 f_scale^2 sum rho((r / f_scale)^2) and the IRLS row weights."""

    def __init__(self, loss: str, f_scale: float):
        self.loss, self.fs2 = loss, f_scale**2

    def __call__(self, r: np.ndarray):
        rho, drho = _loss(r**2 / self.fs2, self.loss)
        return 0.5 * self.fs2 * rho.sum(), np.sqrt(drho)


def levenberg_marquardt(problem: Problem, u0: np.ndarray | None = None, *, callback=None,
                        seed: int | None = None, **options) -> CalibrationResult:
    """Minimise the problem's residuals from ``u0`` (default: nominal with fitted centres).

    options: :class:`calib.solvers.options.LMOptions` (``max_iterations``, ``ftol``, ``xtol``,
    ``rcond``, ``loss``, ``f_scale`` [m], ``term_priors``). callback(entry) is called with
    each history entry. ``seed`` is accepted for the common calibrator interface; LM draws
    nothing at random. ``problem`` is never changed: LM moves the loads' reference and sets
    the terms' priors on a copy of its own (the result's ``problem``).
    """
    started = time.perf_counter()
    opts = LMOptions.from_kwargs("lm", **options)
    problem = problem.copy()
    _check_start(problem, u0)
    n0, e0, history = 0, 0, []
    if problem.model.terms:  # geometry first: the terms then fit small residuals
        first = _fit_geometry(problem, u0, opts, callback)
        n0, e0, history = first.iterations, first.evaluations, list(first.history)
        u0 = problem.lift(problem.geometric(), first.u)
    if u0 is not None and problem.model.compliance:
        problem.set_reference(u0)
    if u0 is not None and problem.model.terms:
        problem.set_priors(estimate_priors(problem, u0) if opts.term_priors == "auto"
                           else None)
    u = problem.initial() if u0 is None else np.asarray(u0, dtype=float).copy()
    _check_start(problem, u)
    run = _Iterations(problem, opts, callback, history, n0, e0, started)
    u = run.until_converged(u)
    if problem.model.compliance:  # report the state whose loads are those of its geometry
        problem.set_reference(u)
    extra = ({"term_priors": problem.priors.to_json()} if problem.priors is not None else {})
    return finish(problem, u, method="lm", status=run.status, message=run.message,
                  iterations=n0 + run.it, evaluations=e0 + run.nfev, history=run.history,
                  started=started, extra=extra, fit_status=run.fit_status)


def refine(problem: Problem, u0: np.ndarray, *, callback=None, **options) -> CalibrationResult:
    """LM on every unknown at once from ``u0`` (a solution of a nearby problem: the same
    touches re-weighted), without the geometry-first stage of :func:`levenberg_marquardt`;
    a term model's priors are estimated afresh at ``u0`` (``term_priors="auto"``) or left
    off. ``problem`` is never changed."""
    started = time.perf_counter()
    opts = LMOptions.from_kwargs("lm", **options)
    problem = problem.copy()
    _check_start(problem, u0)
    u = np.asarray(u0, dtype=float).copy()
    if problem.model.compliance:
        problem.set_reference(u)
    if problem.model.terms:
        problem.set_priors(estimate_priors(problem, u) if opts.term_priors == "auto" else None)
    run = _Iterations(problem, opts, callback, [], 0, 0, started)
    u = run.until_converged(u)
    if problem.model.compliance:
        problem.set_reference(u)
    extra = ({"term_priors": problem.priors.to_json()} if problem.priors is not None else {})
    return finish(problem, u, method="lm", status=run.status, message=run.message,
                  iterations=run.it, evaluations=run.nfev, history=run.history,
                  started=started, extra=extra, fit_status=run.fit_status)


def _check_start(problem: Problem, u0) -> None:
    if u0 is not None and np.shape(u0) != (problem.n_unknowns,):
        raise ArmcalError(f"lm: u0 must have shape ({problem.n_unknowns},) for this problem "
                          f"(free parameters, centres, points, radius), got {np.shape(u0)}")


def _fit_geometry(problem: Problem, u0, opts: LMOptions, callback) -> CalibrationResult:
    """LM on the base geometric model of ``problem`` (from ``u0``'s geometry and centres)."""
    geo = problem.geometric()
    g0 = None if u0 is None else problem.restrict(geo, np.asarray(u0, dtype=float))
    plain = {k: v for k, v in opts.as_dict().items() if k != "term_priors"}
    return levenberg_marquardt(geo, g0, callback=callback, **plain)


class _Iterations:
    """The LM loop's state: unknowns, cost, damping, the history and how it stopped."""

    def __init__(self, problem: Problem, opts: LMOptions, callback, history, n0, e0, started):
        self.p, self.o, self.callback = problem, opts, callback
        self.history, self.n0, self.e0, self.started = history, n0, e0, started
        self.robust = _Robust(opts.loss, opts.f_scale)
        self.s = problem.column_scales
        self.lam_floor = LAMBDA_FLOOR_TERMS if problem.model.terms else LAMBDA_FLOOR
        self.early = EARLY_REFERENCE_MOVES if problem.model.compliance else 0
        self._capped()
        self.it = self.nfev = self.refreshes = 0
        self.lam = None

    def _capped(self) -> None:
        """The state until a convergence rule holds: stopped at the iteration cap."""
        self.status, self.fit_status = "max_iterations", "iteration_cap"
        self.message = f"stopped after {self.o.max_iterations} iterations"

    def _record(self, u) -> None:
        self.history.append(dict(iteration=self.n0 + self.it, rms_um=objective(self.p, u) * 1e6,
                                 evaluations=self.e0 + self.nfev,
                                 seconds=time.perf_counter() - self.started))
        if self.callback:
            self.callback(self.history[-1])

    def until_converged(self, u: np.ndarray) -> np.ndarray:
        r, J = linearise(self.p, u)
        self.cost, w = self.robust(r)
        self.nfev = 1
        if not self.history:  # entry 0: the start (a term model's history has its geometry's)
            self._record(u)
        while self.it < self.o.max_iterations:
            self.it += 1
            u, done = self._iteration(u, restricted_system(self.p, J, r, w, self.o.rcond))
            moved = False
            if done:  # loads of error terms: re-evaluate at the solution, go on if they moved
                if self.refreshes >= MAX_REFERENCE_MOVES or \
                        self.p.set_reference(u) <= REFERENCE_TOL:
                    break
                self.refreshes += 1
                moved = True
                self._capped()
            elif self.early:
                self.early -= 1
                moved = self.p.set_reference(u) > 0.0
            r, J = linearise(self.p, u)
            self.nfev += 1
            if moved:
                self.cost, w = self.robust(r)
            else:
                w = self.robust(r)[1]
        return u

    def _iteration(self, u: np.ndarray, system) -> tuple[np.ndarray, bool]:
        """One accepted step (damping raised until the cost does not increase): (new u,
        converged?)."""
        if self.lam is None:
            self.lam = 1e-6 * system.smax**2
        for _ in range(STEP_TRIES):
            dz = system.step(self.lam)
            u_new = u + self.s * dz
            self.nfev += 1
            cost_new, _ = self.robust(self.p.residuals(u_new))
            if np.isfinite(cost_new) and cost_new <= self.cost:
                break
            self.lam *= 8.0
        else:
            self.status, self.message = "converged", "no further decrease possible (at a minimum)"
            self.fit_status = "converged_minimum"
            self.it -= 1
            return u, True
        self.lam = max(self.lam / 5.0, self.lam_floor * system.smax**2)
        decrease, step = self.cost - cost_new, float(np.linalg.norm(dz))
        u = u_new
        self._record(u)
        done = True
        if cost_new < 1e-30 or decrease <= self.o.ftol * self.cost:
            self.status, self.message = "converged", "relative decrease of the cost below ftol"
            self.fit_status = "converged_ftol"
        elif step <= self.o.xtol * (self.o.xtol + np.linalg.norm(u / self.s)):
            self.status, self.message = "converged", "step below xtol"
            self.fit_status = "converged_xtol"
        else:
            done = False
        self.cost = cost_new
        return u, done
