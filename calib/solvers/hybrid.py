"""Global-then-local hybrids: a population method, then Levenberg-Marquardt from its best.

The methods (see :data:`calib.solvers.calibrators.METHODS`):

``ga``      the paper's general GA (fixed Pc = 0.65, Pm = 0.05)        -- :mod:`calib.solvers.ga`
``nga``     the paper's normalized GA (adaptive Pc/Pm, De Jong elitism) -- :mod:`calib.solvers.ga`
``cmaes``   CMA-ES, the ``cmaes`` package (or ``cma``) driven ask/tell  --
:mod:`calib.solvers.cmaes`
``de``      scipy's differential evolution                              -- :mod:`calib.solvers.de`
``ga+lm``, ``nga+lm``, ``cmaes+lm``, ``de+lm``
            the population method, then Levenberg-Marquardt from its best point.

Every population method searches the free model parameters only (the Problem's mask), solves
sphere centres (and a shared radius, fixed points) per individual, records one history entry
per generation and ends through :func:`calib.solvers.result.finish` with the solved centres in
``u``,
so the result's ``rms_um`` is the paper's f recomputed from the returned parameters and
centres.

Hybrid options: ``loss``, ``f_scale``, ``ftol``, ``xtol``, ``rcond`` and ``lm_options`` (dict)
go to :func:`calib.solvers.lm.levenberg_marquardt`; everything else to the population stage
(``max_iterations`` is its generation cap, as for the population methods). The hybrid's
history is the population stage's followed by LM's steps (``stage`` = "global" / "lm",
iterations continuing).
"""

from __future__ import annotations

import time

from ..errors import ArmcalError
from ..problem.residuals import Problem
from .lm import levenberg_marquardt
from .options import LM_STAGE_KEYS
from .result import CalibrationResult, finish


def hybrid(name: str, stage1):
    """The method ``NAME+lm``: population method ``stage1`` (called ``name``), then LM."""

    def run(problem: Problem, u0=None, *, seed=None, callback=None, lm_options=None,
            **options) -> CalibrationResult:
        started = time.perf_counter()
        options.pop("method", None)
        lm_options = _lm_options(name, lm_options, options)
        # a model with error terms: the population searches its geometry (the terms are small
        # corrections LM fits), then LM fits everything from there
        sub = problem.geometric() if problem.model.terms else problem
        if sub is not problem and u0 is not None:
            raise ArmcalError(f"{name}+lm: a start vector is not supported with error terms")
        first = stage1(sub, u0, seed=seed, callback=None, method=f"{name}+lm", **options)
        history = [dict(e, stage="global") for e in first.history]
        if callback:
            for e in history:
                callback(e)
        start = first.u if sub is problem else problem.lift(sub, first.u)
        second = levenberg_marquardt(problem, start, callback=_relay(first, history, callback),
                                     **lm_options)
        return finish(second.problem, second.u, method=f"{name}+lm", status=second.status,
                      message=f"{name}: {first.status} ({first.message}); lm: {second.message}",
                      iterations=first.iterations + second.iterations,
                      evaluations=first.evaluations + second.evaluations, history=history,
                      started=started, fit_status=second.fit_status,
                      extra={"options": first.extra.get("options", {}),
                             "global_status": first.status,
                             "global_fit_status": first.fit_status,
                             "global_rms_um": first.rms_um,
                             "global_iterations": first.iterations})

    run.__name__ = f"{name}_lm"
    run.__doc__ = f"{name} then Levenberg-Marquardt from its best point."
    return run


def _lm_options(name: str, lm_options, options: dict) -> dict:
    """The LM stage's options: ``lm_options`` plus the LM keys taken out of ``options``."""
    if lm_options is not None and not isinstance(lm_options, dict):
        raise ArmcalError(f"{name}+lm: lm_options must be a dict of LM options")
    lm_options = dict(lm_options or {})
    for key in set(LM_STAGE_KEYS) & set(options):  # robust loss etc. belong to the LM stage
        lm_options[key] = options.pop(key)
    return lm_options


def _relay(first: CalibrationResult, history: list, callback):
    """LM's history callback: entries continue the population stage's (stage "lm")."""
    n0, e0, t0 = first.iterations, first.evaluations, first.seconds

    def relay(e):
        if e["iteration"] == 0:  # LM's start is the population stage's last state
            return
        entry = dict(e, iteration=n0 + e["iteration"], evaluations=e0 + e["evaluations"],
                     seconds=t0 + e["seconds"], stage="lm")
        history.append(entry)
        if callback:
            callback(entry)

    return relay
