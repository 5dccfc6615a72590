"""Real spherical harmonics: one definition for the simulated ball form (``models.ballform``)
and the diagnostics' ball-form candidate (``calib.analysis.diagnostics``)."""

from __future__ import annotations

from math import factorial

import numpy as np
from scipy.special import lpmv


def real_harmonics(v: np.ndarray, degrees) -> np.ndarray:
    """(..., M) real orthonormal spherical harmonics (integral of Y^2 over the sphere = 1) of
    unit vectors ``v`` (..., 3), degrees in ``degrees`` and orders m = -l..l in that order
    (M = sum 2l + 1)."""
    v = np.asarray(v, dtype=float)
    ct = np.clip(v[..., 2], -1.0, 1.0)
    phi = np.arctan2(v[..., 1], v[..., 0])
    cols = []
    for l in degrees:  # noqa: E741 (the degree's usual name)
        for m in range(-l, l + 1):
            a = abs(m)
            norm = np.sqrt((2 * l + 1) / (4 * np.pi) * factorial(l - a) / factorial(l + a))
            p = norm * lpmv(a, l, ct)
            if m > 0:
                cols.append(np.sqrt(2) * p * np.cos(a * phi))
            elif m < 0:
                cols.append(np.sqrt(2) * p * np.sin(a * phi))
            else:
                cols.append(p)
    return np.stack(cols, axis=-1)
