"""The real-data (LOPO) summary: a table per unit and spec, and one picture.

From the records of :mod:`armcal.evaluation.runs.lopo` (one per unit, spec, held-out
position): per unit and spec the mean over positions of the consistency and of the absolute
distance error [um] (docs/real-data.md, "Metrics"); beside the peer's calibration, the
per-position differences (spec - peer), their mean and its standard error over positions
(paired: the same held-out positions), and whether the spec's two means are both below the
peer's. Every figure is computed from the records.
"""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from armcal.calib.io.atomic import atomic_write_bytes, atomic_write_text
from armcal.evaluation.runs.lopo import NOMINAL, PEER

#: the configuration docs/real-data.md recommends (chosen by physics, the same for every unit)
RECOMMENDED = ("rpy:elastic3", "per-artifact")
COLUMNS = ("unit", "spec", "weights", "positions", "consistency_um", "abs_distance_error_um",
           "d_consistency_vs_peer_um", "se_d_consistency_um", "d_abs_distance_vs_peer_um",
           "se_d_abs_distance_um", "below_peer_on_both")


def _by(records, unit: str, spec: str) -> dict:
    return {r["position"]: r for r in records if r["unit"] == unit and r["spec"] == spec}


def _paired(a: dict, b: dict, key) -> tuple[float, float]:
    """(mean, standard error) over positions of key(a) - key(b)."""
    d = np.array([key(a[p]) - key(b[p]) for p in a])
    se = float(d.std(ddof=1) / math.sqrt(len(d))) if len(d) > 1 else float("nan")
    return float(d.mean()), se


def summary_rows(records: list[dict]) -> list[dict]:
    """One row (:data:`COLUMNS`) per unit and spec, in the records' order."""
    seen, rows = [], []
    for r in records:
        if (r["unit"], r["spec"]) not in seen:
            seen.append((r["unit"], r["spec"]))
    cons = lambda r: r["consistency_um"]  # noqa: E731
    absde = lambda r: abs(r["distance_error_um"])  # noqa: E731
    for unit, spec in seen:
        mine = _by(records, unit, spec)
        row = dict.fromkeys(COLUMNS)
        row.update(unit=unit, spec=spec, weights=next(iter(mine.values()))["weights"] or "-",
                   positions=len(mine),
                   consistency_um=float(np.mean([cons(r) for r in mine.values()])),
                   abs_distance_error_um=float(np.mean([absde(r) for r in mine.values()])))
        peer = _by(records, unit, PEER)
        if peer and spec != PEER and set(peer) == set(mine):
            row["d_consistency_vs_peer_um"], row["se_d_consistency_um"] = _paired(mine, peer,
                                                                                 cons)
            row["d_abs_distance_vs_peer_um"], row["se_d_abs_distance_um"] = _paired(mine, peer,
                                                                                   absde)
            row["below_peer_on_both"] = bool(row["d_consistency_vs_peer_um"] < 0
                                             and row["d_abs_distance_vs_peer_um"] < 0)
        rows.append(row)
    return rows


def _fmt(v, digits: int = 0) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "nan" if not math.isfinite(v) else f"{v:.{digits}f}"
    return str(v)


PAIRED = (("d_consistency_vs_peer_um", "se_d_consistency_um"),
          ("d_abs_distance_vs_peer_um", "se_d_abs_distance_um"))


def _pm(row, d, se) -> str:
    return "-" if row[d] is None else f"{row[d]:+.0f} ± {row[se]:.0f}"


def sentences(rows: list[dict]) -> list[str]:
    """Per unit: the recommended configuration against the peer, from the numbers."""
    out = []
    for row in rows:
        if (row["spec"], row["weights"]) != RECOMMENDED or row["below_peer_on_both"] is None:
            continue
        peer = next(r for r in rows if r["unit"] == row["unit"] and r["spec"] == PEER)
        verdict = "below" if row["below_peer_on_both"] else "not below"
        out.append(f"{row['unit']}: {row['spec']} ({row['weights']} weights) held out "
                   f"{row['consistency_um']:.0f} um consistency / "
                   f"{row['abs_distance_error_um']:.0f} um |distance error| against the peer's "
                   f"{peer['consistency_um']:.0f} / {peer['abs_distance_error_um']:.0f} um "
                   f"(paired differences {_pm(row, *PAIRED[0])} and {_pm(row, *PAIRED[1])} um, "
                   f"mean ± standard error over {row['positions']} positions): {verdict} the "
                   "peer on both.")
    return out


def summary_markdown(rows: list[dict], command: str = "") -> str:
    lines = ["# Real data: leave one tool position out", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += ["Means over the held-out positions (docs/real-data.md, \"Metrics\"); the "
              "differences to the peer are paired by position (mean ± standard error).", "",
              "| unit | spec | weights | positions | consistency [um] | abs distance error "
              "[um] | vs peer: consistency [um] | vs peer: abs distance [um] | below peer on "
              "both |", "|---|---|---|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        lines.append(f"| {r['unit']} | {r['spec']} | {r['weights']} | {r['positions']} | "
                     f"{_fmt(r['consistency_um'])} | {_fmt(r['abs_distance_error_um'])} | "
                     f"{_pm(r, 'd_consistency_vs_peer_um', 'se_d_consistency_um')} | "
                     f"{_pm(r, 'd_abs_distance_vs_peer_um', 'se_d_abs_distance_um')} | "
                     f"{_fmt(r['below_peer_on_both'])} |")
    text = sentences(rows)
    if text:
        lines += ["", *text]
    return "\n".join(lines) + "\n"


def summary_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r[k] is None else r[k]) for k in COLUMNS})
    return buf.getvalue()


def write_summary(rows: list[dict], md_path, csv_path, command: str = "") -> None:
    atomic_write_text(md_path, summary_markdown(rows, command))
    atomic_write_text(csv_path, summary_csv(rows))


def picture_png(records: list[dict], out) -> None:
    """Per unit (columns) the consistency and |distance error| (rows) of every fitted spec
    and the peer: a bar at the mean over held-out positions, a dot per position; the
    nominal's mean, far larger, in the panel's title."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units = list(dict.fromkeys(r["unit"] for r in records))
    specs = [s for s in dict.fromkeys(r["spec"] for r in records) if s != NOMINAL]
    width = max(7.0, 1.0 + 0.75 * len(specs) * len(units))
    fig, axes = plt.subplots(2, len(units), figsize=(width, 7.5), squeeze=False)
    metrics = (("consistency_um", "held-out consistency [µm]"),
               ("distance_error_um", "held-out |distance error| [µm]"))
    for c, unit in enumerate(units):
        for k, (key, label) in enumerate(metrics):
            ax = axes[k, c]
            for i, spec in enumerate(specs):
                v = np.abs([r[key] for r in records if r["unit"] == unit and r["spec"] == spec])
                if not len(v):
                    continue
                colour = "tab:gray" if spec == PEER else "tab:blue"
                ax.bar(i, v.mean(), color=colour, alpha=0.6)
                ax.plot(np.full(len(v), i), v, "k.", ms=4)
            nominal = np.abs([r[key] for r in records
                              if r["unit"] == unit and r["spec"] == NOMINAL])
            ax.set_xticks(range(len(specs)), specs, rotation=45, ha="right", fontsize=9)
            ax.set_ylabel(label)
            title = unit if k == 0 else ""
            if len(nominal):
                title += f"{' — ' if title else ''}nominal: {nominal.mean():.0f} µm"
            ax.set_title(title, fontsize=10)
            ax.grid(axis="y", alpha=0.3)
    fig.suptitle("Leave one tool position out: bars = mean over positions, dots = positions\n"
                 "(grey: the peer's published calibration)", fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(out, buf.getvalue())
