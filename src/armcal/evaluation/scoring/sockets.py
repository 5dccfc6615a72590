"""The two figures of a held-out ball-in-socket position (docs/real-data.md, "Metrics").

A tool position holds two sockets a nominal ``distance`` apart; every posture recorded in a
socket puts the ball centre at that socket's one (unknown) point. Given a calibration's
predicted ball centres of both sockets' postures, ``p0`` (N0, 3) and ``p1`` (N1, 3) [m]:

- *consistency* = sqrt( mean over all N0 + N1 postures of |p - mean of its socket|^2 ) [um]:
  how well the calibration puts one socket's postures at one point;
- *distance error* = |mean0 - mean1| - distance [um]: how well it reproduces the length
  between the two sockets (signed; summaries average its absolute value).
"""

from __future__ import annotations

import numpy as np

from armcal.calib.errors import ArmcalError


def _checked(p: np.ndarray, name: str) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 1 or not np.all(np.isfinite(p)):
        raise ArmcalError(f"{name}: expected finite ball centres of shape (N >= 1, 3) [m], "
                          f"got shape {p.shape}")
    return p


def consistency_um(p0: np.ndarray, p1: np.ndarray) -> float:
    """RMS distance [um] of every posture's ball centre from its socket's mean."""
    p0, p1 = _checked(p0, "socket 0"), _checked(p1, "socket 1")
    d = np.concatenate([p0 - p0.mean(axis=0), p1 - p1.mean(axis=0)])
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1))) * 1e6)


def distance_error_um(p0: np.ndarray, p1: np.ndarray, distance: float) -> float:
    """|mean0 - mean1| - distance [um] (signed); distance [m]."""
    p0, p1 = _checked(p0, "socket 0"), _checked(p1, "socket 1")
    return float((np.linalg.norm(p0.mean(axis=0) - p1.mean(axis=0)) - distance) * 1e6)


def score_position(p0: np.ndarray, p1: np.ndarray, distance: float) -> dict:
    """{consistency_um, distance_error_um} of one held-out position."""
    return {"consistency_um": consistency_um(p0, p1),
            "distance_error_um": distance_error_um(p0, p1, distance)}
