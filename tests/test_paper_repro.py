"""reproduce-paper end to end: verdicts.json satisfies the contract and its own intervals,
the report says what the file says; pm_min and the rate instrumentation of the GA.

The fast tests run a reduced plan (synthetic data, 2 datasets x 3 GA seeds, short caps) in
this process; the real ``--quick`` run and the worker-count check are marked slow.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from test_paper_verdicts import consistent

from armcal.calib import get_model
from armcal.calib.errors import ArmcalError
from armcal.calib.problem.artifacts import ArtifactSet
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.calibrators import calibrate
from armcal.calib.solvers.options import GAOptions, options_for
from armcal.evaluation.paper import reproduce_paper, synthetic_paper_data
from armcal.evaluation.paper.instrument import adaptive_rates
from armcal.evaluation.paper.plan import Plan, claim_runs
from armcal.evaluation.paper.rules import VERDICTS, problems
from armcal.evaluation.paper_repro import reproduce_paper as old_path
from armcal.models import nominal_parameters

FAMILIES = ("nga_speedup@paper", "nga_accuracy_gain@paper", "lsq_stall",
            "lsq_worse_than_ga_rpy", "lsq_worse_than_nga_dh", "rpy_beats_dh_lm_sphere",
            "rpy_beats_dh_nga_workspace", "order_of_magnitude_ga_sphere",
            "order_of_magnitude_nga_workspace", "start_f_nga@paper", "nga_speedup@pm_min=0.05",
            "nga_speedup@box3", "start_f_ga@box3")


def small_plan() -> Plan:
    return Plan((1, 2), (1, 2, 3), claim_runs(), True, ga_cap=10, lm_cap=20, name="test")


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    r = reproduce_paper(out, plan=small_plan(), data_source=synthetic_paper_data,
                        workers=1, progress=False)
    return out, r


def check_outputs(out, n_datasets: int, seeds: int = 3) -> list[dict]:
    """The contract of verdicts.json, every verdict consistent with its interval, and the
    report's verdict prose generated from exactly these entries."""
    entries = json.loads((out / "verdicts.json").read_text())
    assert isinstance(entries, list) and entries
    for e in entries:
        assert problems(e) == [], (e["id"], problems(e))
        assert consistent(e), e["id"]
        assert e["verdict"] in VERDICTS
        o = e["ours"]  # n: the datasets of a mean, the runs of a share or a quantile
        assert o["n"] == (n_datasets if o["of"] == "datasets" else n_datasets * seeds)
        assert o["coverage"] >= 0.9, (e["id"], o)  # simulated at this n (stats.coverage)
    text = (out / "report.md").read_text()
    section = text[text.index("## Verdicts on the paper's claims"):
                   text.index("## Why the normalized GA is slower")]
    main = [e for e in entries if e["reading"] == "paper"]
    bullets = [ln for ln in section.splitlines() if ln.startswith("- **")]
    assert len(bullets) == len(main)
    for e, line in zip(main, bullets, strict=True):  # claim, rule and verdict of the entry
        assert line.startswith(f"- **{e['claim']}**")
        assert f"{e['rule'][1:]}: **{e['verdict']}**." in line
    # every verdict word printed in bold in the section belongs to an entry, in order
    said = re.findall(r"\*\*(confirmed|not reproduced|refuted|inconclusive)\*\*", section)
    assert said == [e["verdict"] for e in main] * 2  # the table, then the sentences
    for e in entries:  # every interval printed with its n and its simulated coverage
        o = e["ours"]
        assert f"n = {o['n']} {o['of']}, {o['interval']}, coverage " \
               f"{100 * o['coverage']:.0f} %" in text, e["id"]
    assert "Refuted:" not in text and "Confirmed." not in text  # no fixed verdict text
    return entries


def test_reduced_plan_writes_verdicts_satisfying_the_contract(small_run):
    out, r = small_run
    entries = check_outputs(out, n_datasets=2)
    ids = {e["id"] for e in entries}
    assert set(FAMILIES) <= ids
    assert r["verdicts"] == entries
    assert (out / "convergence.png").read_bytes()[:4] == b"\x89PNG"
    data = json.loads((out / "results.json").read_text())
    assert data["plan"]["datasets"] == [1, 2] and data["plan"]["ga_seeds"] == [1, 2, 3]
    runs = [x for x in data["runs"] if x["key"] == "rpy/nga"]
    assert len(runs) == 6 and all(x["status"] == "max_iterations" for x in runs)
    assert all(x["generations_to_target"] is None and x["cap"] == 10 for x in runs)


def test_report_states_the_setup_and_how_fits_stopped(small_run):
    out, _ = small_run
    text = (out / "report.md").read_text()
    assert "## Which reading of the paper was tested" in text and "pm_min = 0" in text
    assert "**Start error.**" in text and "**The stop against the floor.**" in text
    # DH's LM hits the (short) cap here: said so, with its f
    line = next(ln for ln in text.splitlines() if ln.startswith("- DH, least squares"))
    assert "stopped at the 20-iteration cap in 2 of 2 runs; f = " in line
    assert "| beta_3 |" in text and "no (" in text  # unidentifiable parameters are marked
    assert "elite (F = Fmax" in text and "| 0.05 |" in text


def test_old_import_path_is_kept():
    assert old_path is reproduce_paper


# ------------------------------------------------------------------- pm_min, instrumentation
@pytest.fixture(scope="module")
def problem():
    d = synthetic_paper_data(3)
    art = ArtifactSet.uniform_spheres(d.fit.label_names(), d.radius * 1e3)
    return Problem(get_model("rpy"), d.fit, art, nominal_parameters("rpy"))


def test_pm_min_is_a_checked_option_defaulting_to_the_papers_formula():
    assert GAOptions().pm_min == 0.0
    assert options_for("nga", pm_min=0.05).pm_min == 0.05
    for bad in (-0.01, 1.5, "0.1"):
        with pytest.raises(ArmcalError, match="pm_min"):
            options_for("nga", pm_min=bad)


def test_pm_min_floors_the_normalized_gas_mutation_rate(problem):
    base = calibrate(problem, "nga", seed=4, max_generations=15)
    assert base.extra["options"]["pm_min"] == 0.0
    pms = [e["pm_mean"] for e in base.history[1:]]
    assert min(pms) < 0.5  # the formula gives some slots less than k4
    floored = calibrate(problem, "nga", seed=4, max_generations=15, pm_min=0.5)
    assert all(e["pm_mean"] >= 0.5 - 1e-12 for e in floored.history[1:])
    full = calibrate(problem, "nga", seed=4, max_generations=15, pm_min=1.0)
    assert all(e["pm_mean"] == 1.0 for e in full.history[1:])
    assert floored.rms_um != base.rms_um


def test_instrumentation_measures_without_changing_the_run(problem):
    plain = calibrate(problem, "nga", seed=5, max_generations=30)  # the compiled generation
    with adaptive_rates() as rec:  # records what the Python generation computes
        seen = calibrate(problem, "nga", seed=5, max_generations=30, engine="python")
    def timeless(h):  # the compiled generation counts only the evaluations it makes
        return [{k: v for k, v in e.items() if k not in ("seconds", "evaluations")} for e in h]

    assert seen.rms_um == plain.rms_um and timeless(seen.history) == timeless(plain.history)
    s = rec.summary()
    elite_slots = s["count"]["pm"]["elite"]
    assert elite_slots > 0 and s["sum"]["pm"]["elite"] == 0.0  # the formula: Pm(Fmax) = 0
    assert s["sum"]["pc"]["elite"] == 0.0
    below = s["sum"]["pm"]["below"] / s["count"]["pm"]["below"]
    assert below == pytest.approx(0.5)  # k4
    slots = sum(s["count"]["pm"].values())
    assert slots == 40 * 29  # n slots in each of generations 2..30


# --------------------------------------------------------------------------------- slow
@pytest.mark.slow
def test_results_do_not_depend_on_the_number_of_workers(tmp_path):
    plan = Plan((1, 2), (1, 2), claim_runs(), True, ga_cap=20, lm_cap=20, name="test")
    got = []
    for w in (1, 2):
        reproduce_paper(tmp_path / str(w), plan=plan, data_source=synthetic_paper_data,
                        workers=w, progress=False)
        got.append(json.loads((tmp_path / str(w) / "verdicts.json").read_text()))
    assert got[0] == got[1]


@pytest.mark.slow
def test_quick_run_from_the_cli(tmp_path):
    """The real ``armcal reproduce-paper --quick`` (MuJoCo data, about a minute)."""
    from armcal.cli.main import main

    assert main(["reproduce-paper", "--quick", "--out", str(tmp_path)]) == 0
    entries = check_outputs(tmp_path, n_datasets=4)
    assert all(e["seeds_per_dataset"] >= 3 for e in entries)
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["seconds"] > 0 and "Duration:" in (tmp_path / "report.md").read_text()
    lm = [x for x in data["runs"] if x["key"] == "rpy/lm"]
    assert all(x["status"] == "converged" for x in lm)
    assert np.mean([x["rms_um"] for x in lm]) < 10.0  # the floor is far below the stop


# ------------------------------------------------------------- conclusions follow the numbers
def _v(verdict, lo=1.0, hi=2.0, paper=1.5):
    return {"verdict": verdict, "paper": paper,
            "ours": {"value": 1.5, "ci95": [lo, hi], "n": 4}}


def test_a_conclusion_is_drawn_only_when_the_verdicts_say_so():
    from armcal.evaluation.paper.report import cause_lines, nga_against_ga, start_sentences

    setup = {"nominal_f_um": {"value": 230.0, "ci95": [200.0, 260.0], "n": 4}}
    vs = {"start_f_ga@paper": _v("not reproduced"), "start_f_nga@paper": _v("not reproduced"),
          "start_f_ga@box3": _v("confirmed"), "start_f_nga@box3": _v("confirmed")}
    assert "was of about that scale" in start_sentences(vs, setup)[0]
    # one estimate judged against two paper values: the split is said, no conclusion drawn
    vs["start_f_nga@box3"] = _v("not reproduced", paper=2.5)
    text = start_sentences(vs, setup)[0]
    assert "about that scale" not in text and "contains 1.5 and excludes 2.5" in text
    assert "no conclusion is drawn" in text
    vs["start_f_ga@box3"] = _v("not reproduced")
    assert "does not reproduce the paper's start either" in start_sentences(vs, setup)[0]
    vs["start_f_ga@paper"] = _v("confirmed")
    text = start_sentences(vs, setup)[0]
    assert "about that scale" not in text and "either" not in text

    assert nga_against_ga({"nga_speedup@paper": _v("", 0.3, 0.9)}) == "slower than"
    assert nga_against_ga({"nga_speedup@paper": _v("", 0.3, None)}) == "no faster than"
    assert nga_against_ga({"nga_speedup@paper": _v("", 1.2, 3.0)}) == "faster than"
    zero = {"value": 0.0, "ci95": [0.0, 0.0], "n": 4}
    rates = {"pm": {"elite": zero}, "pc": {"elite": zero}}
    helps = {"0.05": {"speedup": {"value": 2.0, "ci95": [1.1, None], "n": 4},
                      "hit_rate_gain": {"value": 0.2, "ci95": [0.0, 0.4], "n": 4}}}
    none = {"0.05": {"speedup": {"value": 2.0, "ci95": [0.0, None], "n": 4},
                     "hit_rate_gain": {"value": 0.2, "ci95": [-0.1, 0.4], "n": 4}}}
    slow = {"nga_speedup@paper": _v("", 0.3, 0.9)}
    assert "This is why the normalized GA is slower than" in cause_lines(
        {"rates": rates, "pm_min_effect": helps}, slow)[0]
    assert "do not together establish" in cause_lines(
        {"rates": rates, "pm_min_effect": none}, slow)[0]
    assert "do not together establish" in cause_lines(
        {"rates": None, "pm_min_effect": helps}, slow)[0]
