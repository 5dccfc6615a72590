"""One result type for every calibrator, and the finishing step they all share."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from ..linalg.subspace import RCOND, scaled_svd
from ..problem.linearise import block_covariance, use_blocks
from ..problem.residuals import Problem

#: why a fit stopped (``fit_status``) -> whether that is convergence (docs/calibration.md,
#: "Why a fit stopped")
FIT_STATUSES = MappingProxyType({
    "converged_ftol": True,  # relative decrease of the cost / range of f below its tolerance
    "converged_xtol": True,  # step / search distribution's spread below its tolerance
    "converged_minimum": True,  # LM: no step decreases the cost (a numerical minimum)
    "target_reached": True,  # a population method's f reached its target (its stopping rule)
    "iteration_cap": False,  # LM stopped at max_iterations
    "generation_cap": False,  # a population method stopped at max_generations
    "stalled": False,  # stopped by a rule that is not convergence (stagnation, conditioning)
    "failed": False,  # no finite objective
})


def is_converged(fit_status: str) -> bool:
    """Whether a ``fit_status`` (:data:`FIT_STATUSES`) means the fit converged."""
    return bool(FIT_STATUSES.get(fit_status, False))


@dataclass(frozen=True)
class CalibrationResult:
    """What a calibrator found.

    params: (P,) all model parameters (fixed ones at their nominal) [SI];
    centres: {label: (3,)} [m]; radii: {label: r} [m]; points: {label: (3,)} [m];
    status: 'converged' | 'max_iterations' | 'target_reached' | 'stalled' | 'failed';
    fit_status: why it stopped, one of :data:`FIT_STATUSES` (``converged``: whether that
    is convergence);
    history: one dict per iteration/generation with at least ``iteration``, ``rms_um`` (the
    paper's f for the best parameters so far), ``evaluations``, ``seconds``;
    residuals: (m,) unweighted residuals [m] at the solution (touch order of the Problem);
    covariance: (P, P) covariance of the parameters on the identifiable subspace (zeros for
    fixed parameters and unidentifiable directions), None where not meaningful;
    rank / n_unknowns: of the column-scaled Jacobian (the rank rule); ``calibrate`` reports
    the data's rank at the start, the rank ``armcal identify`` reports for the same touches
    (``finish`` leaves the rank at the solution, whose subspace the covariance uses);
    problem: the problem as solved -- the calibrator's own copy of the one it was given (which
    it never changes), with the loads' reference at the solution and the terms' priors it
    used: what covariance, rank and floors at the solution are computed with.
    """

    method: str
    model_name: str
    params: np.ndarray
    centres: dict
    radii: dict
    points: dict
    status: str
    message: str
    iterations: int
    evaluations: int
    history: list
    rms: float
    residuals: np.ndarray
    covariance: np.ndarray | None
    rank: int
    n_unknowns: int
    u: np.ndarray
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)
    fit_status: str = "failed"
    #: {instrument label: (R (3, 3), t (3,) [m])}: registrations of external measurements
    registrations: dict = field(default_factory=dict)
    problem: Problem | None = field(default=None, repr=False, compare=False)

    @property
    def rms_um(self) -> float:
        return self.rms * 1e6

    @property
    def converged(self) -> bool:
        return is_converged(self.fit_status)


def covariance(problem: Problem, u: np.ndarray, rcond: float = RCOND):
    """Parameter covariance (P, P) on the identifiable subspace and the rank.

    sigma^2 = |r|^2 / (m - rank) (|r|^2, not scipy's cost = |r|^2 / 2); the inverse is the
    pseudo-inverse on the retained singular directions only.
    """
    if use_blocks(problem):
        return block_covariance(problem, u, rcond)
    r, J = problem.jacobian(u)
    U, S, Vt, keep = scaled_svd(problem, J, rcond)
    rank = int(keep.sum())
    dof = max(problem.n_residuals - rank, 1)
    sigma2 = float(r @ r) / dof
    V = Vt[keep].T / S[keep]
    cov_z = sigma2 * (V @ V.T)
    s = problem.column_scales
    cov_u = cov_z * np.outer(s, s)
    P = problem.model.n_params
    cov = np.zeros((P, P))
    idx = np.flatnonzero(problem.free)
    cov[np.ix_(idx, idx)] = cov_u[: problem.n_free, : problem.n_free]
    return cov, rank


def finish(problem: Problem, u: np.ndarray, *, method: str, status: str, message: str,
           iterations: int, evaluations: int, history: list, started: float, fit_status: str,
           with_covariance: bool = True, extra: dict | None = None) -> CalibrationResult:
    """Build the result: split unknowns, residuals, f, covariance, rank."""
    if fit_status not in FIT_STATUSES:
        raise ValueError(f"fit_status {fit_status!r} not one of {', '.join(FIT_STATUSES)}")
    params, centres, points, radii = problem.split(u)
    raw = problem.raw_residuals(u)
    cov, rank = covariance(problem, u) if with_covariance else (None, -1)
    return CalibrationResult(
        method=method,
        model_name=problem.model.name,
        params=params,
        centres={lab: centres[k] for k, lab in enumerate(problem.sphere_labels)},
        radii={lab: float(radii[k]) for k, lab in enumerate(problem.sphere_labels)},
        points={lab: points[k] for k, lab in enumerate(problem.point_labels)},
        status=status,
        message=message,
        iterations=iterations,
        evaluations=evaluations,
        history=history,
        rms=objective(problem, u),
        residuals=raw,
        covariance=cov,
        rank=rank,
        n_unknowns=problem.n_unknowns,
        u=np.asarray(u, dtype=float).copy(),
        seconds=time.perf_counter() - started,
        extra=extra or {},
        fit_status=fit_status,
        registrations=_registrations(problem, u),
        problem=problem.copy(),
    )


def _registrations(problem: Problem, u: np.ndarray) -> dict:
    if not problem.external_labels:
        return {}
    R, t = problem.registration_transforms(u)
    return {lab: (R[k], t[k]) for k, lab in enumerate(problem.external_labels)}


def objective(problem: Problem, u: np.ndarray) -> float:
    """The paper's f [m] (RMS sphere residual); RMS of all residuals if no sphere was touched."""
    if len(problem.sphere_rows):
        return problem.sphere_rms(u)
    r = problem.raw_residuals(u)
    return float(np.sqrt(np.mean(r**2)))
