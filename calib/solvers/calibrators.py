"""One interface, several backends: ``calibrate(problem, method, **options)``.

A backend is a function ``(problem, u0, *, seed, callback, **options) -> CalibrationResult``
listed in the static table :data:`METHODS`. All backends honour the problem's free-parameter
mask, record a history per iteration/generation and finish through
:func:`calib.solvers.result.finish`. A backend's module is imported when the method is first
looked up: LM alone never loads the population kernels (numba) or CMA-ES.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import replace

import numpy as np

from ..errors import ArmcalError, RankDeficientError
from ..problem.linearise import rank_at
from ..problem.residuals import Problem
from .options import options_for
from .result import CalibrationResult

#: the population (global) methods -> (module, function); each also exists as ``NAME+lm``
GLOBAL_METHODS: dict[str, tuple[str, str]] = {
    "ga": ("ga", "general_ga"), "nga": ("ga", "normalized_ga"), "cmaes": ("cmaes", "cma_es"),
    "de": ("de", "differential_evolution")}
_LOCAL_METHODS = {"lm": ("lm", "levenberg_marquardt")}


class _Methods(Mapping):
    """Every method by name (read-only); a backend's module is imported on first lookup."""

    _names = (*_LOCAL_METHODS, *GLOBAL_METHODS, *(f"{n}+lm" for n in GLOBAL_METHODS))

    def __init__(self) -> None:
        self._loaded: dict[str, Callable[..., CalibrationResult]] = {}

    def __getitem__(self, name: str) -> Callable[..., CalibrationResult]:
        if name not in self._names:
            raise KeyError(name)
        if name not in self._loaded:
            self._loaded[name] = self._load(name)
        return self._loaded[name]

    @staticmethod
    def _load(name: str) -> Callable[..., CalibrationResult]:
        base = name.removesuffix("+lm")
        module, function = {**_LOCAL_METHODS, **GLOBAL_METHODS}[base]
        fn = getattr(importlib.import_module(f"{__package__}.{module}"), function)
        if base == name:
            return fn
        from .hybrid import hybrid

        return hybrid(base, fn)

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


#: every method by name (read-only)
METHODS = _Methods()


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
