"""Suites: expansion, validation, runner determinism across executors, resume, report."""

from __future__ import annotations

import json
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pytest

from armcal.calib.errors import ArmcalError
from armcal.cli import main
from armcal.evaluation.reports.report import write_report
from armcal.evaluation.runs.runner import read_results, run_suite
from armcal.evaluation.runs.suite import load_suite, suite_from_dict

SUITES = Path(__file__).resolve().parents[1] / "scenarios" / "suites"

TINY = {
    "name": "tiny",
    "base": "rigid",
    "seeds": [1, 2],
    "models": ["rpy"],
    "methods": ["lm"],
    "overrides": {"artifacts": [
        {"name": "S1", "center_mm": [300.0, 0.0, 100.0], "pole": [-0.93, 0.0, 0.37],
         "cap_deg": 60.0, "plan": "random", "n_points": 20},
        {"name": "S2", "center_mm": [0.0, -380.0, 300.0], "pole": [0.0, 0.92, 0.39],
         "cap_deg": 60.0, "plan": "random", "n_points": 20}]},
    "grid": {"encoder.read_noise_arcsec": [0.2, 1.0]},
    "score": {"heldout": 20, "iso": False},
}


def _metrics(d: Path) -> dict:
    return {r["case_id"]: {k: v for k, v in r.items() if "seconds" not in k}
            for r in read_results(d / "results.jsonl")}


def _applies(spec: str, arm: str) -> bool:
    """Whether a model spec exists for a built-in arm (docs/arms.md): the paper arm's bases
    include rpy+ and its terms no elastic one; an arm file's bases exclude rpy+."""
    base, _, terms = spec.partition(":")
    if arm == "paper_arm":
        return "elastic" not in terms
    return base != "rpy+"


def _variant_arm(path: Path, d: dict, name: str) -> str:
    v = d.get("variants", {}).get(name, {})
    if "arm" in v:
        return v["arm"]
    base = v.get("base", d["base"])
    p = path.parent / base if (path.parent / base).exists() else \
        SUITES.parent / f"{base}.toml"
    return tomllib.loads(p.read_text()).get("arm", "paper_arm")


@pytest.mark.parametrize("path", sorted(SUITES.glob("*.toml")), ids=lambda p: p.stem)
def test_builtin_suites_expand_with_stable_ids(path):
    a = load_suite(path)
    b = load_suite(path)
    assert [c.case_id for c in a.cases] == [c.case_id for c in b.cases]
    assert len({c.case_id for c in a.cases}) == len(a.cases) > 0
    d = tomllib.loads(path.read_text())
    per = len(d.get("seeds", [0])) * len(d.get("methods", ["lm"]))
    for vals in d.get("grid", {}).values():
        per *= len(vals)
    models = d.get("models", ["rpy"])
    n = sum(per * sum(_applies(m, _variant_arm(path, d, v)) for m in models)
            for v in (d.get("variants") or {"": {}}))
    assert len(a.cases) == n


@pytest.mark.parametrize("change,needle", [
    ({"colour": "red"}, "unknown key(s) colour"),
    ({"models": ["rpy", "hayati"]}, "unknown model 'hayati'"),
    ({"methods": ["simplex"]}, "unknown method 'simplex'"),
    ({"grid": {"encoder.read_noise_arcsec": [-1.0]}}, "encoder.read_noise_arcsec"),
    ({"grid": {"encoder.colour": [1]}}, "unknown key(s) colour"),
    ({"score": {"heldout": 3}}, "score.heldout"),
    ({"calibrate": {"iterations": 3}}, "calibrate: unknown key(s) iterations"),
])
def test_bad_suite_is_rejected_naming_the_key(change, needle):
    with pytest.raises(ArmcalError, match=None) as e:
        suite_from_dict({**TINY, **change}, "tiny.toml")
    assert needle in str(e.value) and "tiny.toml" in str(e.value)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    suite = suite_from_dict(TINY, "tiny.toml")
    base = tmp_path_factory.mktemp("suite")
    out = {}
    out["local1"] = base / "local1"
    run_suite(suite, out["local1"], workers=1, progress=False)
    out["local2"] = base / "local2"
    run_suite(suite, out["local2"], workers=2, progress=False)
    return suite, base, out


def test_metrics_identical_whatever_the_worker_count(runs):
    suite, _, out = runs
    a, b = _metrics(out["local1"]), _metrics(out["local2"])
    assert set(a) == {c.case_id for c in suite.cases}
    assert a == b
    for r in a.values():
        assert r["status"] == "ok", r
        assert r["heldout_rms_um"] < 15.0 and r["uncalibrated_rms_um"] > 100.0
        assert r["param_error_id"] < 0.05  # mrad / mm on the identifiable subspace


def test_dask_executor_gives_identical_metrics(runs):
    pytest.importorskip("dask.distributed")
    suite, base, out = runs
    run_suite(suite, base / "dask", workers=2, executor="dask", progress=False)
    assert _metrics(base / "dask") == _metrics(out["local1"])


def test_resume_after_a_killed_run(runs):
    suite, base, out = runs
    d = base / "killed"
    d.mkdir()
    lines = (out["local1"] / "results.jsonl").read_text().splitlines()
    # the manifest and checksums (written first), one finished case, then a torn line
    for name in ("suite.json", "checksums.jsonl"):
        (d / name).write_bytes((out["local1"] / name).read_bytes())
    (d / "results.jsonl").write_text(lines[0] + "\n" + lines[1][: len(lines[1]) // 2])
    s = run_suite(suite, d, workers=1, resume=True, progress=False)
    assert s["skipped"] == 1 and s["ran"] == len(suite.cases) - 1
    ids = [r["case_id"] for r in read_results(d / "results.jsonl")]
    assert sorted(ids) == sorted(c.case_id for c in suite.cases)  # nothing lost, no duplicate
    assert _metrics(d) == _metrics(out["local1"])


def test_existing_dir_without_resume_is_refused(runs, capsys):
    _, _, out = runs
    code = main(["suite", "run", str(SUITES / "smoke.toml"), "--out", str(out["local1"])])
    assert code == 2
    assert "already exists; use --resume" in capsys.readouterr().err


def test_failed_case_is_recorded_and_the_suite_goes_on(tmp_path):
    bad = dict(TINY, seeds=[1], grid={}, variants={
        "ok": {},
        "far": {"artifacts": [{"name": "S9", "center_mm": [2500.0, 0.0, 0.0]}]}})
    s = run_suite(suite_from_dict(bad, "bad.toml"), tmp_path / "r", progress=False)
    recs = {r["variant"]: r for r in read_results(tmp_path / "r" / "results.jsonl")}
    assert recs["ok"]["status"] == "ok"
    assert recs["far"]["status"] == "failed" and "S9" in recs["far"]["error"]
    assert s["failed_total"] == 1


def test_report_has_summary_table_and_plots(runs):
    _, _, out = runs
    path = write_report(out["local1"])
    text = path.read_text()
    assert "| variant | grid | model | method | n | converged | held-out RMS [µm]" in text
    assert "2 of 2 cases done" not in text  # 4 cases
    assert "4 of 4 cases done: 4 ok, 0 failed" in text
    for name in ("convergence.png", "vs_encoder_read_noise_arcsec.png"):
        assert (out["local1"] / name).stat().st_size > 1000
        assert f"({name})" in text
    manifest = json.loads((out["local1"] / "suite.json").read_text())
    assert len(manifest["cases"]) == 4


def test_the_summary_is_short_and_every_figure_is_still_reported(runs):
    """The summary answers at a glance (at most 11 columns: keys, n, converged, held-out,
    floor, their ratio, uncalibrated, weak directions); every other TABLE metric is in the
    last section's tables, and summary.csv holds every metric's mean and sd, equal to the
    per-configuration mean over the results."""
    import csv

    from armcal.evaluation.reports.report import TABLE

    _, _, out = runs
    text = write_report(out["local1"]).read_text()
    summary = text.split("## Summary", 1)[1].split("\n## ", 1)[0]
    header = next(line for line in summary.splitlines() if line.startswith("| variant"))
    assert header.count("|") - 1 <= 11, header
    assert "held-out max [µm]" not in header and "held-out max [µm]" in text  # moved
    assert "### ISO" not in text  # this suite has no ISO figures: no empty table
    assert text.index("## All figures per configuration") > text.index("## Summary")
    rows = list(csv.DictReader((out["local1"] / "summary.csv").open()))
    recs = [r for r in read_results(out["local1"] / "results.jsonl") if r["status"] == "ok"]
    assert sum(int(r["n"]) for r in rows) == len(recs)
    assert {f"{k}_mean" for k, _, _ in TABLE} <= set(rows[0])
    from armcal.evaluation.reports.tables import axes_label

    for row in rows:
        mine = [r["heldout_rms_um"] for r in recs if r["model"] == row["model"]
                and (r.get("variant") or "-") == row["variant"] and r["method"] == row["method"]
                and axes_label(r.get("axes", {})) == row["grid"]]
        assert float(row["heldout_rms_um_mean"]) == pytest.approx(np.mean(mine), rel=1e-9)


def test_a_run_leaves_the_callers_thread_settings_alone(tmp_path, monkeypatch):
    """The workers get one BLAS/OpenMP thread; the caller's environment is as it was."""
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    one = dict(TINY, seeds=[1], grid={})
    run_suite(suite_from_dict(one, "one.toml"), tmp_path / "r", progress=False)
    import os

    assert os.environ["OMP_NUM_THREADS"] == "3" and "OPENBLAS_NUM_THREADS" not in os.environ
    assert read_results(tmp_path / "r" / "results.jsonl")[0]["status"] == "ok"


def test_close_cancels_only_when_asked():
    import time

    from armcal.evaluation.runs.runner import LocalExecutor

    for cancel in (True, False):
        ex = LocalExecutor(1)
        first = ex.submit(time.sleep, 0.5)
        first.result()  # the worker is up
        # 8 tasks: one runs and the pool's call queue holds two more (max_workers + 1),
        # so at least five are still pending whatever the queue thread has done by now
        futures = [ex.submit(time.sleep, 0.3) for _ in range(8)]
        ex.close(cancel=cancel)
        cancelled = sum(f.cancelled() for f in futures)
        assert (cancelled >= 2) if cancel else (cancelled == 0 and all(f.done() for f in futures))


def test_resume_of_a_run_made_before_the_schema_gained_keys(runs, tmp_path):
    """suite.json holds each scenario's non-default fields only, so a key the schema gains
    later (at its default) leaves the manifest, its suite hash and the dataset keys as they
    were and --resume goes on; a value that does differ changes the hash and is refused."""
    import shutil

    from armcal.evaluation.runs.results import with_suite_hash

    suite, _, out = runs
    stored = json.loads((out["local1"] / "suite.json").read_text())
    assert "planner" not in stored["base_scenario"]  # a section at its defaults: not stored
    # the same suite with defaults spelled out (what an older file may hold) is the same suite
    spelled = dict(TINY, overrides={**TINY["overrides"], "planner": {"candidates": 24},
                                    "errors": {"distribution": "normal"}})
    same = suite_from_dict(spelled, "tiny.toml")
    assert with_suite_hash(same.manifest())["suite_hash"] == stored["suite_hash"]
    assert [c.dataset_key for c in same.cases] == [c.dataset_key for c in suite.cases]
    d = tmp_path / "older"
    shutil.copytree(out["local1"], d)
    lines = (d / "results.jsonl").read_text().splitlines()
    (d / "results.jsonl").write_text(lines[0] + "\n")
    s = run_suite(same, d, workers=1, resume=True, progress=False)
    assert s["skipped"] == 1 and s["ran"] == len(suite.cases) - 1
    assert _metrics(d) == _metrics(out["local1"])
    other = suite_from_dict(dict(TINY, overrides={**TINY["overrides"],
                                                  "encoder": {"read_noise_arcsec": 0.5}}),
                            "tiny.toml")
    with pytest.raises(ArmcalError, match="base_scenario"):
        run_suite(other, d, workers=1, resume=True, progress=False)


def test_cases_share_a_dataset_exactly_when_scenario_and_seed_do():
    """One dataset per (grid point, seed): the models and methods of a grid point and seed
    share it, any other case has its own."""
    suite = suite_from_dict(dict(TINY, models=["rpy", "dh"]), "tiny.toml")
    by_key = {}
    for c in suite.cases:
        by_key.setdefault(c.dataset_key, set()).add(
            (json.dumps(c.axes, sort_keys=True), c.seed))
    assert all(len(v) == 1 for v in by_key.values())
    assert len(by_key) == 2 * 2  # grid values x seeds


def test_every_case_keeps_its_calibration_file(runs, tmp_path, capsys):
    """DIR/calibrations/<case_id>.json for every case, vouched for by checksums.jsonl, the
    same whatever the worker count (but its timing); kept by a resumed run; what
    `certificate` and `predict` take."""
    import hashlib

    from armcal.calib.io.calibration import read_calibration
    from armcal.calib.io.joints import write_joints_csv
    from armcal.evaluation.runs.checksums import Checksums

    suite, base, out = runs
    d = out["local1"]
    entries = Checksums(d).entries
    for c in suite.cases:
        p = d / "calibrations" / f"{c.case_id}.json"
        data = p.read_bytes()
        assert entries[f"calibrations/{c.case_id}.json"]["sha256"] == \
            hashlib.sha256(data).hexdigest()
        cal = read_calibration(p)
        other = read_calibration(out["local2"] / "calibrations" / p.name)
        assert np.array_equal(cal.params, other.params)
        assert {"frame", "identifiability", "point_uncertainty_um"} <= set(cal.extra)
    # a resumed run of a finished folder runs nothing and keeps every file as it was
    copy = base / "resumed"
    shutil.copytree(d, copy)
    before = {p.name: p.read_bytes() for p in (copy / "calibrations").iterdir()}
    s = run_suite(suite, copy, workers=1, resume=True, progress=False)
    assert s["ran"] == 0
    assert {p.name: p.read_bytes() for p in (copy / "calibrations").iterdir()} == before
    one = d / "calibrations" / f"{suite.cases[0].case_id}.json"
    assert main(["certificate", str(one), "--out", str(tmp_path / "c.html"),
                 "--json", str(tmp_path / "c.json")]) == 0
    cert = json.loads((tmp_path / "c.json").read_text())
    assert cert["point_uncertainty_um"]["p95"] > 0 and cert["fit"]["converged"]
    joints = tmp_path / "j.csv"
    write_joints_csv(joints, np.array([[0.2, 0.1, 0.3, 0.5]]))
    assert main(["predict", "--calibration", str(one), str(joints), "--out",
                 str(tmp_path / "t.csv"), "--uncertainty"]) == 0
    assert "calibration frame" in capsys.readouterr().err
