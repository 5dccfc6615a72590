"""armcal installs under one name and runs from any folder (docs/architecture.md).

A folder holding packages called ``models``, ``sim``, ``calib``, ``scenarios``,
``benchmarks`` or ``tools`` (a common sight) must not change anything: every import is
``armcal.…``, and forkserver / Dask workers, which put their working directory first on
``sys.path``, import the installed package. The shadow packages here raise on import, so
any stray import fails.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "scenarios" / "data" / "example_probes.csv"
SHADOWS = ("models", "sim", "calib", "scenarios", "benchmarks", "tools")
TINY_SUITE = """
name = "tiny"
base = "rigid"
seeds = [1]
models = ["rpy"]
methods = ["lm"]
[grid]
"encoder.read_noise_arcsec" = [0.2, 0.5]
[score]
heldout = 20
iso = false
"""


def _shadowed(folder: Path) -> Path:
    for name in SHADOWS:
        (folder / name).mkdir(parents=True)
        (folder / name / "__init__.py").write_text(
            f"raise ImportError('the shadow package {name!r} was imported')\n")
    return folder


def _armcal(args, cwd: Path, env=None) -> subprocess.CompletedProcess:
    env = {**os.environ, **(env or {}), "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "armcal", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=600)


def _results(path: Path) -> dict:
    out = {}
    for line in path.read_text().splitlines():
        r = json.loads(line)
        # timings vary; the provenance says where the code came from (a regular install
        # has no git commit: "unknown"), which differs between installs by design
        out[r["case_id"]] = {k: v for k, v in r.items()
                             if "seconds" not in k and k not in ("armcal_commit",)}
    return out


def _calibrate_and_suite(cwd: Path, out: Path, env=None, executor="local"):
    """Calibrate the bundled example and run a 2-case suite with 2 workers from ``cwd``."""
    suite = out / "tiny.toml"
    suite.parent.mkdir(parents=True, exist_ok=True)
    cwd.mkdir(parents=True, exist_ok=True)
    suite.write_text(TINY_SUITE)
    r = _armcal(["calibrate", EXAMPLE, "--model", "rpy", "--method", "lm",
                 "--sphere-radius-mm", 12.5, "--out", out / "cal.json", "--quiet"], cwd, env)
    assert r.returncode == 0, r.stderr
    r = _armcal(["suite", "run", suite, "--out", out / "run", "--workers", 2, "--executor",
                 executor], cwd, env)
    assert r.returncode == 0, r.stderr
    assert "failed: 0; not converged: 0;" in r.stderr  # every fit says why it stopped
    cal = json.loads((out / "cal.json").read_text())
    res = _results(out / "run" / "results.jsonl")
    assert all(r["status"] == "ok" for r in res.values()), res
    return cal["parameters"], res


def test_runs_from_a_folder_of_shadow_packages(tmp_path):
    plain = _calibrate_and_suite(tmp_path / "plain", tmp_path / "a")
    shadowed = _calibrate_and_suite(_shadowed(tmp_path / "shadowed"), tmp_path / "b")
    assert shadowed == plain


@pytest.mark.slow
def test_dask_workers_from_a_folder_of_shadow_packages(tmp_path):
    pytest.importorskip("dask.distributed")
    plain = _calibrate_and_suite(tmp_path / "plain", tmp_path / "a")
    shadowed = _calibrate_and_suite(_shadowed(tmp_path / "shadowed"), tmp_path / "b",
                                    executor="dask")
    assert shadowed == plain


@pytest.mark.slow
def test_wheel_holds_only_armcal(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                        str(tmp_path), str(REPO)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    (wheel,) = tmp_path.glob("armcal-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert {t for t in top if not t.endswith(".dist-info")} == {"armcal"}, top
    assert "armcal/calib/kinematics/chain.py" in names
    assert "armcal/scenarios/suites/smoke.toml" in names
    assert not any(n.startswith(("tests/", "benchmarks/", "tools/")) for n in names)


@pytest.mark.slow
def test_regular_install_from_the_repository_root(tmp_path):
    """A regular (non-editable) install, run from the repository root, where the source
    folders ``calib/``, ``models/``, ... sit next to the working directory."""
    site = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                        str(site), str(REPO)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    env = {"PYTHONPATH": str(site)}
    probe = _armcal(["--version"], REPO, env)
    assert probe.returncode == 0, probe.stderr
    where = subprocess.run([sys.executable, "-c", "import armcal.calib as c; print(c.__file__)"],
                           cwd=REPO, capture_output=True, text=True, env={**os.environ, **env})
    assert where.stdout.strip().startswith(str(site)), where.stdout
    regular = _calibrate_and_suite(REPO, tmp_path / "a", env)
    editable = _calibrate_and_suite(tmp_path, tmp_path / "b")
    assert regular == editable


@pytest.mark.slow
def test_readme_examples_run_after_a_regular_install(tmp_path):
    """`pip install .` (not editable), then `armcal examples --out DIR`: the README's first
    examples run from DIR as the README writes them."""
    from test_cli_help import readme_first_examples

    site = tmp_path / "site"
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                        str(site), str(REPO)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    env = {"PYTHONPATH": str(site)}
    d = tmp_path / "ex"
    done = _armcal(["examples", "--out", str(d)], tmp_path, env)
    assert done.returncode == 0, done.stderr
    for argv in readme_first_examples():
        run = _armcal(argv, d, env)
        assert run.returncode == 0, (argv, run.stderr)
    assert (d / "cal.json").exists() and (d / "tips.csv").exists()
