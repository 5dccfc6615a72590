"""The report's model comparison per arm (the ``arms`` suite, or any suite over several arms).

Per variant (one arm with one error set), every model's held-out error pooled over the seeds
(RMS over seeds, 95 % percentile-bootstrap interval over seeds), its ratio to the best
model's on the same datasets (paired by seed, bootstrap interval) and its pooled held-out /
floor; the sentences are generated from those numbers. A model is flagged when it does not
fit: its calibrations stopped without converging, or its training residual (the paper's f)
is more than :data:`NO_FIT` times the best model's on the same datasets (lower interval
bound), i.e. the model cannot represent what the best one represents (DH where consecutive
axes are parallel).
"""

from __future__ import annotations

import math

import numpy as np

from armcal.evaluation.reports.stats import percentile_ci, pooled_ratio

#: a model "does not fit" when the lower bound of its f ratio to the best exceeds this
NO_FIT = 1.5
#: ratios whose interval lies within [1 / SAME, SAME] are "the same as the best"
SAME = 1.02


def variant_arms(manifest: dict) -> dict:
    """{variant: the arm its scenario simulates} from a run's suite.json."""
    out = {}
    for name in manifest.get("variants", {}):
        base = manifest.get("variant_bases", {}).get(name, manifest.get("base_scenario", {}))
        over = manifest["variants"][name]
        out[name] = over.get("arm", base.get("arm", "paper_arm"))
    return out


def _rms(v) -> float:
    return float(np.sqrt(np.mean(np.square(v))))


def _rms_ci(h: np.ndarray):
    if len(h) < 3 or np.ptp(h) == 0:
        return math.nan, math.nan
    return percentile_ci((h,), lambda x, axis=-1: np.sqrt(np.mean(x**2, axis=axis)),
                         paired=False)


def paired_ratio(a: dict, b: dict, key: str):
    """(ratio of RMS over the common keys, lo, hi, n) of ``key`` of the records of a to those
    of b, both {pairing key (a seed): record}; a paired percentile-bootstrap interval."""
    seeds = sorted(set(a) & set(b))
    x = np.array([a[s][key] for s in seeds], float)
    y = np.array([b[s][key] for s in seeds], float)
    if not len(seeds) or not np.all(y > 0):
        return math.nan, math.nan, math.nan, 0

    def stat(u, v, axis=-1):
        return np.sqrt(np.mean(u**2, axis=axis)) / np.sqrt(np.mean(v**2, axis=axis))

    r = float(stat(x, y))
    if len(seeds) >= 2 and np.ptp(x / y) == 0:  # the same numbers: no spread to resample
        return r, r, r, len(seeds)
    if len(seeds) < 3:
        return r, math.nan, math.nan, len(seeds)
    lo, hi = percentile_ci((x, y), stat, paired=True)
    return r, lo, hi, len(seeds)


def _ci(lo, hi, fmt="{:.2f}") -> str:
    return f" [{fmt.format(lo)}, {fmt.format(hi)}]" if math.isfinite(lo) else ""


def model_stats(recs: list[dict]) -> dict:
    """{model: {seed: record}} of one variant's records with a held-out error."""
    out: dict = {}
    for r in recs:
        if r.get("heldout_rms_um") is not None:
            out.setdefault(r["model"], {})[r["seed"]] = r
    return out


def _row(model, by_seed, best, best_seeds) -> dict:
    h = np.array([r["heldout_rms_um"] for r in by_seed.values()])
    pairs = [(r["heldout_rms_um"], r["floor_um"]) for r in by_seed.values()
             if r.get("floor_um")]
    ratio_f = pooled_ratio(list(by_seed.values())) if pairs else (math.nan,) * 3 + (0,)
    x, lo, hi, _ = paired_ratio(by_seed, best_seeds, "heldout_rms_um")
    fx, flo, fhi, _ = paired_ratio(by_seed, best_seeds, "train_rms_um")
    stopped = sum(r.get("calib_status") not in ("converged", None) for r in by_seed.values())
    return {"model": model, "n": len(h), "rms": _rms(h), "rms_ci": _rms_ci(h),
            "x_best": (x, lo, hi), "f_best": (fx, flo, fhi), "floor": ratio_f,
            "f": _rms([r["train_rms_um"] for r in by_seed.values()]), "stopped": stopped,
            "best": model == best}


def variant_rows(recs: list[dict]) -> list[dict]:
    """The models of one variant, best (lowest pooled held-out RMS) first."""
    stats = model_stats(recs)
    if not stats:
        return []
    best = min(stats, key=lambda m: _rms([r["heldout_rms_um"] for r in stats[m].values()]))
    rows = [_row(m, stats[m], best, stats[best]) for m in stats]
    return sorted(rows, key=lambda r: r["rms"])


def _table(rows: list[dict]) -> list[str]:
    head = ["model", "n", "held-out RMS over seeds [µm] [95 % CI]", "× the best [95 % CI]",
            "held-out / floor [95 % CI]", "f (train), RMS [µm]", "× the best's f [95 % CI]",
            "not converged"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        x, lo, hi = r["x_best"]
        fx, flo, fhi = r["f_best"]
        fr, frlo, frhi, _ = r["floor"]
        out.append("| " + " | ".join([
            r["model"] + (" (best)" if r["best"] else ""), str(r["n"]),
            f"{r['rms']:.2f}{_ci(*r['rms_ci'])}", f"{x:.3f}{_ci(lo, hi, '{:.3f}')}",
            f"{fr:.2f}{_ci(frlo, frhi)}" if math.isfinite(fr) else "–", f"{r['f']:.2f}",
            f"{fx:.2f}{_ci(flo, fhi)}", f"{r['stopped']} of {r['n']}"]) + " |")
    return out


def _same(lo, hi) -> bool:
    return math.isfinite(lo) and 1 / SAME <= lo and hi <= SAME


def _sentence(variant: str, arm: str, rows: list[dict]) -> str:
    best = rows[0]
    lo, hi = best["rms_ci"]
    parts = [f"- **{arm}, {variant}**: {best['model']} recovers best, held-out "
             f"{best['rms']:.2f} µm RMS over {best['n']} seeds{_ci(lo, hi)}"]
    fr, frlo, frhi, _ = best["floor"]
    if math.isfinite(fr):
        parts.append(f" ({fr:.2f}×{_ci(frlo, frhi)} its floor)")
    same, worse, unclear, single = [], [], [], []
    for r in rows[1:]:
        x, lo, hi = r["x_best"]
        text = f"{r['model']} {x:.3f}×{_ci(lo, hi, '{:.3f}')}"
        if not math.isfinite(lo):
            single.append(text)
        elif _same(lo, hi):
            same.append(r["model"])
        elif lo > 1:
            worse.append(text)
        else:
            unclear.append(text)
    if same:
        parts.append(f"; the same (within {100 * (SAME - 1):.0f} %, 95 % CI): "
                     f"{', '.join(same)}")
    if worse:
        parts.append(f"; worse: {', '.join(worse)} its held-out error")
    if unclear:
        parts.append(f"; not distinguishable from it at 95 %: {', '.join(unclear)}")
    if single:
        parts.append(f"; without an interval (fewer than 3 seeds): {', '.join(single)}")
    return "".join(parts) + "."


def _flags(variant: str, arm: str, rows: list[dict]) -> list[str]:
    out = []
    for r in rows:
        fx, flo, fhi = r["f_best"]
        no_fit = math.isfinite(flo) and flo > NO_FIT
        if not (no_fit or r["stopped"]):
            continue
        fr, frlo, frhi, _ = r["floor"]
        why = []
        if no_fit:
            why.append(f"its training residual f is {fx:.2f}×{_ci(flo, fhi)} the best model's "
                       f"on the same datasets (it cannot represent the arm), its held-out "
                       f"error {fr:.1f}×{_ci(frlo, frhi, '{:.1f}')} its floor")
        if r["stopped"]:
            why.append(f"{r['stopped']} of {r['n']} calibrations stopped without converging")
        out.append(f"- ⚠ {r['model']} on {arm} ({variant}): " + "; ".join(why) + ".")
    return out


def arms_sections(records: list[dict], manifest: dict) -> list[str]:
    """The report's "Which model recovers best, per arm" section (suites over more than one
    arm or over an arm file); empty otherwise."""
    arms = variant_arms(manifest)
    if len(set(arms.values())) < 2 and set(arms.values()) <= {"paper_arm"}:
        return []
    lines = ["## Which model recovers best, per arm", "",
             "Per arm and error set, every model's held-out error pooled over the seeds, its "
             "ratio to the best model's on the same datasets (paired by seed) and to its floor, "
             "each with a 95 % percentile-bootstrap interval over the seeds; a model is "
             f"flagged when its calibrations do not converge or its training residual is more "
             f"than {NO_FIT}× the best's (lower interval bound).", ""]
    sentences, flags = [], []
    for variant in sorted({r.get("variant", "") for r in records}):
        rows = variant_rows([r for r in records if r.get("variant", "") == variant])
        if not rows:
            continue
        arm = arms.get(variant, "paper_arm")
        lines += [f"### {arm}: {variant or '-'}", "", *_table(rows), ""]
        sentences.append(_sentence(variant or "-", arm, rows))
        flags += _flags(variant or "-", arm, rows)
    return lines + ["### In words", "", *sentences, ""] + (
        ["### Models that do not fit", "", *flags, ""] if flags else [])
