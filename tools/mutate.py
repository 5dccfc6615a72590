"""``python -m tools.mutate`` (``make mutate``): do the tests catch the mistakes that matter?

Each mutation of :data:`tools.mutations.MUTATIONS` is one small, deliberate mistake in the
package -- a unit factor, a kinematic convention, the rank rule, a floor term, an interval
level, a residual, a prior, a file format, a scoring rule -- that would change a reported
figure or break a contract. For each, in turn:

1. the mutation is applied to a temporary copy of the package (``src/armcal`` with its linked
   folders copied in), never to the working tree; the copy is put first on ``PYTHONPATH``
   (a check confirms that ``armcal`` is imported from it);
2. the fast tests that should catch it run against that copy (``pytest -x``);
3. the mutation is *caught* when they fail, *survives* when they pass; a selection that
   collects no test, or a mutation whose original text is not found exactly once, is an
   error (counted as a survivor: the list needs fixing).

One copy serves every mutation (each is undone before the next), so numba's cache of the
compiled kernels is built once. Options: ``--list`` prints the mutations; ``-k TEXT[,TEXT]``
runs those whose id contains one of the TEXTs; ``--baseline`` first runs every selection on
the unmutated copy (each must pass). The last line is exactly ``mutations: N, survived: S``;
the exit status is 0 only when S = 0. docs/testing.md describes every mutation.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tools.mutations import MUTATIONS, Mutation

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "src" / "armcal"
#: seconds one mutation's tests may take before the mutant counts as caught (a hang)
TIMEOUT_S = 600


def copy_package(dest: Path) -> Path:
    """A plain copy of the package (links followed, no caches) under ``dest/src``."""
    src = dest / "src"
    shutil.copytree(PACKAGE, src / "armcal", symlinks=False,
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return src


def _env(src: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(PYTHONPATH=str(src), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               MKL_NUM_THREADS="1", ARMCAL_RENDER="matplotlib")
    return env


def check_import(src: Path) -> None:
    """Fail unless ``armcal`` (and its calib) resolve to the copy."""
    code = "import armcal.calib.errors as e, armcal; print(armcal.__file__); print(e.__file__)"
    r = subprocess.run([sys.executable, "-c", code], env=_env(src), cwd=REPO,
                       capture_output=True, text=True)
    files = r.stdout.split()
    if r.returncode or len(files) != 2 or not all(Path(f).is_relative_to(src) for f in files):
        raise SystemExit(f"mutate: armcal is not imported from the copy {src}: "
                         f"{r.stdout}{r.stderr}")


def run_tests(src: Path, tests: tuple[str, ...]) -> tuple[int, float, str]:
    """(pytest exit status, seconds, last output line) of ``tests`` against the copy;
    status -1 when it timed out."""
    # pyproject's addopts apply: -q and -m 'not slow' (the fast tests only)
    cmd = [sys.executable, "-m", "pytest", "-x", "-p", "no:cacheprovider", *tests]
    t = time.perf_counter()
    try:
        r = subprocess.run(cmd, env=_env(src), cwd=REPO, capture_output=True, text=True,
                           timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return -1, time.perf_counter() - t, f"timed out after {TIMEOUT_S} s"
    lines = [x for x in r.stdout.splitlines() if x.strip()]
    failed = [x for x in lines if x.startswith(("FAILED ", "ERROR "))]
    summary = [x for x in lines if " passed" in x or " failed" in x or "no tests ran" in x]
    last = failed[0] if failed else summary[-1] if summary else lines[-1] if lines else \
        r.stderr.strip()
    return r.returncode, time.perf_counter() - t, last[:160]


class Applied:
    """The mutation applied to the copy while the block runs; the file restored after (with
    its original time stamp, so that caches keyed on it stay valid)."""

    def __init__(self, src: Path, m: Mutation):
        self.path = src / "armcal" / m.file
        self.m = m

    def __enter__(self):
        if not self.path.is_file():
            raise LookupError(f"{self.m.file}: no such module in the package")
        self.text = self.path.read_text()
        self.stat = self.path.stat()
        n = self.text.count(self.m.original)
        if n != 1:
            raise LookupError(f"{self.m.file}: the original text occurs {n} times (expected "
                              f"once): {self.m.original!r}")
        self.path.write_text(self.text.replace(self.m.original, self.m.mutated))
        return self

    def __exit__(self, *exc):
        self.path.write_text(self.text)
        os.utime(self.path, ns=(self.stat.st_atime_ns, self.stat.st_mtime_ns))
        return False


def outcome(status: int) -> str:
    """caught | survived | error, from pytest's exit status (-1: timed out)."""
    if status in (1, -1):
        return "caught"
    if status == 0:
        return "survived"
    return "error"  # 2 interrupted, 3 internal error, 4 usage, 5 no test collected


def run(mutations: list[Mutation], baseline: bool) -> int:
    started = time.perf_counter()
    survived = 0
    with tempfile.TemporaryDirectory(prefix="armcal-mutate-") as tmp:
        src = copy_package(Path(tmp))
        check_import(src)
        if baseline:
            selections = sorted({t for m in mutations for t in m.tests})
            status, seconds, last = run_tests(src, tuple(selections))
            print(f"baseline (unmutated): {last} ({seconds:.0f} s)", flush=True)
            if status != 0:
                print("mutate: the unmutated package fails its selections: fix that first")
                print(f"mutations: {len(mutations)}, survived: {len(mutations)}")
                return 1
        for i, m in enumerate(mutations, 1):
            try:
                with Applied(src, m):
                    status, seconds, last = run_tests(src, m.tests)
            except LookupError as e:
                status, seconds, last = 4, 0.0, str(e)
            verdict = outcome(status)
            survived += verdict != "caught"
            print(f"[{i:2d}/{len(mutations)}] {verdict:8s} {m.id} ({seconds:.0f} s): {last}",
                  flush=True)
    print(f"total {time.perf_counter() - started:.0f} s", flush=True)
    print(f"mutations: {len(mutations)}, survived: {survived}")
    return 0 if survived == 0 else 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.mutate", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--list", action="store_true", help="print the mutations and stop")
    ap.add_argument("-k", default="", help="only the mutations whose id contains this (or "
                    "one of these, comma-separated)")
    ap.add_argument("--baseline", action="store_true",
                    help="first run every selection on the unmutated copy")
    a = ap.parse_args(argv)
    keys = a.k.split(",")
    chosen = [m for m in MUTATIONS if any(k in m.id for k in keys)]
    if a.list:
        for m in chosen:
            print(f"{m.id}: {m.what}\n    {m.file}; tests: {' '.join(m.tests)}")
        return 0
    return run(chosen, a.baseline)


if __name__ == "__main__":
    sys.exit(main())
