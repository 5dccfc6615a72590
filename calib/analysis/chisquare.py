"""The distribution of a weighted sum of independent (noncentral) chi-square(1) variables.

A held-out mean square predicted by the floor is a quadratic form of a Gaussian error:
``Q = sum_k w_k (z_k + b_k)^2`` with z_k independent standard normal, w_k >= 0 the
eigenvalues of the predicted error covariance and b_k the error's mean in their directions
(:func:`calib.analysis.floor.param_weights`). Its tail probabilities are computed by the
saddlepoint approximation of Lugannani and Rice (Kuonen 1999, "Saddle point approximations
for distributions of quadratic forms in normal variables", Biometrika 86: 929-935) from the
cumulant generating function, with d_k = b_k^2::

    K(s) = sum_k [ -1/2 log(1 - 2 w_k s) + d_k w_k s / (1 - 2 w_k s) ],   s < 1 / (2 max w)

    P(Q > x) ~ 1 - Phi(r) + phi(r) (1/v - 1/r),   K'(s*) = x,
    r = sign(s*) sqrt(2 (s* x - K(s*))),   v = s* sqrt(K''(s*))

Its upper tail is within 0.5 % of the exact quantiles; the lower tail within 20 % when one
weight dominates (one degree of freedom: 10 % in the RMS), 3 % at two, 1 % from three
(tests/test_floor.py checks both against exact chi-square and sampling). Quantiles by root
finding on it.
"""

from __future__ import annotations

import numpy as np


def _moments(w, d):
    """K'(s), K''(s) and K(s) as functions of s (weights w, noncentralities d)."""

    def K(s):
        a = 1.0 - 2.0 * w * s
        return float(np.sum(-0.5 * np.log(a) + d * w * s / a))

    def K1(s):
        a = 1.0 - 2.0 * w * s
        return float(np.sum(w / a + d * w / a**2))

    def K2(s):
        a = 1.0 - 2.0 * w * s
        return float(np.sum(2.0 * w**2 / a**2 + 4.0 * d * w**2 / a**3))

    return K, K1, K2


def _compact(weights, noncentrality):
    w = np.asarray(weights, float)
    d = np.zeros_like(w) if noncentrality is None else np.asarray(noncentrality, float)
    keep = w > 1e-12 * w.max() if w.size and w.max() > 0 else np.zeros(w.shape, bool)
    scale = w[keep].max() if keep.any() else 1.0
    return w[keep] / scale, d[keep], scale


def _sf(w, d, x: float) -> float:
    """P(Q > x) for normalised weights w (max 1) and noncentralities d (saddlepoint)."""
    K, K1, K2 = _moments(w, d)
    mean = float(np.sum(w * (1.0 + d)))
    if not w.size or x <= 0:
        return 1.0 if w.size else float(x < 0)
    if abs(x - mean) < 1e-9 * mean:  # at the mean the formula's limit: a small skew term
        x = mean * (1.0 + 1e-6)
    top = 0.5 / w.max()
    lo = -1.0
    while K1(lo) > x:
        lo *= 2.0
    hi = top * (1.0 - 1e-15)
    from scipy.optimize import brentq  # lazy: scipy.optimize costs ~0.5 s to import
    from scipy.special import ndtr

    s = brentq(lambda t: K1(t) - x, lo, hi, xtol=1e-14, rtol=1e-12, maxiter=500)
    r = np.sign(s) * np.sqrt(max(2.0 * (s * x - K(s)), 0.0))
    v = s * np.sqrt(K2(s))
    if abs(r) < 1e-8 or abs(v) < 1e-8:
        return float(ndtr(-r))  # the normal upper tail (scipy.stats.norm.sf's own formula)
    pdf = np.exp(-r**2 / 2.0) / np.sqrt(2 * np.pi)
    return float(min(max(ndtr(-r) + pdf * (1.0 / v - 1.0 / r), 0.0), 1.0))


def weighted_chi2_sf(weights, x: float, noncentrality=None) -> float:
    """P(sum_k w_k (z_k + b_k)^2 > x) for weights w_k >= 0 and ``noncentrality`` b_k^2
    (default 0)."""
    w, d, scale = _compact(weights, noncentrality)
    return _sf(w, d, x / scale) if w.size else float(x < 0)


def weighted_chi2_quantile(weights, q: float, noncentrality=None) -> float:
    """The q-quantile (0 < q < 1) of sum_k w_k (z_k + b_k)^2: the x with P(Q <= x) = q."""
    w, d, scale = _compact(weights, noncentrality)
    if not w.size:
        return 0.0
    mean, var = np.sum(w * (1.0 + d)), 2.0 * np.sum(w**2 * (1.0 + 2.0 * d))
    from scipy.optimize import brentq
    from scipy.special import gammaincinv

    # Welch-Satterthwaite: the gamma distribution's q-quantile (scipy.stats.gamma.ppf's formula)
    guess = gammaincinv(mean**2 / var, q) * (var / mean)

    def excess(x):
        return (1.0 - _sf(w, d, x)) - q

    lo, hi = 0.8 * guess, 1.25 * guess
    while excess(lo) > 0:
        lo /= 2.0
    while excess(hi) < 0:
        hi *= 2.0
    return float(brentq(excess, lo, hi, xtol=1e-10 * mean, rtol=1e-8)) * scale


def mixture_chi2_quantile(components, q: float) -> float:
    """The q-quantile of an equally weighted mixture of weighted chi-squares: the x with
    ``mean_j P(Q_j <= x) = q``, ``components`` a list of (weights, noncentrality) as in
    :func:`weighted_chi2_quantile`. It lies between the components' own q-quantiles."""
    comps = [_compact(w, d) for w, d in components]
    comps = [c for c in comps if c[0].size]
    if not comps:
        return 0.0
    own = [weighted_chi2_quantile(w * scale, q, d) for w, d, scale in comps]
    lo, hi = min(own), max(own)
    if hi <= lo * (1.0 + 1e-12):
        return float(lo)
    from scipy.optimize import brentq

    def excess(x):
        return float(np.mean([1.0 - _sf(w, d, x / scale) for w, d, scale in comps])) - q

    return float(brentq(excess, lo, hi, xtol=1e-10 * hi, rtol=1e-8))
