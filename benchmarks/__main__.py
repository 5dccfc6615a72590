"""``python -m benchmarks``: speed figures as one JSON object (the keys: docs/benchmarks.md)."""

from __future__ import annotations

import importlib
import json
import os
import platform
import sys
import time

from threadpoolctl import threadpool_limits

from .timing import fk_backend

MODULES = ("startup_bench", "core_bench", "sim_bench", "calib_bench", "suite_bench", "lm_bench",
           "paper_bench", "arm_bench")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    only = set(argv)
    out: dict = {}
    for name in MODULES:
        if only and name not in only:
            continue
        try:
            mod = importlib.import_module(f"benchmarks.{name}")
        except ModuleNotFoundError as e:
            if e.name == f"benchmarks.{name}":
                continue
            raise
        t = time.perf_counter()
        # one BLAS thread: the figures are single-threaded; in-process FK on the compiled
        # kernels, as the figures are defined (the command-line timings run without it)
        with threadpool_limits(limits=1), fk_backend("numba"):
            out.update(mod.run())
        print(f"benchmarks: {name} took {time.perf_counter() - t:.1f} s", file=sys.stderr)
    out["machine"] = {"cpus": os.cpu_count(), "python": platform.python_version(),
                      "processor": platform.processor() or platform.machine(),
                      "blas_threads": 1, "load_average_1min": os.getloadavg()[0]}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
