"""One interface, several backends: ``calibrate(problem, method, **options)``.

A backend is a function ``(problem, u0, *, seed, callback, **options) -> CalibrationResult``
listed in the static table :data:`METHODS`. All backends honour the problem's free-parameter
mask, record a history per iteration/generation and finish through
:func:`calib.solvers.result.finish`. (``cmaes``/``cma`` are imported only when CMA-ES runs.)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from types import MappingProxyType

import numpy as np

from ..errors import ArmcalError, RankDeficientError
from ..problem.linearise import rank_at
from ..problem.residuals import Problem
from .cmaes import cma_es
from .de import differential_evolution
from .ga import general_ga, normalized_ga
from .hybrid import hybrid
from .lm import levenberg_marquardt
from .options import options_for
from .result import CalibrationResult

#: the population (global) methods; each also exists as ``NAME+lm`` (then LM from its best)
GLOBAL_METHODS: dict[str, Callable[..., CalibrationResult]] = {
    "ga": general_ga, "nga": normalized_ga, "cmaes": cma_es, "de": differential_evolution}

#: every method by name (read-only)
METHODS = MappingProxyType({
    "lm": levenberg_marquardt,
    **GLOBAL_METHODS,
    **{f"{name}+lm": hybrid(name, fn) for name, fn in GLOBAL_METHODS.items()},
})


def calibrate(problem: Problem, method: str = "lm", u0=None, *, seed: int | None = None,
              callback=None, **options) -> CalibrationResult:
    """Run calibrator ``method`` on ``problem`` from ``u0`` (default: nominal + fitted centres)."""
    try:
        fn = METHODS[method]
    except KeyError:
        raise ArmcalError(
            f"unknown method {method!r}; expected one of: {', '.join(sorted(METHODS))}"
        ) from None
    options_for(method, **options)  # every option checked before anything runs
    if method in GLOBAL_METHODS and problem.model.terms:
        raise ArmcalError(f"{method}: the population methods calibrate geometric models only; "
                          f"model {problem.model.name} has error terms: use lm or {method}+lm")
    rank = check_informative(problem, u0)
    res = fn(problem, u0, seed=seed, callback=callback, **options)
    # one rank: the data's at the start, the rank rule of calib.linalg.subspace -- what
    # `armcal identify` reports for the same touches (the covariance keeps its own subspace)
    return replace(res, rank=rank) if rank >= 0 else res


def check_informative(problem: Problem, u0=None) -> int:
    """Rank of the column-scaled Jacobian at the start; RankDeficientError when the touches
    determine nothing about the arm (rank no larger than the artifact unknowns)."""
    u = problem.initial() if u0 is None else np.asarray(u0, dtype=float)
    if u.shape != (problem.n_unknowns,):
        return -1  # the backend reports the bad start vector
    rank = rank_at(problem, u)
    artifact_unknowns = problem.n_unknowns - problem.n_free
    if rank <= artifact_unknowns:
        raise RankDeficientError(
            f"{problem.data.source}: the touches determine no kinematic parameter (rank "
            f"{rank} of {problem.n_unknowns} unknowns, {artifact_unknowns} of them artifact "
            "centres/points/radius); probe more placements or more of each sphere")
    return rank
