"""One interface, several backends: ``calibrate(problem, method, **options)``.

A backend is a function ``(problem, u0, *, seed, callback, **options) -> CalibrationResult``
registered in :data:`METHODS`. All backends honour the problem's free-parameter mask, record a
history per iteration/generation and finish through :func:`calib.result.finish`.
"""

from __future__ import annotations

from collections.abc import Callable

from .errors import ArmcalError
from .lm import levenberg_marquardt
from .residuals import Problem
from .result import CalibrationResult

METHODS: dict[str, Callable[..., CalibrationResult]] = {"lm": levenberg_marquardt}


def register(name: str, fn: Callable[..., CalibrationResult]) -> None:
    METHODS[name] = fn


def _load_optional_backends() -> None:
    try:  # population methods live in their own module (paper GAs, CMA-ES, DE, hybrids)
        from . import evolution  # noqa: F401
    except ImportError as e:  # pragma: no cover - only when the module is absent
        if "evolution" not in str(e):
            raise


def calibrate(problem: Problem, method: str = "lm", u0=None, *, seed: int | None = None,
              callback=None, **options) -> CalibrationResult:
    """Run calibrator ``method`` on ``problem`` from ``u0`` (default: nominal + fitted centres)."""
    _load_optional_backends()
    try:
        fn = METHODS[method]
    except KeyError:
        raise ArmcalError(
            f"unknown method {method!r}; expected one of: {', '.join(sorted(METHODS))}"
        ) from None
    return fn(problem, u0, seed=seed, callback=callback, **options)
