"""The readings' noise a calibration's residuals show (when nobody stated it).

One scale ``k`` on a reference noise per joint kind (:data:`REFERENCE`: 1 arcsec per
revolute joint, 1 um per prismatic one), chosen so that the touches' residuals at the
solution have the variance that this noise, propagated through dP/dq onto each residual,
predicts, with the degrees of freedom the fit used up taken off::

    k^2 = (sum r_i^2 / sum v_i) * m / (m - rank)

(r_i the sphere and fixed-point residuals, v_i their variance under the reference noise, m
all residuals). It assumes the residuals are reading noise alone: model errors the fit
cannot absorb inflate it (a conservative answer for a point uncertainty).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..units import ARCSEC
from .floor import residual_noise

#: reference noise of one reading per joint kind (SI)
REFERENCE = {"revolute": 1.0 * ARCSEC, "prismatic": 1e-6}


def reference_sigma(kinds) -> np.ndarray:
    """(n_joints,) the reference noise [rad | m] of joints of ``kinds``."""
    return np.array([REFERENCE[k] for k in kinds])


@dataclass(frozen=True)
class ReadingNoise:
    """The noise of one reading (``joint_sigma`` (n_joints,) SI) and where it came from:
    ``source`` "given" or "estimated from the residuals" (then ``scale`` = k)."""

    joint_sigma: np.ndarray
    source: str
    scale: float | None = None

    def to_json(self, kinds) -> dict:
        per = {"revolute": ("arcsec", 1.0 / ARCSEC), "prismatic": ("um", 1e6)}
        out: dict = {"source": self.source, "scale": self.scale}
        for k in ("revolute", "prismatic"):
            vals = [s for s, kk in zip(self.joint_sigma, kinds, strict=True) if kk == k]
            if vals:
                out[f"{k}_{per[k][0]}"] = float(max(vals) * per[k][1])
        return out


def estimate_reading_noise(problem, u: np.ndarray, rank: int, kinds) -> ReadingNoise:
    """The reading noise the residuals of ``problem`` at ``u`` show (module docstring);
    ``kinds`` the joints' kinds (chain order)."""
    ref = reference_sigma(kinds)
    var, _ = residual_noise(problem, u, ref)
    r = problem.raw_residuals(u)
    ns, nl = len(problem.sphere_rows), len(problem.length_values)
    rows = np.r_[0:ns, ns + nl: ns + nl + 3 * len(problem.point_rows)]
    v = var[rows]
    m = problem.n_residuals
    if not len(rows) or not np.sum(v) > 0 or m <= rank:
        return ReadingNoise(ref * 0.0, "not estimated (no touch residuals)", None)
    k = float(np.sqrt(np.sum(r[rows] ** 2) / np.sum(v) * m / (m - rank)))
    return ReadingNoise(k * ref, "estimated from the residuals", k)
