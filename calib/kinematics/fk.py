"""Forward kinematics of a :class:`calib.kinematics.chain.Chain`: the compiled kernels or their
numpy twins, whichever costs less in this process -- the results are the same bit for bit.

The compiled kernels (:mod:`calib.kinematics.fastfk`, numba) are fast per call but loading numba
and their cached machine code costs about 1.2 s per process. The numpy twins
(:mod:`calib.kinematics.fk_numpy`) perform the same floating-point operations in the same
order, so the choice never changes a result (``tests/test_fk_backends.py``); it only moves time.
Rule (``ARMCAL_FK`` = ``auto``, the default), a rent-or-buy choice: once numba's kernels are
loaded in this process they serve every call; before that, numpy serves calls until this
process has spent :data:`COMPILED_AFTER_SECONDS` in them -- about what loading numba costs, so
no process pays more than twice the better choice -- or a single call is larger than
:data:`COMPILED_ABOVE_WORK` tip-joint evaluations; then numba is loaded. Measured here
(1P3R and Panda models): numpy 80-90 ns per tip-joint for 25-40 individuals, 340-1050 ns for
one; the compiled kernels 3-9 ns; loading numba and the cached kernels 1.2-2.3 s.
``ARMCAL_FK=numpy`` or ``numba`` forces one backend (benchmarks, tests).
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from . import fk_numpy
from .chain import Chain
from .fk_numpy import is_fast

__all__ = ["tips", "collapse", "is_fast", "COMPILED_AFTER_SECONDS", "COMPILED_ABOVE_WORK",
           "backend"]

#: seconds of numpy FK in one process after which numba is loaded (about its load time)
COMPILED_AFTER_SECONDS = 1.0
#: tip-joint evaluations (individuals x touches x joints) of one call above which numba is
#: loaded at once (at ~100 ns each the numpy twin would take about a second)
COMPILED_ABOVE_WORK = 10_000_000
_COMPILED = "armcal.calib.kinematics.fastfk"
_numpy_seconds = 0.0


def backend(work: int = 0) -> str:
    """``"numba"`` or ``"numpy"``: the backend for a call of ``work`` tip-joint evaluations."""
    choice = os.environ.get("ARMCAL_FK", "auto")
    if choice not in ("auto", "numpy", "numba"):
        raise ValueError(f"ARMCAL_FK: expected auto, numpy or numba, got {choice!r}")
    if choice != "auto":
        return choice
    if (_COMPILED in sys.modules or _numpy_seconds > COMPILED_AFTER_SECONDS
            or work > COMPILED_ABOVE_WORK):
        return "numba"
    return "numpy"


def tips(chain: Chain, params: np.ndarray, joints: np.ndarray,
         parallel: bool | None = None) -> np.ndarray:
    """Probe centres (..., N, 3) [m] for params (..., P) and joints (N, n_joints).

    parallel: spread blocks of touches over numba's threads (the compiled kernels only; the
    result is the same bit for bit).
    """
    params = np.asarray(params, dtype=np.float64)
    batch = params.shape[:-1]
    joints = np.ascontiguousarray(joints, dtype=np.float64)
    if joints.ndim != 2 or joints.shape[1] != chain.n_joints:
        raise ValueError(f"joints must have shape (N, {chain.n_joints}), got {joints.shape}")
    flat = np.ascontiguousarray(params.reshape(-1, chain.n_params))
    if parallel or backend(flat.shape[0] * joints.shape[0] * chain.n_joints) == "numba":
        from . import fastfk

        return fastfk.tips(chain, params, joints, parallel)
    global _numpy_seconds
    started = time.perf_counter()
    pk = chain.packed
    if is_fast(chain):
        out = fk_numpy.tips_fast(fk_numpy.collapse_segments(pk, flat.T), joints)
    else:
        out = fk_numpy.tips_general(*fk_numpy.collapse(pk, flat, chain.n_joints), joints)
    _numpy_seconds += time.perf_counter() - started
    return out.reshape(*batch, joints.shape[0], 3)


def collapse(chain: Chain, params: np.ndarray):
    """Constant segments of any chain for params (B, P) (numpy): Ks (B, nj+1, 3, 4), joint
    kinds and axes (nj,), joint multipliers (B, nj) -- equal to :func:`fastfk.collapse`."""
    flat = np.ascontiguousarray(params, dtype=np.float64).reshape(-1, chain.n_params)
    return fk_numpy.collapse(chain.packed, flat, chain.n_joints)
