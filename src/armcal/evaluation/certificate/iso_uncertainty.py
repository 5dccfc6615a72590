"""ISO figures with their expanded uncertainty, by Monte Carlo (in the manner of GUM
Supplement 1).

The figures (:func:`armcal.evaluation.scoring.iso.evaluate`'s summary) are computed from the
test touches with the calibration's parameters. Their standard uncertainty u is the standard
deviation of the same figures over :data:`DRAWS` seeded draws in which the parameters are
drawn from the calibration's covariance and every reading gets the calibration's reading
noise (stated or estimated from its residuals, ``point_uncertainty_um.reading_noise``);
U = k u. Not included: the artifacts' own calibration uncertainty (not given to armcal) and
the temperature.
"""

from __future__ import annotations

import numpy as np

from armcal.calib.io.data import ProbeData
from armcal.calib.units import ARCSEC
from armcal.evaluation.scoring.iso import evaluate

DRAWS = 200
SEED = 0
METHOD = ("Monte Carlo, 200 seeded draws: parameters from the calibration's covariance, "
          "every reading with the calibration's reading noise; u = standard deviation of the "
          "figure over the draws, U = k u; the artifacts' own calibration uncertainty and "
          "temperature are not included")


def reading_sigma(cal) -> np.ndarray:
    """(n_joints,) SI: one reading's noise per joint, from the calibration file's
    ``point_uncertainty_um.reading_noise`` (zeros when the file has none)."""
    rn = (cal.extra.get("point_uncertainty_um") or {}).get("reading_noise") or {}
    per = {"revolute": ("revolute_arcsec", ARCSEC), "prismatic": ("prismatic_um", 1e-6)}
    return np.array([float(rn.get(per[k][0]) or 0.0) * per[k][1]
                     for k in cal.model.joint_kinds])


def _draws(cov: np.ndarray, n: int, rng) -> np.ndarray:
    w, E = np.linalg.eigh(0.5 * (cov + cov.T))
    return rng.standard_normal((n, len(w))) @ (E * np.sqrt(np.maximum(w, 0.0))).T


def iso_with_uncertainty(cal, data: ProbeData, artifacts, k: float = 2.0,
                         draws: int = DRAWS) -> dict:
    """{"figures": {name: {"value_um", "u_um", "U_um"}}, "k", "draws", "method",
    "details": evaluate()'s full output} for the test touches ``data`` on ``artifacts``."""
    res = evaluate(cal.model, cal.params, data, artifacts)
    rng = np.random.default_rng(SEED)
    cov = cal.covariance if cal.covariance is not None else np.zeros((cal.model.n_params,) * 2)
    dp = _draws(cov, draws, rng)
    js = reading_sigma(cal)
    samples: dict[str, list[float]] = {key: [] for key in res["summary"]}
    for d in range(draws):
        q = data.joints + js * rng.standard_normal(data.joints.shape)
        s = evaluate(cal.model, cal.params + dp[d], ProbeData(data.labels, q, data.source),
                     artifacts)["summary"]
        for key in samples:
            samples[key].append(s.get(key, np.nan))
    figs = {}
    for key, value in res["summary"].items():
        name = key[: -len("_um")]
        u = float(np.nanstd(samples[key], ddof=1))
        figs[name] = {"value_um": float(value), "u_um": u, "U_um": k * u}
    return {"figures": figs, "k": k, "draws": draws, "method": METHOD, "details": res}
