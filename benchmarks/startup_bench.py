"""Start-up figures: fresh processes, wall time, median of 5 after a warm-up run (numba's
cache warm), one BLAS thread. Beside them, in the same run, the bare interpreter and
``python -c "import numpy"``: ``armcal --version`` aims at <= 3x the numpy import,
``calibrate`` of the README example at <= 1.5 s (docs/benchmarks.md)."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPEAT = 5
ROOT = Path(__file__).resolve().parents[1]
#: the installed console script, as a user runs it (else the same entry point)
_SCRIPT = Path(sys.executable).parent / "armcal"
ARMCAL = [str(_SCRIPT)] if _SCRIPT.exists() else [
    sys.executable, "-c", "import sys; from armcal.cli import main; sys.exit(main())"]


def wall_seconds(cmd: list[str], cwd: Path | None = None) -> float:
    """Median wall time of ``cmd`` in a fresh process, after one warm-up run."""
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    env.pop("ARMCAL_FK", None)  # as a user runs it: the FK backend chosen by the command
    subprocess.run(cmd, check=True, env=env, capture_output=True, cwd=cwd)
    times = []
    for _ in range(REPEAT):
        t = time.perf_counter()
        subprocess.run(cmd, check=True, env=env, capture_output=True, cwd=cwd)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def run() -> dict:
    bare = wall_seconds([sys.executable, "-c", "pass"])
    numpy = wall_seconds([sys.executable, "-c", "import numpy"])
    version = wall_seconds([*ARMCAL, "--version"])
    with tempfile.TemporaryDirectory() as tmp:
        cal = wall_seconds([*ARMCAL, "calibrate", "scenarios/data/example_probes.csv",
                            "--model", "rpy", "--method", "lm", "--sphere-radius-mm", "12.5",
                            "--out", str(Path(tmp) / "cal.json"), "--quiet"], cwd=ROOT)
    return {"python_startup_seconds": bare, "import_numpy_seconds": numpy,
            "cli_startup_seconds": version, "cli_startup_vs_import_numpy": version / numpy,
            "calibrate_example_seconds": cal}
