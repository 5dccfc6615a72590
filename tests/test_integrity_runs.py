"""Suite runs that never lose a result (issue: integrity): one run per folder (lock naming
the holder's PID), resume repairs a torn tail in place, a failed append (disk full) keeps
every earlier line and resumes cleanly, nothing left behind blocks a retry, damaged
manifests and result records exit 2, suites are validated at load and expand in linear time,
workers die with their parent, and the local Dask cluster is private."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import OutputError
from armcal.cli import main
from armcal.evaluation.runs import runner
from armcal.evaluation.runs.folder import FolderLock
from armcal.evaluation.runs.results import ResultsFile, read_results
from armcal.evaluation.runs.runner import run_suite
from armcal.evaluation.runs.suite import case_scenario, load_suite, suite_from_dict

SUITES = Path(__file__).resolve().parents[1] / "scenarios" / "suites"

MINI_TOML = """\
name = "mini"
base = "rigid"
seeds = [1]
models = ["rpy"]
methods = ["lm"]

[[overrides.artifacts]]
name = "S1"
center_mm = [300.0, 0.0, 100.0]
pole = [-0.93, 0.0, 0.37]
cap_deg = 60.0
plan = "random"
n_points = 20

[[overrides.artifacts]]
name = "S2"
center_mm = [0.0, -380.0, 300.0]
pole = [0.0, 0.92, 0.39]
cap_deg = 60.0
plan = "random"
n_points = 20

[grid]
"encoder.read_noise_arcsec" = [0.2, 0.5, 1.0]

[calibrate]
max_iterations = 30

[score]
heldout = 10
iso = false
"""
MINI = tomllib.loads(MINI_TOML)


def _metrics(d: Path) -> dict:
    return {r["case_id"]: {k: v for k, v in r.items() if "seconds" not in k}
            for r in read_results(d / "results.jsonl")}


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    suite = suite_from_dict(MINI, "mini.toml")
    d = tmp_path_factory.mktemp("clean") / "run"
    run_suite(suite, d, progress=False)
    m = _metrics(d)
    assert len(m) == 3 and all(r["status"] == "ok" for r in m.values()), m
    return suite, d


def run(argv, capsys):
    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, cap.err


# ------------------------------------------------------------------------------ the lock
def test_a_second_run_into_a_locked_folder_is_refused_naming_the_pid(clean, tmp_path):
    suite, _ = clean
    d = tmp_path / "run"
    d.mkdir()
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, os, sys, time\n"
         f"fd = os.open({str(d / '.lock')!r}, os.O_RDWR | os.O_CREAT)\n"
         "fcntl.flock(fd, fcntl.LOCK_EX); os.write(fd, f'{os.getpid()}\\n'.encode())\n"
         "print('locked', flush=True); time.sleep(60)"], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(ArmcalError, match=f"in use by another armcal run \\(PID "
                                              f"{holder.pid}\\)"):
            run_suite(suite, d, resume=True, progress=False)
        with pytest.raises(ArmcalError, match="already exists; use --resume"):
            run_suite(suite, d, progress=False)
    finally:
        holder.kill()
        holder.wait()
    assert sorted(p.name for p in d.iterdir()) == [".lock"]  # nothing written meanwhile
    run_suite(suite, d, resume=True, progress=False)  # the lock died with its holder
    assert len(_metrics(d)) == 3


def test_lock_in_this_process_conflicts_too(tmp_path):
    lock = FolderLock(tmp_path)
    try:
        with pytest.raises(ArmcalError, match=f"PID {os.getpid()}"):
            FolderLock(tmp_path)
    finally:
        lock.release()
    FolderLock(tmp_path).release()


# ------------------------------------------------------------------------- results file
def test_torn_tail_is_truncated_in_place(clean, tmp_path):
    _, d = clean
    lines = (d / "results.jsonl").read_text().splitlines(keepends=True)
    p = tmp_path / "results.jsonl"
    p.write_text(lines[0] + lines[1][:50])
    inode = p.stat().st_ino
    f = ResultsFile(p)
    f.close()
    assert p.read_text() == lines[0] and p.stat().st_ino == inode
    assert [r["case_id"] for r in f.records] == [json.loads(lines[0])["case_id"]]


def test_failed_append_is_undone_and_later_appends_work(clean, tmp_path, monkeypatch):
    _, d = clean
    recs = read_results(d / "results.jsonl")
    p = tmp_path / "results.jsonl"
    f = ResultsFile(p)
    f.append(recs[0])
    real_write = os.write

    def half_then_full(fd, data):  # a short write, then the disk is full
        if fd == f.fd:
            real_write(fd, bytes(data[: len(data) // 2]))
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", half_then_full)
    with pytest.raises(OutputError, match="No space left on device.*1 result line"):
        f.append(recs[1])
    monkeypatch.setattr(os, "write", real_write)
    assert read_results(p) == [recs[0]] and p.read_text().endswith("\n")
    f.append(recs[1])
    f.close()
    assert read_results(p) == recs[:2]


def test_disk_full_mid_run_keeps_every_line_and_resume_completes(clean, tmp_path, capsys,
                                                                  monkeypatch):
    suite, d0 = clean
    d = tmp_path / "run"
    real = ResultsFile.append
    calls = []

    def fail_third(self, rec):
        calls.append(rec["case_id"])
        if len(calls) == 3:
            raise OutputError(f"{self.path}: cannot append a result (No space left on device)")
        real(self, rec)

    monkeypatch.setattr(ResultsFile, "append", fail_third)
    with pytest.raises(OutputError, match="cannot append a result"):
        run_suite(suite, d, progress=False)
    assert len(read_results(d / "results.jsonl")) == 2
    monkeypatch.setattr(ResultsFile, "append", real)
    s = run_suite(suite, d, resume=True, progress=False)
    assert (s["skipped"], s["ran"]) == (2, 1)
    assert _metrics(d) == _metrics(d0)


def test_writing_datasets_fails_then_the_retry_works(clean, tmp_path, monkeypatch):
    """A dataset that cannot be written (disk full in the worker) stops the run without
    recording failed cases; the folder, having produced nothing, is removed."""
    suite, d0 = clean

    def full(*a, **k):
        return {"key": a[0], "ok": False, "error": None,
                "fatal": "x.mcap: cannot write (No space left on device)", "seconds": 0.0}

    class InProcess:
        def __init__(self, *a):
            from concurrent.futures import ThreadPoolExecutor

            self.pool = ThreadPoolExecutor(1)

        def submit(self, fn, *args):
            return self.pool.submit(full if fn is runner.simulate_task else fn, *args)

        wait_first = staticmethod(runner.LocalExecutor.wait_first)

        def close(self, cancel=False):
            self.pool.shutdown(cancel_futures=cancel)

    monkeypatch.setattr(runner, "LocalExecutor", InProcess)
    d = tmp_path / "run"
    with pytest.raises(OutputError, match="No space left on device\\); the run stopped"):
        run_suite(suite, d, progress=False)
    assert not d.exists()  # nothing produced: nothing left that blocks the retry
    monkeypatch.undo()
    run_suite(suite, d, progress=False)
    assert _metrics(d) == _metrics(d0)


def test_failure_before_anything_leaves_no_folder(clean, tmp_path, monkeypatch, capsys):
    suite, _ = clean

    def broken(*a):
        raise ArmcalError("the executor cannot start")

    monkeypatch.setattr(runner, "LocalExecutor", broken)
    d = tmp_path / "sub" / "run"
    with pytest.raises(ArmcalError, match="cannot start"):
        run_suite(suite, d, progress=False)
    assert not d.exists()


# -------------------------------------------------------- damaged manifests and records
def test_resume_refuses_damaged_or_foreign_folders(clean, tmp_path, capsys):
    suite, d0 = clean
    toml = tmp_path / "mini.toml"
    toml.write_text(MINI_TOML)
    for name, content, needle in (
            ("suite.json", "{not json", "not valid JSON"),
            ("suite.json", '{"cases": 3}', "not a suite manifest"),
            ("suite.json", (d0 / "suite.json").read_text().replace('"max_iterations": 30',
                                                                    '"max_iterations": 31'),
             "different suite definition (calibrate differ)"),
            ("notes.txt", "mine", "not a suite folder")):
        d = tmp_path / f"r-{len(list(tmp_path.iterdir()))}"
        d.mkdir()
        (d / name).write_text(content)
        code, err = run(["suite", "run", toml, "--out", d, "--resume"], capsys)
        assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err
        assert sorted(p.name for p in d.iterdir()) == ([name] if name == "notes.txt" else
                                                        [".lock", name])


@pytest.mark.parametrize("mutate,needle", [
    (lambda ls: [ls[0], "{torn", ls[1]], "line 2: not valid JSON"),
    (lambda ls: [ls[0], ls[0]], "is already recorded on line 1"),
    (lambda ls: [ls[0].replace('"status": "ok"', '"status": "maybe"')], "status"),
    (lambda ls: [json.dumps({**json.loads(ls[0]), "heldout_rms_um": "x"})],
     "field heldout_rms_um"),
    (lambda ls: [json.dumps({**json.loads(ls[0]), "history": [[1]]})], "field history"),
    (lambda ls: [json.dumps({**json.loads(ls[0]), "axes": 5})], "field axes"),
    (lambda ls: ["[1, 2]"], "expected a JSON object"),
    (lambda ls: [json.dumps({**json.loads(ls[0]), "model": None})], "model"),
])
def test_report_refuses_malformed_records(clean, tmp_path, capsys, mutate, needle):
    _, d0 = clean
    d = tmp_path / "run"
    d.mkdir()
    lines = (d0 / "results.jsonl").read_text().splitlines()
    (d / "results.jsonl").write_text("\n".join(mutate(lines)) + "\n")
    code, err = run(["report", d], capsys)
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err


def test_report_refuses_a_damaged_suite_json(clean, tmp_path, capsys):
    import shutil

    _, d0 = clean
    d = tmp_path / "run"
    shutil.copytree(d0, d)
    (d / "suite.json").write_text("[" * 10_000)
    code, err = run(["report", d], capsys)
    assert code == 2 and "suite.json" in err and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------- suites at load time
@pytest.mark.parametrize("change,needle", [
    ({"seeds": [-1]}, "seeds: expected integers in [0, 2**63 - 1]"),
    ({"seeds": [1, 1]}, "seeds: 1 appears more than once"),
    ({"calibrate": {"max_iterations": "x"}}, "option max_iterations must be an integer"),
    ({"calibrate": {"loss": "bogus"}}, "option loss='bogus'; expected one of"),
    ({"calibrate": {"free": 5}}, "calibrate.free: expected parameter names"),
    ({"calibrate": {"free": "alpha_9"}}, "unknown parameter name 'alpha_9'"),
    ({"calibrate": {"free": "alpha_1", "fix": "dz_*"}}, "at most one of free and fix"),
    ({"calibrate": {"fit_radius": "yes"}}, "fit_radius: expected true or false"),
    ({"calibrate": {"loss_scale_um": 0}}, "loss_scale_um: expected a number > 0"),
    ({"calibrate": {"method_options": {"lm": {"popsize": 3}}}}, "unknown option(s) ['popsize']"),
    ({"calibrate": {"method_options": {"ga": {}}}}, "ga not in the suite's methods"),
    ({"methods": ["ga"], "calibrate": {"method_options": {"ga": {"pc": 2.0}}}},
     "option pc must be a number in [0.0, 1.0]"),
    ({"score": {"heldout": 10**9, "iso": False}}, "score.heldout: expected an integer in"),
    ({"score": {"heldout": 1e3, "iso": False}}, "score.heldout"),
    ({"score": {"heldout": 20, "iso": "no"}}, "score.iso: expected true or false"),
    ({"name": 5}, "name: expected a string"),
    ({"variants": {}}, "variants: expected at least one"),
    ({"models": ["rpy", "rpy"]}, "a model appears more than once"),
])
def test_suite_values_are_checked_at_load(change, needle):
    with pytest.raises(ArmcalError) as e:
        suite_from_dict({**MINI, **change}, "mini.toml")
    assert needle in str(e.value) and "mini.toml" in str(e.value)


def test_expansion_size_is_limited_before_expanding():
    big = {**MINI, "seeds": list(range(1000)), "models": ["rpy", "dh", "mdh", "poe", "rpy+"],
           "grid": {"encoder.read_noise_arcsec": [0.1 * k for k in range(200)]}}
    t = time.perf_counter()
    with pytest.raises(ArmcalError, match="expands to 1000000 cases, more than the limit of "
                                          "100000 .*--max-cases"):
        suite_from_dict(big, "big.toml")
    assert time.perf_counter() - t < 1.0
    with pytest.raises(ArmcalError, match="expands to 3 cases, more than the limit of 2 "):
        suite_from_dict(MINI, "mini.toml", max_cases=2)


def test_ten_thousand_cases_expand_fast_into_a_compact_manifest():
    from armcal.calib.io.jsonfile import dumps

    big = {**MINI, "seeds": list(range(100)), "models": ["rpy", "dh", "mdh", "poe", "rpy+"],
           "grid": {"encoder.read_noise_arcsec": [0.05 * k for k in range(20)]}}
    t = time.perf_counter()
    suite = suite_from_dict(big, "big.toml")
    text = dumps(suite.manifest())
    seconds = time.perf_counter() - t
    assert len(suite.cases) == 10_000
    assert len(text.encode()) < 5e6
    assert seconds < 5.0  # ~0.3 s idle (benchmarks: suite_expand_seconds); shared machine


@pytest.mark.parametrize("path", sorted(SUITES.glob("*.toml")), ids=lambda p: p.stem)
def test_compact_manifest_gives_back_every_case(path):
    suite = load_suite(path)
    m = json.loads(json.dumps(suite.manifest()))
    for entry, case in zip(m["cases"], suite.cases, strict=True):
        assert entry["case_id"] == case.case_id
        assert case_scenario(m, entry) == case.scenario
    assert m["calibrate"] == json.loads(json.dumps(suite.cases[0].calibrate))
