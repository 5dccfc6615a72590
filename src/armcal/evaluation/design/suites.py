"""The planned scenarios of the ``design`` suites.

:func:`regenerate` (``python -m tools.design_suites`` from the checkout) writes
``scenarios/planned/*.toml`` (with their operator's sheets) -- the files
``scenarios/suites/design.toml`` and ``scenarios/suites/design-complete.toml`` compare:

* ``paper-plan{B}``: ``armcal plan paper --touches B --model rpy`` (the paper's one sphere);
* ``paper-plan{B}x4``: the same sphere moved to up to four placements (``--placements 4``);
* ``paper-random{B}x4``: four placements and B touches drawn at random from the same
  candidate set (``--strategy random``);
* ``complete-plan100`` / ``complete-random100``: 100 touches on the artifacts of ``complete``
  for rpy+ (designed and at random).

Variant names are ``FAMILY-BUDGET``; the suite report's budget section
(:mod:`armcal.evaluation.reports.budget`) draws held-out error and floor against the budget
per family.
"""

from __future__ import annotations

from pathlib import Path

from armcal.scenarios.schema import SCENARIO_DIR

PLANNED_DIR = SCENARIO_DIR / "planned"
BUDGETS = (40, 80, 160)


def jobs() -> list[tuple[str, dict]]:
    """(file name, `armcal plan` options) of every planned file."""
    out = []
    for b in BUDGETS:
        common = dict(scenario_path="paper", touches=b, model="rpy")
        out.append((f"paper-plan{b}.toml", common))
        out.append((f"paper-plan{b}x4.toml", dict(common, placements=4)))
        out.append((f"paper-random{b}x4.toml", dict(common, placements=4, strategy="random",
                                                      seed=1)))
    common = dict(scenario_path="complete", touches=100, model="rpy+")
    out.append(("complete-plan100.toml", common))
    out.append(("complete-random100.toml", dict(common, strategy="random", seed=1)))
    return out


def command_of(options: dict) -> str:
    """The `armcal plan` command line of a job's options."""
    o = dict(options)
    words = ["armcal plan", o.pop("scenario_path"), "--touches", str(o.pop("touches")),
             "--model", o.pop("model")]
    return " ".join(words + [f"--{k} {v}" for k, v in o.items()])


def regenerate(directory: Path = PLANNED_DIR) -> None:
    """Write every planned scenario (and its sheet) into ``directory``."""
    from .output import write_plan

    directory.mkdir(parents=True, exist_ok=True)
    for name, options in jobs():
        write_plan(out=directory / name, command=command_of(options), **options)
