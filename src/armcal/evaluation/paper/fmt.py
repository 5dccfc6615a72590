"""How the report writes numbers: estimates with intervals, spreads, generation counts."""

from __future__ import annotations

import numpy as np


def num(x, digits: int = 3) -> str:
    """x to ``digits`` significant digits (no exponent below 1e6); None -> 'n/a'."""
    if x is None or not np.isfinite(x):
        return "n/a"
    if x == 0:
        return "0"
    mag = int(np.floor(np.log10(abs(x))))
    decimals = max(digits - 1 - mag, 0)
    return f"{x:.{decimals}f}"


def short(x: float) -> str:
    """x to 3 significant digits without trailing zeros (2.3, 4.62, 3500)."""
    return f"{float(f'{x:.3g}'):g}"


def basis(e: dict) -> str:
    """What an interval rests on: 'n = 4 datasets, t, coverage 93 %' (n, its units, the
    interval and its simulated coverage at this n, paper/stats.py)."""
    cov = e.get("coverage")
    c = "coverage not simulated" if cov is None else f"coverage {100 * cov:.0f} %"
    return f"n = {e['n']} {e.get('of', 'datasets')}, {e.get('interval', 'interval')}, {c}"


def est(e: dict, digits: int = 3, unit: str = "", with_basis: bool = True) -> str:
    """An estimate dict {value, ci95, n, ...}: 'v unit [lo, hi] (n = .., interval,
    coverage ..)' (unbounded ends as -inf/inf, an undefined value as 'undefined')."""
    lo, hi = e["ci95"]
    u = "x" if unit == "x" else (f" {unit}" if unit else "")
    v = "undefined" if e["value"] is None else num(e["value"], digits) + u
    los = "-inf" if lo is None else num(lo, digits)
    his = "inf" if hi is None else num(hi, digits)
    return f"{v} [{los}, {his}]" + (f" ({basis(e)})" if with_basis else "")


def generations(e: dict, cap: int | None) -> str:
    """A median generation count 'g [lo, hi]'; null (a median beyond the cap) is '> cap'."""
    def one(x):
        return f"> {cap}" if x is None else f"{x:.0f}"
    lo, hi = e["ci95"]
    return f"{one(e['value'])} [{one(lo)}, {one(hi)}] ({basis(e)})"


def share(e: dict) -> str:
    """A rate in [0, 1] as a percentage with its interval."""
    lo, hi = e["ci95"]
    return (f"{100 * e['value']:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}] ({basis(e)})"
            if e["value"] is not None and lo is not None and hi is not None else "n/a")


def points(e: dict) -> str:
    """A difference of two rates in percentage points with its interval."""
    lo, hi = e["ci95"]
    if e["value"] is None or lo is None or hi is None:
        return "n/a"
    return f"{100 * e['value']:+.0f} [{100 * lo:+.0f}, {100 * hi:+.0f}] points ({basis(e)})"


def spread(values, fmt: str = "{:.1f}") -> str:
    """Mean ± sd of the finite values ('—' if none; the value alone if one)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], float)
    if not v.size:
        return "—"
    if v.size == 1:
        return fmt.format(v[0])
    return f"{fmt.format(v.mean())} ± {fmt.format(v.std(ddof=1))}"
