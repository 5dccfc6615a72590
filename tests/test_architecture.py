"""The one direction of flow, checked on the source (docs/architecture.md).

Every import statement of every module of the package is read with ``ast`` — module level and
inside functions alike — and resolved to a project module. Two rules:

1. no *backward* edge between layers: each layer imports only the layers listed in ALLOWED;
2. no import cycle between modules, inside a layer or across layers.
"""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

#: layer -> the layers (module prefixes) it may import, besides itself
ALLOWED = {
    "armcal.calib": set(),
    "armcal.scenarios": {"armcal.calib.errors", "armcal.calib.io.inputs"},
    "armcal.models": {"armcal.calib"},
    "armcal.sim": {"armcal.calib", "armcal.models", "armcal.scenarios"},
    "armcal.evaluation": {"armcal.calib", "armcal.models", "armcal.scenarios", "armcal.sim"},
    "armcal.cli": {"armcal.calib", "armcal.models", "armcal.scenarios", "armcal.sim",
                   "armcal.evaluation", "armcal"},
    "armcal": {"armcal.cli"},
}


def package_dirs() -> dict[str, Path]:
    """Package name -> source folder, from pyproject's setuptools package-dir mapping."""
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    roots = {name: REPO / d for name, d in cfg["package-dir"].items()}
    out = {}
    for pkg in cfg["packages"]:
        parts = pkg.split(".")
        for k in range(len(parts), -1, -1):  # nearest mapped ancestor ("" = the root)
            base = ".".join(parts[:k])
            if base in roots:
                out[pkg] = roots[base].joinpath(*parts[k:])
                break
    return out


def project_modules() -> dict[str, Path]:
    """Every module of the package: dotted name -> file."""
    mods = {}
    for pkg, folder in package_dirs().items():
        for f in folder.glob("*.py"):
            mods[pkg if f.stem == "__init__" else f"{pkg}.{f.stem}"] = f
    return mods


def _resolve(name: str, mods: dict) -> str | None:
    """The project module an import name refers to (the longest existing prefix)."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        cand = ".".join(parts[:k])
        if cand in mods:
            return cand
    return None


def imports_of(module: str, path: Path, mods: dict) -> set[str]:
    """Project modules imported by ``module`` (relative imports resolved)."""
    is_pkg = path.stem == "__init__"
    here = module if is_pkg else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = here.split(".")[: len(here.split(".")) - (node.level - 1)]
                base = ".".join(anchor + ([base] if base else []))
            names = [f"{base}.{a.name}" for a in node.names] + [base]
            # "from pkg import mod" refers to pkg.mod when that is a module, else to pkg
            names = [n for n in names[:-1] if n in mods] or [base]
        for n in names:
            target = _resolve(n, mods)
            if target and target != module:
                out.add(target)
    return out


def import_graph() -> dict[str, set[str]]:
    mods = project_modules()
    return {m: imports_of(m, p, mods) for m, p in mods.items()}


#: the subpackages of armcal.calib, lowest first: a module imports only modules of its own
#: group or of groups before it (docs/architecture.md, "Inside calib")
CALIB_ORDER = ("errors", "units", "linalg", "kinematics", "terms", "spec", "io", "problem",
               "solvers", "analysis")


def calib_group(module: str) -> int | None:
    """Position of a calib module's subpackage in CALIB_ORDER (None: the facade, not calib)."""
    parts = module.split(".")
    if parts[:2] != ["armcal", "calib"] or len(parts) < 3:
        return None
    return CALIB_ORDER.index(parts[2])


def calib_backward_edges(graph) -> list[str]:
    return [f"{s} -> {d}" for s, ds in sorted(graph.items()) for d in sorted(ds)
            if calib_group(s) is not None and calib_group(d) is not None
            and calib_group(d) > calib_group(s)]


def layer_of(module: str) -> str:
    return max((lay for lay in ALLOWED if module == lay or module.startswith(lay + ".")),
               key=len)


def _allowed(src: str, dst: str) -> bool:
    a, b = layer_of(src), layer_of(dst)
    if a == b:
        return True
    return any(dst == p or dst.startswith(p + ".") for p in ALLOWED[a])


def backward_edges(graph) -> list[str]:
    return [f"{s} -> {d}" for s, ds in sorted(graph.items()) for d in sorted(ds)
            if not _allowed(s, d)]


def cycles(graph) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_every_package_folder_is_installed():
    """A folder with an __init__.py below a mapped package must be listed in pyproject's
    packages, or a regular install silently leaves it out."""
    dirs = package_dirs()
    listed = {folder.resolve() for folder in dirs.values()}
    for folder in list(dirs.values()):
        for init in folder.rglob("__init__.py"):
            if "__pycache__" not in init.parts:
                assert init.parent.resolve() in listed, f"{init.parent} is not in packages"


def test_every_layer_is_found():
    graph = import_graph()
    assert {layer_of(m) for m in graph} == set(ALLOWED)
    assert len(graph) > 40


def test_no_backward_import():
    assert backward_edges(import_graph()) == []


def test_calib_subpackages_import_downwards_only():
    graph = import_graph()
    assert {calib_group(m) for m in graph} - {None} == set(range(len(CALIB_ORDER)))
    assert calib_backward_edges(graph) == []


def test_a_backward_import_inside_calib_is_caught():
    graph = import_graph()
    src, dst = "armcal.calib.kinematics.models", "armcal.calib.solvers.lm"
    graph[src] = graph[src] | {dst}
    assert calib_backward_edges(graph) == [f"{src} -> {dst}"]


def test_no_import_cycle():
    assert cycles(import_graph()) == []


@pytest.mark.parametrize("src, dst", [
    ("armcal.calib.solvers.lm", "armcal.models.nominal"),       # calib must not know the simulator
    ("armcal.models.encoder", "armcal.sim.world"),
    ("armcal.sim.truth", "armcal.evaluation.scoring.case"),
    ("armcal.scenarios.schema", "armcal.calib.kinematics.models"),
])
def test_a_backward_import_is_caught(src, dst):
    graph = import_graph()
    graph[src] = graph[src] | {dst}
    assert backward_edges(graph) == [f"{src} -> {dst}"]


def test_a_cycle_is_caught():
    graph = import_graph()
    chain = "armcal.calib.kinematics.chain"
    graph[chain] = graph[chain] | {"armcal.calib.solvers.lm"}
    assert any(chain in c for c in cycles(graph))


def test_relative_imports_resolve():
    mods = project_modules()
    got = imports_of("armcal.calib.solvers.lm", mods["armcal.calib.solvers.lm"], mods)
    assert {"armcal.calib.problem.residuals", "armcal.calib.solvers.result",
            "armcal.calib.errors"} <= got


#: the subpackages of armcal.evaluation in levels, lowest first: running and scoring cases;
#: reports (they read what the runs wrote); the design study and the paper reproduction (they
#: run, score and report). A module imports only its own level or lower ones, so scoring
#: never depends on a report (docs/architecture.md, "Inside evaluation").
EVALUATION_LEVELS = ({"runs", "scoring"}, {"reports", "certificate"},
                     {"design", "paper", "paper_repro"})


def evaluation_level(module: str) -> int | None:
    parts = module.split(".")
    if parts[:2] != ["armcal", "evaluation"] or len(parts) < 3:
        return None
    return next(i for i, names in enumerate(EVALUATION_LEVELS) if parts[2] in names)


def evaluation_backward_edges(graph) -> list[str]:
    return [f"{s} -> {d}" for s, ds in sorted(graph.items()) for d in sorted(ds)
            if evaluation_level(s) is not None and evaluation_level(d) is not None
            and evaluation_level(d) > evaluation_level(s)]


def test_evaluation_subpackages_import_downwards_only():
    graph = import_graph()
    found = {evaluation_level(m) for m in graph} - {None}
    assert found == set(range(len(EVALUATION_LEVELS)))
    assert evaluation_backward_edges(graph) == []


def test_scoring_importing_a_report_is_caught():
    graph = import_graph()
    src, dst = "armcal.evaluation.scoring.case", "armcal.evaluation.reports.pictures"
    graph[src] = graph[src] | {dst}
    assert evaluation_backward_edges(graph) == [f"{src} -> {dst}"]


#: the modules that may print: the CLI, ``python -m armcal``, and the run's workers, whose
#: warnings are printed as one line (as the CLI prints them)
MAY_PRINT = ("armcal.cli", "armcal.__main__", "armcal.evaluation.runs.runner")


def _programs_and_prints(path: Path) -> tuple[bool, bool, bool]:
    """(imports argparse, has an ``if __name__ == "__main__"`` block, calls print)."""
    tree = ast.parse(path.read_text(), str(path))
    argparse_ = main = prints = False
    for node in ast.walk(tree):
        if isinstance(node, ast.Import | ast.ImportFrom):
            names = [a.name for a in node.names] + [getattr(node, "module", None) or ""]
            argparse_ |= "argparse" in names
        elif isinstance(node, ast.Compare) and isinstance(node.left, ast.Name):
            main |= node.left.id == "__name__" and any(
                isinstance(c, ast.Constant) and c.value == "__main__" for c in node.comparators)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            prints |= node.func.id == "print"
    return argparse_, main, prints


def test_only_the_cli_parses_arguments_and_prints():
    """No module outside the CLI is a program of its own (argparse, a __main__ block) or
    prints: developer programs live in tools/, run from the checkout."""
    bad = []
    for module, path in sorted(project_modules().items()):
        if module.startswith(MAY_PRINT):
            continue
        argparse_, main, prints = _programs_and_prints(path)
        bad += [f"{module}: {what}" for what, hit in
                (("imports argparse", argparse_), ("has a __main__ block", main),
                 ("calls print", prints)) if hit]
    assert bad == []


def test_a_program_in_the_package_is_caught(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("import argparse\nif __name__ == '__main__':\n    print(argparse)\n")
    assert _programs_and_prints(f) == (True, True, True)
    f.write_text("import sys\nsys.stderr.write('x')\n")
    assert _programs_and_prints(f) == (False, False, False)


def test_architecture_md_names_every_module():
    """docs/architecture.md's maps of calib, evaluation and sim name every module there."""
    doc = (REPO / "docs" / "architecture.md").read_text()
    missing = []
    for module, path in project_modules().items():
        parts = module.split(".")
        if path.stem == "__init__" or parts[1] not in ("calib", "evaluation", "sim"):
            continue
        if f"`{parts[-1]}`" not in doc and f"`{parts[-1]}.py`" not in doc:
            missing.append(module)
    assert missing == []
