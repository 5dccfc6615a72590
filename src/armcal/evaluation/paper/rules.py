"""The verdict rules: from a claim and our 95 % interval to a verdict, nothing else.

A **numeric** claim states a value (the paper's ``paper``, e.g. "2.3x fewer generations");
``null`` is the value of no effect (ratio 1, difference 0, level 0) and ``scale`` the scale
on which distances are measured (``log`` for ratios and levels, ``linear`` for differences):

* the interval excludes the paper's value -> ``not reproduced``;
* it contains it but is wider than the claimed effect itself, i.e. its width exceeds the
  distance from the paper's value to the null (on ``scale``) -> ``inconclusive``: such an
  interval cannot place our value to within the size of the effect being claimed;
* otherwise -> ``confirmed``.

A **directional** claim states a side of the null (``side`` +1: above, -1: below):
``confirmed`` when the interval lies wholly on that side, ``refuted`` when wholly on the
other, ``inconclusive`` when it touches or straddles the null.

An unbounded interval end is ``None``. :func:`decide` is pure; :func:`problems` checks a
written verdict entry (contract and consistency: what the tests use) and :func:`check_entries`
refuses a list with an unsound entry (``armcal reproduce-paper`` checks what it writes).
"""

from __future__ import annotations

import math

from armcal.calib.errors import ArmcalError

VERDICTS = ("confirmed", "not reproduced", "refuted", "inconclusive")
KINDS = ("numeric", "directional")
SCALES = ("linear", "log")


def _t(x: float | None, scale: str, default: float) -> float:
    """x on the scale (log: natural log; x <= 0 is -inf); None -> default."""
    if x is None:
        return default
    if scale == "log":
        return math.log(x) if x > 0 else -math.inf
    return float(x)


def width(lo, hi, scale: str) -> float:
    """The interval's width on the scale (inf if unbounded)."""
    return _t(hi, scale, math.inf) - _t(lo, scale, -math.inf)


def resolution(paper: float, null: float, scale: str) -> float:
    """The claimed effect: the distance from the paper's value to the null on the scale."""
    return abs(_t(paper, scale, math.nan) - _t(null, scale, math.nan))


def decide(kind: str, paper: float, null: float, lo, hi, scale: str = "linear",
           side: int = 1) -> str:
    """The verdict of a claim given our 95 % interval [lo, hi] (None: unbounded)."""
    if kind not in KINDS or scale not in SCALES or side not in (1, -1):
        raise ValueError(f"claim kind {kind!r}, scale {scale!r}, side {side!r}")
    lo_t, hi_t = _t(lo, scale, -math.inf), _t(hi, scale, math.inf)
    if kind == "numeric":
        p = _t(paper, scale, math.nan)
        if not lo_t <= p <= hi_t:
            return "not reproduced"
        return "inconclusive" if hi_t - lo_t > resolution(paper, null, scale) else "confirmed"
    n = _t(null, scale, math.nan)
    if lo_t > n:
        return "confirmed" if side > 0 else "refuted"
    if hi_t < n:
        return "refuted" if side > 0 else "confirmed"
    return "inconclusive"


def explain(kind: str, paper: float, null: float, lo, hi, scale: str = "linear",
            side: int = 1, fmt=lambda v: f"{float(f'{v:.3g}'):g}") -> str:
    """Why :func:`decide` gave its verdict, in one clause (numbers from the arguments)."""
    v = decide(kind, paper, null, lo, hi, scale, side)
    if kind == "directional":
        where = {"confirmed": "wholly on the claimed side of", "refuted": "wholly on the other "
                 "side of", "inconclusive": "across"}[v]
        return f"the interval lies {where} {fmt(null)}"
    if v == "not reproduced":
        return f"the interval excludes the paper's {fmt(paper)}"
    w, r = width(lo, hi, scale), resolution(paper, null, scale)
    if math.isinf(w):
        size = "is unbounded"
    elif scale == "log":
        size = f"has ends a factor {fmt(math.exp(w))} apart"
    else:
        size = f"is {fmt(w)} wide"
    effect = (f"a factor {fmt(math.exp(r))}" if scale == "log" else fmt(r))
    rel = "more than" if v == "inconclusive" else "no more than"
    return (f"the interval contains the paper's {fmt(paper)} and {size}, {rel} the claimed "
            f"effect ({effect} from no effect, {fmt(null)})")


def _number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def problems(entry) -> list[str]:
    """What is wrong with a verdict entry: contract fields, types, and a verdict that its
    own interval does not give. Empty when the entry is sound; never raises, whatever the
    entry holds."""
    if not isinstance(entry, dict):
        return [f"expected an object, got {type(entry).__name__}"]
    out = [f"missing {key!r}" for key in ("claim", "paper", "ours", "verdict")
           if key not in entry]
    if out:
        return out
    if not isinstance(entry["claim"], str) or not entry["claim"]:
        out.append("claim must be a non-empty string")
    if not isinstance(entry["verdict"], str) or entry["verdict"] not in VERDICTS:
        out.append(f"verdict {entry['verdict']!r} not one of {VERDICTS}")
    ours = entry["ours"]
    if not isinstance(ours, dict) or not {"value", "ci95", "n"} <= set(ours):
        return out + ["ours must have value, ci95, n"]
    if not isinstance(ours["ci95"], list) or len(ours["ci95"]) != 2:
        return out + ["ci95 must be [lo, hi]"]
    lo, hi = ours["ci95"]
    for name, x in (("value", ours["value"]), ("ci95[0]", lo), ("ci95[1]", hi)):
        if x is not None and not _number(x):
            out.append(f"{name} must be a finite number or null, got {x!r}")
    if _number(lo) and _number(hi) and lo > hi:
        out.append(f"ci95 [{lo}, {hi}] is reversed")
    if isinstance(ours["n"], bool) or not isinstance(ours["n"], int) or ours["n"] < 1:
        out.append(f"n must be a positive integer, got {ours['n']!r}")
    if out or "kind" not in entry:
        return out
    return _rule_problems(entry, lo, hi)


def _rule_problems(entry: dict, lo, hi) -> list[str]:
    """An entry that names its rule (``kind``): the rule's inputs, and its verdict."""
    if "null" not in entry:
        return ["missing 'null' (an entry with a kind needs it)"]
    scale, side = entry.get("scale", "linear"), entry.get("side", 1)
    if entry["kind"] not in KINDS or scale not in SCALES or side not in (1, -1):
        return [f"kind {entry['kind']!r}, scale {scale!r}, side {side!r}: expected kind in "
                f"{KINDS}, scale in {SCALES}, side 1 or -1"]
    bad = [k for k in ("paper", "null") if not _number(entry[k])]
    if bad:
        return [f"{k} must be a finite number, got {entry[k]!r}" for k in bad]
    expected = decide(entry["kind"], entry["paper"], entry["null"], lo, hi, scale, side)
    if entry["verdict"] != expected:
        return [f"verdict {entry['verdict']!r} contradicts its interval [{lo}, {hi}] "
                f"(the rules give {expected!r})"]
    return []


def check_entries(entries, where: str) -> None:
    """ArmcalError (one line naming ``where``, the entry and what is wrong) unless every
    verdict entry is sound (:func:`problems`)."""
    if not isinstance(entries, list):
        raise ArmcalError(f"{where}: expected a list of verdict entries")
    for k, e in enumerate(entries):
        found = problems(e)
        if found:
            name = e.get("id", f"#{k}") if isinstance(e, dict) else f"#{k}"
            raise ArmcalError(f"{where}: verdict entry {name}: {'; '.join(found)}")
