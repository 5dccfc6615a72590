"""``python -m benchmarks.readme_table BENCH.json``: the README's performance table (Markdown)
from the JSON object ``python -m benchmarks`` printed. Every row: the figure, its baseline of
the same run and their ratio; nothing is typed in by hand."""

from __future__ import annotations

import json
import sys

#: (label, key, baseline key or None, ratio key or None, unit, aim)
ROWS = (
    ("armcal --version", "cli_startup_seconds", "import_numpy_seconds",
     "cli_startup_vs_import_numpy", "s", "≤ 3× import numpy"),
    ("calibrate, README example", "calibrate_example_seconds", None, None, "s", "≤ 1.5"),
    ("FK, 10⁵ configurations", "fk_tips_per_s", "fk_numpy_4x4_tips_per_s",
     "fk_speedup_vs_numpy_4x4", "tips/s", "≥ 5e7"),
    ("population FK, 40 × 40", "fk_population_tips_per_s",
     "fk_population_numpy_reference_tips_per_s", "fk_population_speedup_vs_numpy_reference",
     "tips/s", "≥ 5e7"),
    ("population f, 40 individuals", "population_f_seconds", "population_f_numpy_seconds",
     "population_f_speedup_vs_numpy", "s", ""),
    ("NGA, 1000 generations", "nga_seconds", "nga_python_generation_seconds",
     "nga_speedup_vs_python_generation", "s", "≤ 0.08"),
    ("general GA, 1000 generations", "ga_seconds", "ga_python_generation_seconds",
     "ga_speedup_vs_python_generation", "s", ""),
    ("CMA-ES, 1000 generations", "cmaes_seconds", "cmaes_cma_package_seconds",
     "cmaes_speedup_vs_cma_package", "s", "≤ 0.3"),
    ("simulated touches, compliant arm", "touches_per_s", "touches_per_s_numpy_planner",
     "touches_speedup_vs_numpy_planner", "touches/s", "≥ 1500"),
    ("Jacobian rows, 160 touches", "jacobian_rows_per_s", None, None, "rows/s", ""),
    ("LM, 4 spheres × 40", "lm_seconds", None, None, "s", "≤ 0.01"),
    ("LM, 1000 spheres × 8 (block path)", "lm_many_spheres_seconds",
     "lm_many_spheres_dense_seconds_extrapolated", "lm_many_spheres_speedup_vs_dense_extrapolated",
     "s", "≤ 5"),
    ("LM, 1000 spheres × 8: peak memory", "lm_many_spheres_peak_mib",
     "lm_many_spheres_dense_peak_mib_extrapolated", None, "MiB", "≤ 1024"),
    ("suite expansion, 10⁴ cases", "suite_expand_seconds", "suite_expand_baseline_seconds",
     "suite_expand_speedup_vs_baseline", "s", "≤ 1"),
    ("suite.json, 10⁴ cases", "suite_json_bytes", "suite_json_baseline_bytes", None, "bytes",
     "≤ 5e6"),
    ("suite, 1 worker", "suite_cases_per_s_1", None, None, "cases/s", ""),
    ("suite, 2 workers", "suite_cases_per_s_2", "suite_cases_per_s_1", "suite_speedup_2_vs_1",
     "cases/s", "≥ 1.9×"),
    ("reproduce-paper --quick", "reproduce_paper_seconds", None, None, "s", "≤ 120"),
    ("reproduce-paper (full)", "reproduce_paper_full_seconds", None, None, "s", "≤ 60"),
)


def _fmt(v) -> str:
    if v is None:
        return "—"
    return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.2e}"


def table(bench: dict) -> str:
    lines = ["| figure | value | unit | baseline (same run) | ratio | aim |",
             "|---|---|---|---|---|---|"]
    for label, key, base, ratio, unit, aim in ROWS:
        if key not in bench:
            continue
        r = bench.get(ratio) if ratio else None
        lines.append(f"| {label} | {_fmt(bench[key])} | {unit} | "
                     f"{_fmt(bench.get(base)) if base else '—'} | "
                     f"{_fmt(r) + '×' if r is not None else '—'} | {aim or '—'} |")
    m = bench.get("machine", {})
    lines.append("")
    lines.append(f"One thread per figure (suite: 1 and 2 worker processes); "
                 f"{m.get('cpus', '?')} CPUs, Python {m.get('python', '?')}; "
                 f"1-minute load average {m.get('load_average_1min', float('nan')):.1f}; "
                 "JIT compilation excluded. The dense LM baseline is extrapolated from 100 "
                 "and 200 spheres (an underestimate).")
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m benchmarks.readme_table BENCH.json", file=sys.stderr)
        return 2
    with open(argv[0]) as f:
        print(table(json.load(f)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
