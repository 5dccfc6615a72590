"""Estimates with 95 % intervals whose coverage at the n used is checked by simulation.

Every quantity is an array (n_datasets, n_seeds) -- a once-per-dataset quantity is repeated
along the seeds. Datasets are the independent units of means: a dataset's runs share its
arm and touches. The intervals (docs/paper-repro.md, "Statistics"):

``t``        a mean: Student's t on the n per-dataset means (n - 1 degrees of freedom);
``paired t`` a difference of means: t on the n per-dataset differences;
``fieller``  a ratio of means: Fieller's interval from the n per-dataset pairs of means
             (unbounded when the denominator is not clearly away from 0);
``clopper-pearson``  a share of runs (hit rate): the exact binomial interval over the runs;
``order statistic``  a quantile of runs (generations to the target; beyond the cap = inf):
             the distribution-free binomial interval between two order statistics;
``bonferroni``  a difference of two shares or a ratio of two quantiles: the two 97.5 %
             intervals above combined end to end (at least 95 % jointly).

:func:`coverage` simulates each interval at the (n, s) of the runs, under the distributions
stated in :data:`SIMULATED`, and every estimate carries the result (``coverage``): the report
prints it beside n. A value or interval end that is not finite is ``None`` (undefined /
unbounded).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy import stats as sps

LEVEL = 0.95
COVERAGE_SIMULATIONS = 4000
COVERAGE_SEED = 2016

#: what :func:`coverage` simulates (log-normal runs: a dataset effect and a seed-to-seed
#: spread; generations censored at a cap; hit rates with a dataset effect)
SIMULATED = {
    "t": "x = exp(0.3 u_dataset + 0.3 e_run), the mean of x",
    "paired t": "a = exp(0.3 u + 0.3 e), b = 0.7 exp(0.3 u' + 0.3 e'), E a - E b",
    "fieller": "a = exp(0.3 u + 0.3 e), b = 0.7 exp(0.3 u' + 0.3 e'), E a / E b",
    "clopper-pearson": "hit = [logit^-1(0.5 u_dataset) > v_run], the share of hits (0.5)",
    "order statistic": "g = 300 exp(0.2 u + 0.5 e) beyond 1000 censored, its median",
    "bonferroni": "the ratio of two such medians (300 and 450), and the difference of two "
                  "such shares (0.5 and 0.7)",
}


@dataclass(frozen=True)
class Estimate:
    """value: the statistic of the data (None: undefined); lo, hi: the 95 % interval
    (None: unbounded); n: the number of units (``of``: datasets or runs); method: the
    interval (module docstring); coverage: its simulated coverage at this n."""

    value: float | None
    lo: float | None
    hi: float | None
    n: int
    of: str = "datasets"
    method: str = "t"
    coverage: float | None = None

    def as_dict(self) -> dict:
        return {"value": self.value, "ci95": [self.lo, self.hi], "n": self.n, "of": self.of,
                "interval": self.method, "coverage": self.coverage}


def _finite(x) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


# ------------------------------------------------------------------------ the intervals
def t_interval(x: np.ndarray, level: float = LEVEL) -> tuple[float, float, float]:
    """(mean, lo, hi) of the rows' means over the last axis... x (..., n): Student's t."""
    n = x.shape[-1]
    m = x.mean(-1)
    if n < 2:
        return m, np.full_like(m, np.nan), np.full_like(m, np.nan)
    half = sps.t.ppf(0.5 + level / 2, n - 1) * x.std(-1, ddof=1) / np.sqrt(n)
    return m, m - half, m + half


def fieller(a: np.ndarray, b: np.ndarray, level: float = LEVEL):
    """(ratio, lo, hi) of mean(a) / mean(b) over the last axis (n paired values): Fieller's
    interval; nan ends where it is unbounded."""
    n = a.shape[-1]
    ma, mb = a.mean(-1), b.mean(-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = ma / mb
        if n < 2:
            nan = np.full_like(ratio, np.nan)
            return ratio, nan, nan
        t2 = sps.t.ppf(0.5 + level / 2, n - 1) ** 2
        saa, sbb = a.var(-1, ddof=1) / n, b.var(-1, ddof=1) / n
        sab = ((a - ma[..., None]) * (b - mb[..., None])).sum(-1) / (n - 1) / n
        A = mb**2 - t2 * sbb
        B = ma * mb - t2 * sab
        C = ma**2 - t2 * saa
        disc = np.sqrt(np.maximum(B**2 - A * C, 0.0))
        bounded = A > 0
        lo = np.where(bounded, (B - disc) / A, np.nan)
        hi = np.where(bounded, (B + disc) / A, np.nan)
    return ratio, lo, hi


def clopper_pearson(k: np.ndarray, N: int, level: float = LEVEL):
    """(share, lo, hi) of k successes in N runs: the exact binomial interval."""
    a = 1.0 - level
    k = np.asarray(k, float)
    lo = np.where(k > 0, sps.beta.ppf(a / 2, k, N - k + 1), 0.0)
    hi = np.where(k < N, sps.beta.ppf(1 - a / 2, k + 1, N - k), 1.0)
    return k / N, lo, hi


def order_ranks(N: int, q: float, level: float = LEVEL) -> tuple[int | None, int | None]:
    """1-based ranks (l, u) of the order statistics bracketing the q-quantile of N runs with
    P(x_(l) <= xi_q <= x_(u)) >= level (binomial; None: unbounded on that side)."""
    a = (1.0 - level) / 2
    k = np.arange(N + 1)
    low = k[(sps.binom.cdf(k - 1, N, q) <= a) & (k >= 1)]
    up = k[(sps.binom.sf(k - 1, N, q) <= a) & (k >= 1)]
    return (int(low.max()) if low.size else None), (int(up.min()) if up.size else None)


def quantile_interval(x: np.ndarray, q: float, level: float = LEVEL):
    """(quantile, lo, hi) of the q-quantile of the runs x (..., N) (inf allowed: beyond the
    cap): the lower ``inverted_cdf`` quantile and the order-statistic interval."""
    N = x.shape[-1]
    s = np.sort(x, -1)
    value = np.quantile(x, q, axis=-1, method="inverted_cdf")
    lr, ur = order_ranks(N, q, level)
    lo = s[..., lr - 1] if lr else np.full(x.shape[:-1], np.nan)
    hi = s[..., ur - 1] if ur else np.full(x.shape[:-1], np.nan)
    return value, lo, hi


# ------------------------------------------------------------------------ estimates
class Intervals:
    """The statistics of runs (n datasets, s seeds), each with its interval and coverage."""

    def __init__(self, n: int, s: int):
        self.n, self.s = n, s

    def _est(self, value, lo, hi, n, of, method, **kw) -> Estimate:
        return Estimate(_finite(value), _finite(lo), _finite(hi), n, of, method,
                        coverage(method, self.n, self.s, **kw))

    def _grid(self, x) -> np.ndarray:
        return np.broadcast_to(np.asarray(x, float), (self.n, self.s))

    def mean(self, x) -> Estimate:
        """The mean over runs; t on the per-dataset means."""
        m, lo, hi = t_interval(self._grid(x).mean(1))
        return self._est(m, lo, hi, self.n, "datasets", "t")

    def reciprocal(self, c: float, x) -> Estimate:
        """c / mean(x) (c > 0, x > 0): the t interval of the mean, transformed."""
        e = self.mean(x)
        inv = [None if v is None or v <= 0 else c / v for v in (e.value, e.hi, e.lo)]
        return Estimate(inv[0], inv[1], inv[2], e.n, e.of, e.method, e.coverage)

    def difference(self, a, b) -> Estimate:
        """mean(a) - mean(b), the datasets paired: t on the per-dataset differences."""
        d = self._grid(a).mean(1) - self._grid(b).mean(1)
        m, lo, hi = t_interval(d)
        return self._est(m, lo, hi, self.n, "datasets", "paired t")

    def ratio(self, a, b) -> Estimate:
        """mean(a) / mean(b), the datasets paired: Fieller's interval."""
        r, lo, hi = fieller(self._grid(a).mean(1), self._grid(b).mean(1))
        return self._est(r, lo, hi, self.n, "datasets", "fieller")

    def share(self, hits) -> Estimate:
        """The share of runs that are true: Clopper-Pearson over the n s runs."""
        h = self._grid(hits).astype(bool)
        p, lo, hi = clopper_pearson(h.sum(), h.size)
        return self._est(p, lo, hi, h.size, "runs", "clopper-pearson")

    def share_difference(self, a, b) -> Estimate:
        """share(a) - share(b): the two 97.5 % Clopper-Pearson intervals, end to end."""
        N = self.n * self.s
        pa, la, ha = clopper_pearson(self._grid(a).astype(bool).sum(), N, 1 - (1 - LEVEL) / 2)
        pb, lb, hb = clopper_pearson(self._grid(b).astype(bool).sum(), N, 1 - (1 - LEVEL) / 2)
        return self._est(pa - pb, la - hb, ha - lb, N, "runs", "bonferroni")

    def quantile(self, x, q: float) -> Estimate:
        """The q-quantile over runs (inf: beyond the cap): order statistics."""
        v, lo, hi = quantile_interval(self._grid(x).ravel(), q)
        return self._est(v, lo, hi, self.n * self.s, "runs", "order statistic", q=q)

    def quantile_ratio(self, a, b, q: float) -> Estimate:
        """quantile(a) / quantile(b) (inf / inf undefined): the two 97.5 % order-statistic
        intervals, end to end; an end with inf / inf or x / 0 is unbounded."""
        half = 1 - (1 - LEVEL) / 2
        va, la, ha = quantile_interval(self._grid(a).ravel(), q, half)
        vb, lb, hb = quantile_interval(self._grid(b).ravel(), q, half)
        with np.errstate(invalid="ignore", divide="ignore"):
            value = np.nan if np.isinf(va) and np.isinf(vb) else va / vb
            lo = 0.0 if np.isnan(la) or np.isnan(hb) or np.isinf(hb) else la / hb
            hi = np.nan if np.isnan(ha) or np.isnan(lb) or np.isinf(ha) else ha / lb
        return self._est(value, lo, hi, self.n * self.s, "runs", "bonferroni", q=q)


# ------------------------------------------------------------------------ coverage
def _lognormal(rng, reps, n, s, scale=1.0, sd_d=0.3, sd_s=0.3):
    u = rng.standard_normal((reps, n, 1))
    e = rng.standard_normal((reps, n, s))
    return scale * np.exp(sd_d * u + sd_s * e), scale * np.exp((sd_d**2 + sd_s**2) / 2)


def _hits(rng, reps, n, s, p=0.5, sd=0.5):
    pi = 1 / (1 + np.exp(-(np.log(p / (1 - p)) + sd * rng.standard_normal((reps, n, 1)))))
    hit = rng.uniform(size=(reps, n, s)) < pi
    big = 1 / (1 + np.exp(-(np.log(p / (1 - p)) + sd * rng.standard_normal(400000))))
    return hit, float(big.mean())


def _generations(rng, reps, n, s, median=300.0, cap=1000.0):
    g = median * np.exp(0.2 * rng.standard_normal((reps, n, 1))
                        + 0.5 * rng.standard_normal((reps, n, s)))
    g = np.where(g > cap, np.inf, g)
    big = median * np.exp(0.2 * rng.standard_normal(400000) + 0.5 * rng.standard_normal(400000))
    return g, big


def _covered(lo, hi, truth) -> float:
    lo = np.where(np.isnan(lo), -np.inf, lo)
    hi = np.where(np.isnan(hi), np.inf, hi)
    return float(np.mean((lo <= truth) & (truth <= hi)))


@cache
def coverage(method: str, n: int, s: int, q: float = 0.5,
             reps: int = COVERAGE_SIMULATIONS) -> float | None:
    """The share of ``reps`` simulated run sets (:data:`SIMULATED`, n datasets x s seeds)
    whose 95 % ``method`` interval contains the truth; None below 2 datasets."""
    if n < 2:
        return None
    rng = np.random.default_rng(COVERAGE_SEED)
    if method in ("t", "paired t", "fieller"):
        a, ta = _lognormal(rng, reps, n, s)
        if method == "t":
            _, lo, hi = t_interval(a.mean(-1))
            return _covered(lo, hi, ta)
        b, tb = _lognormal(rng, reps, n, s, 0.7)
        if method == "paired t":
            _, lo, hi = t_interval(a.mean(-1) - b.mean(-1))
            return _covered(lo, hi, ta - tb)
        _, lo, hi = fieller(a.mean(-1), b.mean(-1))
        return _covered(lo, hi, ta / tb)
    if method == "clopper-pearson":
        hit, p = _hits(rng, reps, n, s)
        _, lo, hi = clopper_pearson(hit.reshape(reps, -1).sum(-1), n * s)
        return _covered(lo, hi, p)
    if method == "order statistic":
        g, big = _generations(rng, reps, n, s)
        _, lo, hi = quantile_interval(g.reshape(reps, -1), q)
        return _covered(lo, hi, np.quantile(big, q))
    if method == "bonferroni":
        return min(_ratio_coverage(rng, reps, n, s, q), _share_difference_coverage(rng, reps,
                                                                                    n, s))
    raise ValueError(f"unknown interval {method!r}")


def _ratio_coverage(rng, reps, n, s, q) -> float:
    ga, big_a = _generations(rng, reps, n, s, 450.0)
    gb, big_b = _generations(rng, reps, n, s, 300.0)
    half = 1 - (1 - LEVEL) / 2
    _, la, ha = quantile_interval(ga.reshape(reps, -1), q, half)
    _, lb, hb = quantile_interval(gb.reshape(reps, -1), q, half)
    with np.errstate(invalid="ignore", divide="ignore"):
        lo = np.where(np.isinf(hb), 0.0, la / hb)
        hi = np.where(np.isinf(ha), np.inf, ha / lb)
    return _covered(lo, hi, np.quantile(big_a, q) / np.quantile(big_b, q))


def _share_difference_coverage(rng, reps, n, s) -> float:
    ha, pa = _hits(rng, reps, n, s, 0.7)
    hb, pb = _hits(rng, reps, n, s, 0.5)
    half = 1 - (1 - LEVEL) / 2
    _, la, ua = clopper_pearson(ha.reshape(reps, -1).sum(-1), n * s, half)
    _, lb, ub = clopper_pearson(hb.reshape(reps, -1).sum(-1), n * s, half)
    return _covered(la - ub, ua - lb, pa - pb)


# ------------------------------------------------------------------------- statistics
def quantile(x, q: float):
    """The q-quantile over runs, no interpolation (the smallest value with at least a share
    q of the runs at or below it; inf = did not reach the target); x (..., n, s)."""
    flat = x.reshape(*x.shape[:-2], -1)
    return np.quantile(flat, q, axis=-1, method="inverted_cdf")
