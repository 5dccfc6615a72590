"""Summary statistics of suite results over seeds."""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy import stats


def mean_ci(values):
    """(mean, sd, half-width of the 95 % confidence interval of the mean: Student's t) of the
    finite values; NaN where undefined (no values; one value has no interval)."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if len(v) == 0:
        return math.nan, math.nan, math.nan
    if len(v) == 1:
        return float(v[0]), 0.0, math.nan
    sd = float(v.std(ddof=1))
    t = float(stats.t.ppf(0.975, len(v) - 1))
    return float(v.mean()), sd, t * sd / math.sqrt(len(v))


def percentile_ci(samples: tuple, statistic, paired: bool, n_resamples: int = 2000):
    """(lo, hi): the 95 % percentile-bootstrap interval of ``statistic(*samples, axis=-1)``
    (vectorised), seeded so that a report is reproducible; ``paired`` resamples the samples'
    elements together (one record each), else each sample on its own."""
    from scipy.stats import bootstrap

    ci = bootstrap(samples, statistic, paired=paired, vectorized=True,
                   n_resamples=n_resamples, method="percentile",
                   rng=np.random.default_rng(0)).confidence_interval
    return float(ci.low), float(ci.high)


#: the pooled held-out / floor interval is printed from this many seeds on: below, its
#: simulated coverage (:func:`ratio_coverage`) is under 90 % for every shape tried
MIN_SEEDS_FOR_INTERVAL = 20


@functools.cache
def ratio_coverage(n: int, dof: int = 3, trials: int = 400, resamples: int = 500) -> float:
    """Simulated coverage of the yardstick's 95 % percentile-bootstrap interval of
    RMS(held-out) / mean(floor) over ``n`` seeds (pairs resampled) when each seed's held-out
    RMS is its floor times sqrt(chi2_dof / dof) (the floor exact, floors uniform in
    [0.8, 1.2]): the share of ``trials`` intervals containing 1 (seeded)."""
    rng = np.random.default_rng(0)
    f = rng.uniform(0.8, 1.2, (trials, n))
    h = f * np.sqrt(rng.chisquare(dof, (trials, n)) / dof)
    idx = rng.integers(0, n, (trials, resamples, n))
    hb = np.take_along_axis(h[:, None, :].repeat(resamples, 1), idx, 2)
    fb = np.take_along_axis(f[:, None, :].repeat(resamples, 1), idx, 2)
    r = np.sqrt(np.mean(hb**2, -1)) / np.mean(fb, -1)
    lo, hi = np.quantile(r, [0.025, 0.975], axis=1)
    return float(np.mean((lo <= 1.0) & (1.0 <= hi)))


def pooled_ratio(recs, n_resamples: int = 2000):
    """The yardstick over seeds: RMS of the held-out errors / mean floor, with a 95 %
    percentile-bootstrap interval (seeded; pairs resampled): (ratio, lo, hi, n)."""
    pairs = [(r["heldout_rms_um"], r["floor_um"]) for r in recs
             if r.get("floor_um") and r.get("heldout_rms_um") is not None]
    if not pairs:
        return math.nan, math.nan, math.nan, 0
    h, f = np.array(pairs).T

    def stat(h, f, axis=-1):
        return np.sqrt(np.mean(h**2, axis=axis)) / np.mean(f, axis=axis)

    ratio = float(stat(h, f))
    if len(h) < 3 or np.ptp(h / f) == 0:
        return ratio, math.nan, math.nan, len(h)
    lo, hi = percentile_ci((h, f), stat, paired=True, n_resamples=n_resamples)
    return ratio, lo, hi, len(h)
