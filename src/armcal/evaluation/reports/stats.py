"""Summary statistics of suite results over seeds."""

from __future__ import annotations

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
