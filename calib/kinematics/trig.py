"""sin and cos of one argument, branch-free so that loops over arrays vectorise (numba).

The C library's sin/cos are opaque calls: a loop calling them runs one element at a time
(about 15 ns per sin+cos pair here). :func:`sincos` is the classic fdlibm algorithm written
with selects instead of branches, so LLVM vectorises the loops that call it:

* reduction ``r = x - k pi/2`` with ``k = rint(x 2/pi)`` and pi/2 split Cody-Waite style into a
  33-bit head (``k * PIO2_HI`` is exact for ``|k| < 2^20``) and a 53-bit tail;
* fdlibm's ``__kernel_sin`` / ``__kernel_cos`` minimax polynomials on ``|r| <= pi/4``
  (error below 1 ulp; the compensated ``1 - z/2`` step of ``__kernel_cos`` is kept);
* the quadrant ``k mod 4`` picks and signs the results by selects.

Valid for ``|x| <= MAX_ARGUMENT`` (the reduction's head product stays exact): joint angles
and the op values of a kinematic chain are far inside. Against the C library at most 1 ulp
apart (1.1e-16 absolute) over the whole range: |x| < 10 densely, log-uniform magnitudes up
to the limit and every multiple of pi/2 in it (``tests/test_fastfk.py``).

Why not numpy's ``np.sin``/``np.cos`` in the kernels (the project prefers maintained
numerics): numba lowers them to scalar libm calls, and no maintained route vectorises them
with the numba here (0.68, llvmlite 0.50 on LLVM 22). Numba's SVML path is gone since numba
0.62 (its LLVM patch was not ported; ``numba -s`` shows "SVML State: False" even with Intel's
``icc-rt`` installed), and the libmvec route discussed upstream (llvmlite issue 1441: the
LLVM option ``-vector-library=LIBMVEC`` plus ``libmvec.so.1`` and fastmath) produced no
vector call here. Measured twice on this shared 2-core machine
(``python -m benchmarks.trig_compare``, 3e5 arguments, best of 20): this function 1.8 and
2.9 ns per sin+cos pair in a vectorised loop; numba's ``np.sin`` + ``np.cos`` 37.9 and
44.6 ns; the libmvec attempt 36.7 and 49.1 ns (scalar calls, no vector call). So the kernels
keep this one function, whose algorithm is fdlibm's.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from . import trig_constants as tc
from .trig_constants import MAX_ARGUMENT  # noqa: F401 (part of this API)

#: the reduction and kernels compiled (inlined into every caller, so loops still vectorise)
_reduced = nb.njit(cache=True, inline="always")(tc.reduced)


@nb.njit(cache=True, inline="always")
def sincos(x):
    """(sin x, cos x) for |x| <= MAX_ARGUMENT, each within 1 ulp."""
    k, sr, cr = _reduced(x)
    q = np.int64(k) & 3
    s = cr if (q & 1) == 1 else sr
    c = sr if (q & 1) == 1 else cr
    s = -s if (q & 2) == 2 else s
    c = -c if ((q + 1) & 2) == 2 else c
    return s, c


@nb.njit(cache=True)
def sincos_array(x, s, c):
    """s[i], c[i] = sin x[i], cos x[i] for 1-D arrays (vectorised)."""
    for i in range(x.shape[0]):
        s[i], c[i] = sincos(x[i])
