"""The package resolves one way for every tool, and its light entry points stay light
(docs/architecture.md): mypy finds ``armcal`` from the checkout; a Python started in the
parent folder of a clone named ``armcal`` imports one ``armcal``; the scenario schema and
``armcal --version`` load neither numba nor the calibrators."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: modules whose import means the heavy machinery came along
HEAVY = ("numba", "armcal.calib.solvers", "armcal.calib.kinematics.fastfk", "mujoco", "scipy")


def _python(code: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True,
                          text=True, env=env, timeout=300)


def test_mypy_strict_resolves_the_package():
    """``mypy --strict`` on a small module, run from the checkout as a developer would: the
    package is found through pyproject's ``mypy_path`` (no "cannot find" or duplicate-module
    error) and the module is clean."""
    if importlib.util.find_spec("mypy") is None:
        pytest.skip("mypy is not installed (pip install -e '.[test]' installs it)")
    r = subprocess.run([sys.executable, "-m", "mypy", "--strict", "--no-incremental",
                        "-p", "armcal.calib.errors"], cwd=REPO, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "Success: no issues found in 1 source file" in r.stdout


def test_mypy_reports_a_type_error_in_the_package(tmp_path):
    """The mypy test can fail: a wrongly typed call into the package is reported."""
    if importlib.util.find_spec("mypy") is None:
        pytest.skip("mypy is not installed (pip install -e '.[test]' installs it)")
    bad = tmp_path / "bad.py"
    bad.write_text("from armcal.calib.errors import finite_number\n"
                   "x: str = finite_number(1.0, 'here')\n")
    r = subprocess.run([sys.executable, "-m", "mypy", "--no-incremental", str(bad)], cwd=REPO,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 1 and "Incompatible types in assignment" in r.stdout, r.stdout


PROBE = """
import json, sys
import armcal, armcal.calib, armcal.calib.errors, armcal.evaluation, armcal.sim
print(json.dumps({"version": armcal.__version__, "path": list(armcal.__path__),
                  "files": {m: sys.modules[m].__file__ for m in
                            ("armcal", "armcal.calib", "armcal.calib.errors",
                             "armcal.evaluation", "armcal.sim")}}))
"""


def test_parent_folder_of_a_clone_named_armcal(tmp_path):
    """Python started in the folder that holds a clone named ``armcal`` imports one regular
    package (the installed one), with its version, and calib, sim and evaluation from that
    one place -- never a package assembled from the clone's folders and the installed ones."""
    clone = tmp_path / "armcal"
    shutil.copytree(REPO, clone, symlinks=True, ignore=shutil.ignore_patterns(
        ".venv", ".git", "docs", "__pycache__", "*.mcap", "*.egg-info", "build"))
    r = _python(PROBE, tmp_path)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    from importlib import metadata

    assert got["version"] == metadata.version("armcal") != "0+unknown"
    assert len(got["path"]) == 1, got["path"]  # a regular package, not a namespace
    root = Path(got["path"][0])  # its subpackages are found below it (links not followed)
    for module, file in got["files"].items():
        assert Path(file).is_relative_to(root), (module, file, root)
        assert not Path(file).resolve().is_relative_to(clone.resolve()), (module, file)
    r = subprocess.run([sys.executable, "-m", "armcal", "--version"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and got["version"] in r.stdout, r.stdout + r.stderr


def _loaded_after(code: str) -> set[str]:
    r = _python(f"{code}\nimport sys, json\nprint(json.dumps(sorted(sys.modules)))", REPO)
    assert r.returncode == 0, r.stderr
    return set(json.loads(r.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("code", [
    "import armcal.scenarios.schema",
    "import armcal.calib.errors",
    "from armcal.cli import main\ntry:\n    main(['--version'])\nexcept SystemExit:\n    pass",
])
def test_light_entry_points_load_no_heavy_module(code):
    loaded = _loaded_after(code)
    heavy = sorted(m for m in loaded if m.startswith(HEAVY))
    assert heavy == [], heavy


def test_the_population_methods_do_load_the_heavy_modules():
    """The check above can fail: looking up a population method brings numba (its kernels)."""
    loaded = _loaded_after("from armcal.calib.solvers.calibrators import METHODS\n"
                           "METHODS['ga+lm']")
    assert {"numba", "armcal.calib.solvers.gakernel", "armcal.calib.solvers.lm"} <= loaded


def test_an_lm_calibration_never_loads_numba(tmp_path):
    """``armcal calibrate`` of the README example with LM (the default ARMCAL_FK=auto) runs
    on the numpy twins of the FK kernels: numba, its cached kernels and the population
    methods stay unloaded (calib.kinematics.fk), which is most of the command's start-up."""
    out = tmp_path / "cal.json"
    loaded = _loaded_after(
        "import os\nos.environ.pop('ARMCAL_FK', None)\nfrom armcal.cli import main\n"
        f"main(['calibrate', 'scenarios/data/example_probes.csv', '--model', 'rpy', "
        f"'--sphere-radius-mm', '12.5', '--out', {str(out)!r}, '--quiet'])")
    assert out.is_file()
    assert {"armcal.calib.solvers.lm", "armcal.calib.kinematics.fk_numpy"} <= loaded
    heavy = sorted(m for m in loaded if m.startswith(("numba", "armcal.calib.kinematics.fastfk",
                                                      "armcal.calib.solvers.popkernel")))
    assert heavy == [], heavy


def _mutations():
    sys.path.insert(0, str(REPO))
    try:
        from tools.mutations import MUTATIONS
    finally:
        sys.path.remove(str(REPO))
    return MUTATIONS


def test_the_mutation_list_applies_to_this_tree():
    """Every mutation of ``make mutate`` still applies (its original text occurs exactly once
    in its module, the mutated text differs), names tests that exist, and is described in
    docs/testing.md -- so a change that moves the code fails here, in the fast suite, and not
    only in ``make mutate``."""
    import ast

    muts = _mutations()
    assert len(muts) >= 30 and len({m.id for m in muts}) == len(muts)
    doc = (REPO / "docs" / "testing.md").read_text()
    for m in muts:
        text = (REPO / "src" / "armcal" / m.file).read_text()
        assert text.count(m.original) == 1, (m.id, text.count(m.original))
        assert m.mutated != m.original and m.tests, m.id
        assert f"`{m.id}`" in doc, f"{m.id} is not described in docs/testing.md"
        for t in m.tests:
            path, _, name = t.partition("::")
            assert (REPO / path).is_file(), (m.id, t)
            if name:
                tree = ast.parse((REPO / path).read_text())
                names = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
                assert name in names, (m.id, t)


@pytest.mark.parametrize("tool", ["make_example", "docs_pictures", "design_suites",
                                  "design_check", "floor_study", "mutate"])
def test_every_tool_describes_itself_and_writes_nothing_for_help(tool, tmp_path):
    """The developer programs of tools/ run from the checkout; ``--help`` prints their usage
    and touches nothing."""
    before = sorted(p.name for p in REPO.iterdir())
    r = subprocess.run([sys.executable, "-m", f"tools.{tool}", "--help"], cwd=REPO,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and f"python -m tools.{tool}" in r.stdout, r.stderr
    assert sorted(p.name for p in REPO.iterdir()) == before
