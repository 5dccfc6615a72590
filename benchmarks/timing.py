"""The one timing rule of the benchmarks: best of ``repeat`` rounds after a warm-up call."""

from __future__ import annotations

import contextlib
import os
import time


def best_seconds(fn, *, number: int = 1, repeat: int = 5) -> float:
    """Seconds per call of ``fn``: the best of ``repeat`` rounds of ``number`` calls each,
    after one warm-up call (JIT compilation and caches excluded)."""
    fn()
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t) / number)
    return best


@contextlib.contextmanager
def fk_backend(name: str):
    """Run the block with FK on one backend (``ARMCAL_FK``: ``numba``, the compiled kernels
    the FK figures measure, or ``numpy``, their twins), restoring the caller's setting."""
    old = os.environ.get("ARMCAL_FK")
    os.environ["ARMCAL_FK"] = name
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("ARMCAL_FK", None)
        else:
            os.environ["ARMCAL_FK"] = old
