"""The verdict rules on constructed intervals, and the statistics they rest on.

A verdict must never contradict its own interval: :func:`consistent` restates the rules of
docs/paper-repro.md independently of :mod:`armcal.evaluation.paper.rules` and is applied to
every verdict the rules give here and to every entry a run writes (test_paper_repro.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from armcal.evaluation.paper import stats
from armcal.evaluation.paper.rules import decide, explain, problems

INF = math.inf


def consistent(entry: dict) -> bool:
    """The verdict agrees with the interval (None ends unbounded), by the stated rules."""
    lo, hi = entry["ours"]["ci95"]
    lo = -INF if lo is None else lo
    hi = INF if hi is None else hi
    paper, null, v = entry["paper"], entry["null"], entry["verdict"]
    if entry["kind"] == "numeric":
        inside = lo <= paper <= hi
        if entry.get("scale") == "log":
            width = (math.log(hi) if hi > 0 else -INF) - (math.log(lo) if lo > 0 else -INF)
            effect = abs(math.log(paper) - math.log(null))
        else:
            width, effect = hi - lo, abs(paper - null)
        return {"not reproduced": not inside, "confirmed": inside and width <= effect,
                "inconclusive": inside and width > effect}.get(v, False)
    above, below = lo > null, hi < null
    claimed, other = (above, below) if entry.get("side", 1) > 0 else (below, above)
    return {"confirmed": claimed, "refuted": other,
            "inconclusive": not above and not below}.get(v, False)


def _entry(kind, paper, null, lo, hi, scale="linear", side=1, verdict=None):
    verdict = verdict or decide(kind, paper, null, lo, hi, scale, side)
    return {"claim": "c", "paper": paper, "null": null, "kind": kind, "scale": scale,
            "side": side, "ours": {"value": None, "ci95": [lo, hi], "n": 3},
            "verdict": verdict}


NUMERIC = [  # (paper, null, lo, hi, scale, expected)
    (2.3, 1.0, 2.0, 2.6, "log", "confirmed"),
    (2.3, 1.0, 0.56, 1.01, "log", "not reproduced"),
    (2.3, 1.0, 1.1, 5.0, "log", "inconclusive"),  # ends 4.5x apart > 2.3x
    (2.3, 1.0, 1.0, 2.3, "log", "confirmed"),  # ends exactly the effect apart, paper at the end
    (2.3, 1.0, None, None, "log", "inconclusive"),
    (2.3, 1.0, 0.0, 3.0, "log", "inconclusive"),  # lo = 0: unbounded on the log scale
    (2.3, 1.0, 2.4, None, "log", "not reproduced"),
    (2.3, 1.0, None, 0.9, "log", "not reproduced"),
    (3.1, 0.0, 2.0, 4.0, "linear", "confirmed"),
    (3.1, 0.0, -1.0, 4.0, "linear", "inconclusive"),  # 5 wide > 3.1
    (3.1, 0.0, -7.7, 2.95, "linear", "not reproduced"),
    (18.4, 0.0, 0.43, 0.55, "linear", "not reproduced"),
    (3200.0, 0.0, 2792.0, 3492.0, "linear", "confirmed"),
]
DIRECTIONAL = [  # (null, lo, hi, scale, side, expected)
    (1.0, 1.2, 2.0, "log", 1, "confirmed"),
    (1.0, 0.5, 0.9, "log", 1, "refuted"),
    (1.0, 0.9, 1.5, "log", 1, "inconclusive"),
    (1.0, 1.0, 2.0, "log", 1, "inconclusive"),  # touching the null is not beyond it
    (1.0, 0.5, 0.9, "log", -1, "confirmed"),
    (1.0, 1.2, 2.0, "log", -1, "refuted"),
    (0.0, None, -9.8, "linear", 1, "refuted"),
    (0.0, 0.1, None, "linear", 1, "confirmed"),
    (10.0, 9.5, 24.4, "log", 1, "inconclusive"),
    (10.0, None, None, "log", 1, "inconclusive"),
]


@pytest.mark.parametrize("paper, null, lo, hi, scale, expected", NUMERIC)
def test_numeric_rules(paper, null, lo, hi, scale, expected):
    v = decide("numeric", paper, null, lo, hi, scale)
    assert v == expected
    assert consistent(_entry("numeric", paper, null, lo, hi, scale))
    assert explain("numeric", paper, null, lo, hi, scale)  # a reason for every verdict


@pytest.mark.parametrize("null, lo, hi, scale, side, expected", DIRECTIONAL)
def test_directional_rules(null, lo, hi, scale, side, expected):
    assert decide("directional", 2.0, null, lo, hi, scale, side) == expected
    assert consistent(_entry("directional", 2.0, null, lo, hi, scale, side))


@pytest.mark.parametrize("case", NUMERIC)
def test_a_verdict_that_contradicts_its_interval_is_caught(case):
    paper, null, lo, hi, scale, expected = case
    for wrong in {"confirmed", "not reproduced", "inconclusive", "refuted"} - {expected}:
        e = _entry("numeric", paper, null, lo, hi, scale, verdict=wrong)
        assert not consistent(e)
        assert any("contradicts" in p for p in problems(e)), wrong
    assert problems(_entry("numeric", paper, null, lo, hi, scale)) == []


def test_contract_problems_are_named():
    good = _entry("numeric", 2.3, 1.0, 2.0, 2.6, "log")
    assert problems(good) == []
    assert "missing 'verdict'" in problems({k: v for k, v in good.items() if k != "verdict"})
    bad = dict(good, ours={"value": 1.0, "ci95": [3.0, 2.0], "n": 3})
    assert any("reversed" in p for p in problems(bad))
    bad = dict(good, ours={"value": float("inf"), "ci95": [1.0, 2.0], "n": 3})
    assert any("finite" in p for p in problems(bad))
    bad = dict(good, ours={"value": 1.0, "ci95": [1.0, 2.0], "n": 0})
    assert any("n must be" in p for p in problems(bad))
    assert any("not one of" in p for p in problems(dict(good, verdict="holds")))


@pytest.mark.parametrize("change", [
    {"ours": {"value": 1.0, "n": 3, "x": 0}},            # no ci95 (was a KeyError)
    {"ours": {"value": 1.0, "ci95": ["a", 2.0], "n": 3}},  # a string bound
    {"ours": [1, 2]}, {"verdict": ["confirmed"]}, {"paper": None}, {"null": "one"},
    {"kind": "guess"}, {"scale": "cubic"}, {"side": 0},
])
def test_a_malformed_entry_is_a_problem_and_one_error_line(change):
    from armcal.calib.errors import ArmcalError
    from armcal.evaluation.paper.rules import check_entries

    bad = dict(_entry("numeric", 2.3, 1.0, 2.0, 2.6, "log"), id="C1", **change)
    found = problems(bad)
    assert found and all(isinstance(p, str) for p in found)
    with pytest.raises(ArmcalError, match=r"^v.json: verdict entry C1: [^\n]+$"):
        check_entries([_entry("numeric", 2.3, 1.0, 2.0, 2.6, "log"), bad], "v.json")
    no_null = {k: v for k, v in _entry("numeric", 2.3, 1.0, 2.0, 2.6, "log").items()
               if k != "null"}
    assert problems(no_null) == ["missing 'null' (an entry with a kind needs it)"]
    assert problems([1]) == ["expected an object, got list"]


# ---------------------------------------------------------------------------- statistics
def test_censored_median_and_ratio():
    iv = stats.Intervals(2, 3)
    g = np.array([[100.0, np.inf, 300.0], [np.inf, np.inf, 200.0]])
    assert iv.quantile(g, 0.5).value == 300.0  # 3 of 6 reached the target by 300
    g = np.array([[100.0, np.inf, np.inf], [np.inf, np.inf, 200.0]])
    assert iv.quantile(g, 0.5).value is None  # 4 of 6 runs beyond the cap: undefined
    g2 = np.array([[100.0, 150.0, 300.0], [np.inf, 250.0, 200.0]])
    assert iv.quantile(g2, 0.5).value == 200.0  # the lower median: half reached it by 200
    assert iv.quantile_ratio(g, g, 0.5).value is None  # inf / inf: undefined
    assert iv.quantile_ratio(g, g2, 0.5).value is None  # inf: beyond the cap
    assert iv.quantile_ratio(g2, g, 0.5).value == 0.0


def test_order_statistic_ranks_are_the_binomial_ones():
    """P(x_(l) <= median <= x_(u)) >= 95 % for 12 runs: x_(3) and x_(10) (1 - 2 x 0.0193)."""
    from scipy.stats import binom

    assert stats.order_ranks(12, 0.5) == (3, 10)
    l, u = stats.order_ranks(50, 0.25)
    assert binom.cdf(l - 1, 50, 0.25) <= 0.025 < binom.cdf(l, 50, 0.25)
    assert binom.sf(u - 1, 50, 0.25) <= 0.025 < binom.sf(u - 2, 50, 0.25)
    assert stats.order_ranks(12, 0.25)[0] is None  # too few runs below: unbounded


def test_intervals_of_means_shares_and_ratios():
    from scipy.stats import binomtest

    iv = stats.Intervals(4, 3)
    same = iv.mean(np.full((4, 3), 5.0))
    assert (same.value, same.lo, same.hi, same.n, same.of) == (5.0, 5.0, 5.0, 4, "datasets")
    per_dataset = np.array([[1.0], [2.0], [3.0], [4.0]])  # once per dataset: (n, 1)
    e = iv.mean(per_dataset)
    half = 3.182446305284263 * np.std([1, 2, 3, 4], ddof=1) / 2  # t(0.975, 3)
    assert (e.value, e.lo, e.hi) == pytest.approx((2.5, 2.5 - half, 2.5 + half))
    hits = np.array([[1, 0, 1], [1, 1, 1], [0, 0, 1], [1, 0, 0]], bool)
    e = iv.share(hits)
    ci = binomtest(7, 12).proportion_ci(0.95, method="exact")
    assert (e.value, e.lo, e.hi, e.n, e.of) == pytest.approx((7 / 12, ci.low, ci.high, 12,
                                                              "runs"))
    a, b = np.array([[2.0], [2.2], [1.9], [2.1]]), np.array([[1.0], [1.1], [0.9], [1.0]])
    r = iv.ratio(a, b)
    assert r.lo < 2.05 < r.hi and r.method == "fieller"
    assert iv.ratio(a, b - 1.0).hi is None  # the denominator straddles 0: unbounded


def test_every_interval_covers_at_the_n_used():
    """Each interval's simulated coverage (stats.SIMULATED) is >= 90 % at the quick (4 x 3)
    and full (10 x 5) plans; and the simulation itself is right: for normal data the t
    interval's coverage is 95 % (checked here by an independent simulation)."""
    for n, s in ((4, 3), (10, 5)):
        for method in stats.SIMULATED:
            assert stats.coverage(method, n, s) >= 0.90, (method, n, s)
        assert stats.coverage("order statistic", n, s, 0.25) >= 0.90
    rng = np.random.default_rng(7)
    x = rng.normal(0, 1, (4000, 4, 1)) + rng.normal(0, 1, (4000, 4, 3))
    _, lo, hi = stats.t_interval(x.mean(-1))
    assert np.mean((lo <= 0) & (0 <= hi)) == pytest.approx(0.95, abs=0.012)


def test_one_estimate_with_two_verdicts_is_explained():
    """Two claims judged on one estimate whose verdicts differ get one generated sentence
    saying why (the paper's values), and none when they agree."""
    from armcal.evaluation.paper.report import one_estimate_notes

    ours = {"value": 3149.0, "ci95": [2837.0, 3461.0], "n": 4, "of": "datasets",
            "interval": "t", "coverage": 0.93}
    a = dict(_entry("numeric", 3500.0, 0.0, 2837.0, 3461.0), ours=ours, unit="um",
             claim="starts at 3500")
    b = dict(_entry("numeric", 3200.0, 0.0, 2837.0, 3461.0), ours=ours, unit="um",
             claim="starts at 3200")
    for e in (a, b):
        e["rule"] = explain(e["kind"], e["paper"], e["null"], 2837.0, 3461.0)
    assert a["verdict"] == "not reproduced" and b["verdict"] == "confirmed"
    notes = one_estimate_notes([a, b])
    assert len(notes) == 1 and "no conclusion is drawn" in notes[0]
    assert "against 3500 um not reproduced" in notes[0] and "n = 4 datasets" in notes[0]
    assert one_estimate_notes([a, dict(b, verdict=a["verdict"])]) == []
