"""The reports' intervals are 95 % intervals: over many samples drawn from a known
population, each covers the population's value about 95 % of the time (seeded)."""

from __future__ import annotations

import numpy as np

from armcal.evaluation.reports.budget import ratio_of_means
from armcal.evaluation.reports.report import pooled_ratio
from armcal.evaluation.reports.stats import mean_ci


def test_mean_interval_covers_the_mean_95_percent_of_the_time():
    """Student's t interval of the mean of 6 normal values: coverage 0.95 (400 trials: a
    binomial standard deviation of 0.011)."""
    rng = np.random.default_rng(1)
    hits = 0
    for _ in range(400):
        m, _, half = mean_ci(rng.normal(3.0, 2.0, 6))
        hits += abs(m - 3.0) <= half
    assert 0.91 <= hits / 400 <= 0.985


def test_pooled_ratio_interval_covers_the_population_ratio():
    """The yardstick's percentile-bootstrap interval over 12 seeds: RMS of held-out errors
    over the mean floor, floors uniform in [1, 2], held-out = 0.8 floor (1 + 0.2 N(0, 1))
    (so the population ratio is 0.8 sqrt(1.04 E f^2) / E f, E f^2 = 7/3). A percentile
    bootstrap of 12 values covers a little less than its nominal 95 % (0.91 here); a 50 %
    interval would cover about half."""
    rng = np.random.default_rng(2)
    true = 0.8 * np.sqrt(1.04 * 7.0 / 3.0) / 1.5
    hits, trials = 0, 150
    for _ in range(trials):
        f = rng.uniform(1.0, 2.0, 12)
        h = 0.8 * f * (1.0 + 0.2 * rng.standard_normal(12))
        recs = [{"heldout_rms_um": float(a), "floor_um": float(b)}
                for a, b in zip(h, f, strict=True)]
        _, lo, hi, _ = pooled_ratio(recs, n_resamples=400)
        hits += lo <= true <= hi
    assert 0.8 <= hits / trials <= 0.99


def test_ratio_of_means_interval_covers_the_ratio():
    """The design table's gain (independent samples of 15): coverage near 95 % (0.91)."""
    rng = np.random.default_rng(3)
    hits, trials = 0, 150
    for _ in range(trials):
        a, b = rng.normal(2.0, 0.4, 15), rng.normal(1.0, 0.2, 15)
        _, lo, hi = ratio_of_means(a, b, n_resamples=400)
        hits += lo <= 2.0 <= hi
    assert 0.8 <= hits / trials <= 0.99
