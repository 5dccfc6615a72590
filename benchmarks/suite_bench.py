"""Suite figures: expansion of 10⁴ cases (and its suite.json) against the per-case baseline,
and throughput with 1 and 2 local workers (issues: scenario suites, speed)."""

from __future__ import annotations

import itertools
import shutil
import tempfile
import time
from pathlib import Path

from armcal.calib.io.jsonfile import dumps
from armcal.evaluation.runs.runner import LocalExecutor, pin_threads, run_suite
from armcal.evaluation.runs.suite import _digest, suite_from_dict

BENCH_SUITE = {
    "name": "bench",
    "base": "multi-sphere",
    "seeds": list(range(1, 21)),
    "models": ["rpy", "rpy+", "dh"],
    "methods": ["lm"],
    "calibrate": {"max_iterations": 50},
    "score": {"heldout": 100, "iso": True},
}

#: 100 seeds x 5 models x 20 grid points = 10⁴ cases
EXPAND_SUITE = {
    "name": "expand",
    "base": "multi-sphere",
    "seeds": list(range(100)),
    "models": ["rpy", "rpy+", "dh", "mdh", "poe"],
    "methods": ["lm"],
    "grid": {"encoder.read_noise_arcsec": [0.05 * k for k in range(20)]},
    "calibrate": {"max_iterations": 50},
    "score": {"heldout": 100, "iso": True},
}


def per_case_baseline(d: dict) -> tuple[list[str], str]:
    """The straightforward expansion armcal did before (no variants here): one validated
    scenario per grid point, then for every case its scenario's content hash again (the
    dataset key) and a full copy of scenario and options in suite.json.
    Returns (case ids, suite.json text)."""
    from armcal.scenarios.schema import load_scenario, merge, scenario_from_dict

    base = merge(load_scenario(d["base"]).to_dict(), d.get("overrides", {}))
    keys, cases = list(d["grid"]), []
    for combo in itertools.product(*(d["grid"][k] for k in keys)):
        axes = dict(zip(keys, combo, strict=True))
        sc = scenario_from_dict(merge(base, axes), "baseline")
        sc_dict = sc.to_dict()
        for seed, model, method in itertools.product(d["seeds"], d["models"], d["methods"]):
            dkey = _digest({"scenario": sc.content_hash(), "seed": seed})[:16]
            ident = {"variant": "", "axes": axes, "seed": seed, "model": model,
                     "method": method}
            cid = f"{model}-{method}-s{seed}-{_digest(ident)[:10]}"
            cases.append({"case_id": cid, "dataset_key": dkey, "scenario": sc_dict,
                          "seed": seed, "model": model, "method": method, "variant": "",
                          "axes": axes, "calibrate": d["calibrate"], "score": d["score"]})
    text = dumps({"suite": d["name"], "cases": cases})
    return [c["case_id"] for c in cases], text


def expand() -> dict:
    t = time.perf_counter()
    suite = suite_from_dict(EXPAND_SUITE, "benchmarks/suite_bench.py")
    text = dumps(suite.manifest())
    seconds = time.perf_counter() - t
    t = time.perf_counter()
    ids, base = per_case_baseline(EXPAND_SUITE)
    base_seconds = time.perf_counter() - t
    if ids != [c.case_id for c in suite.cases]:
        raise RuntimeError("suite expansion: case ids differ from the baseline's")
    return {"suite_expand_cases": len(suite.cases),
            "suite_expand_seconds": seconds,
            "suite_json_bytes": len(text.encode()),
            "suite_expand_baseline_seconds": base_seconds,
            "suite_json_baseline_bytes": len(base.encode()),
            "suite_expand_speedup_vs_baseline": base_seconds / seconds}


def run() -> dict:
    out = expand()
    suite = suite_from_dict(BENCH_SUITE, "benchmarks/suite_bench.py")
    out["suite_cases"] = len(suite.cases)
    tmp = Path(tempfile.mkdtemp(prefix="armcal-bench-"))
    # start the (process-wide) forkserver first, so neither timing pays for it alone
    ex = LocalExecutor(1)
    ex.submit(pin_threads).result()
    ex.close()
    try:
        for workers in (1, 2):
            t = time.perf_counter()
            s = run_suite(suite, tmp / f"w{workers}", workers=workers, progress=False)
            dt = time.perf_counter() - t
            if s["failed_total"]:
                raise RuntimeError(f"benchmark suite: {s['failed_total']} cases failed")
            out[f"suite_cases_per_s_{workers}"] = len(suite.cases) / dt
            out[f"suite_wall_seconds_{workers}"] = dt
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    out["suite_speedup_2_vs_1"] = out["suite_cases_per_s_2"] / out["suite_cases_per_s_1"]
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(expand(), indent=1))
