"""Onboarding: every option of every `armcal` command says what it is (help text), and the
README's first examples run in the folder `armcal examples --out DIR` writes."""

from __future__ import annotations

import argparse
from pathlib import Path

from armcal.cli import main
from armcal.cli.main import parser

REPO = Path(__file__).resolve().parents[1]


def _walk(p: argparse.ArgumentParser, path: str):
    """(command path, action) of every action of ``p`` and its sub-commands."""
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sub in a.choices.items():
                yield from _walk(sub, f"{path} {name}")
        else:
            yield path, a


def test_every_option_and_argument_has_help_text():
    missing = [f"{path}: {'/'.join(a.option_strings) or a.dest}"
               for path, a in _walk(parser(), "armcal")
               if a.help is None or (a.help != argparse.SUPPRESS and not a.help.strip())]
    assert missing == [], f"{len(missing)} without help:\n" + "\n".join(missing)


def test_every_sub_command_has_help_text():
    missing = []
    stack = [("armcal", parser())]
    while stack:
        path, p = stack.pop()
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                helps = {c.dest: c.help for c in a._choices_actions}
                for name, sub in a.choices.items():
                    if not helps.get(name):
                        missing.append(f"{path} {name}")
                    stack.append((f"{path} {name}", sub))
    assert missing == []


def readme_first_examples() -> list[list[str]]:
    """The argument lists of the README's first examples (the block after 'Examples on the
    bundled dataset'), up to the first that needs more than the example files."""
    import shlex

    text = (REPO / "README.md").read_text()
    block = text.split("Examples on the bundled dataset", 1)[1].split("```sh", 1)[1]
    out = []
    for line in block.split("```", 1)[0].strip().splitlines():
        argv = shlex.split(line)
        if "&&" in argv or "scenarios/data/" not in line:
            break
        assert argv[0] == "armcal", line
        out.append(argv[1:])
    return out


def test_readme_first_examples_run_from_the_examples_folder(tmp_path, monkeypatch, capsys):
    """`armcal examples --out DIR` writes what the README's first examples read: they run
    from DIR exactly as the README writes them, and each prints a one-line summary."""
    d = tmp_path / "ex"
    assert main(["examples", "--out", str(d)]) == 0
    assert main(["examples", "--out", str(d)]) == 2  # writes over nothing
    examples = readme_first_examples()
    assert [a[0] for a in examples] == ["calibrate", "predict", "identify"]
    monkeypatch.chdir(d)
    for argv in examples:
        assert main(argv) == 0, argv
    assert (d / "cal.json").exists() and (d / "tips.csv").exists()
    err = capsys.readouterr().err
    said = [x for x in err.splitlines()
            if x.startswith("armcal predict: ") and "probe positions" in x]
    assert len(said) == 1 and "-> tips.csv" in said[0]


def test_an_unknown_builtin_name_lists_the_names(capsys, tmp_path):
    from armcal.scenarios import builtin_scenarios

    assert main(["suite", "run", "smok", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no built-in suite of that name" in err[0]
    from armcal.evaluation.runs.suite import SUITE_DIR

    names = sorted(p.stem for p in SUITE_DIR.glob("*.toml"))
    assert len(names) > 5 and err[0].endswith("suites are " + ", ".join(names))
    assert main(["simulate", "rigidd", "--out", str(tmp_path / "a.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ", ".join(builtin_scenarios()) in err[0]
    assert not (tmp_path / "r").exists() and not (tmp_path / "a.mcap").exists()


def test_report_prints_its_steps_on_a_terminal_and_one_line_at_the_end(tmp_path, capsys,
                                                                        monkeypatch):
    import sys

    from test_report_figures import suite_run_folder

    d = tmp_path / "smoke"
    suite_run_folder(d, "smoke")
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    assert main(["report", str(d)]) == 0
    err = capsys.readouterr().err.splitlines()
    steps = [x for x in err if x.startswith("armcal report: [")]
    assert len(steps) >= 4 and "reading the results" in steps[0]
    assert err[-1].startswith(f"armcal report: {d / 'report.md'} and {d / 'report.html'}")
    n_png = len(list(d.glob("*.png")))  # the pictures it wrote, counted after they landed
    assert n_png > 0 and f"({n_png} pictures)" in err[-1]
