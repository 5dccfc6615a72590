"""Suite runs that never lose a result (issue: integrity): one run per folder (lock naming
the holder's PID), resume repairs a torn tail in place, a failed append (disk full) keeps
every earlier line and resumes cleanly, nothing left behind blocks a retry, damaged
manifests and result records exit 2, suites are validated at load and expand in linear time,
workers die with their parent, and the local Dask cluster is private."""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import OutputError
from armcal.calib.io.jsonfile import dumps
from armcal.cli import main
from armcal.evaluation.runs import runner
from armcal.evaluation.runs.folder import FolderLock
from armcal.evaluation.runs.results import ResultsFile, read_results, with_suite_hash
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
    manifest = json.loads((d0 / "suite.json").read_text())
    edited = {**manifest, "calibrate": {**manifest["calibrate"], "max_iterations": 31}}
    for name, content, needle in (
            ("suite.json", "{not json", "not valid JSON"),
            ("suite.json", '{"cases": 3}', "not a suite manifest"),
            ("suite.json", dumps(with_suite_hash(edited)),
             "different suite definition (calibrate differ)"),
            ("suite.json", dumps({**edited, "suite_hash": manifest["suite_hash"]}),
             "does not match its suite_hash"),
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


# ------------------------------------------------- issue 20: never write through a link
def _copy(d0: Path, d: Path) -> Path:
    import shutil

    shutil.copytree(d0, d, symlinks=True)
    return d


def _drop_last_line(d: Path) -> dict:
    p = d / "results.jsonl"
    lines = p.read_text().splitlines(keepends=True)
    p.write_text("".join(lines[:-1]))
    return json.loads(lines[-1])


def _resume(d: Path, tmp_path: Path, *extra) -> list:
    toml = tmp_path / "mini.toml"
    toml.write_text(MINI_TOML)
    return ["suite", "run", toml, "--out", d, "--resume", *extra]


def _one_line(code, err, *needles):
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and err.startswith("armcal: error: "), err
    for n in needles:
        assert n in err, err


@pytest.mark.parametrize("name", [".lock", "results.jsonl", "checksums.jsonl", "suite.json",
                                  "datasets", "heldout"])
def test_a_link_in_the_run_folder_is_refused_never_followed(clean, tmp_path, capsys, name):
    """A symbolic link armcal did not make (lock, results, a subfolder, ...) pointing at a
    user's file or folder: resume refuses it in one line; the target is unchanged."""
    _, d0 = clean
    d = _copy(d0, tmp_path / "run")
    _drop_last_line(d)
    target = tmp_path / f"user-{name.strip('.')}"
    if (d / name).is_dir():
        (d / name).rename(target)
    else:
        target.write_bytes((d / name).read_bytes() if (d / name).exists() else b"mine\n")
        (d / name).unlink()
    (d / name).symlink_to(target)
    before = sorted(target.iterdir()) if target.is_dir() else target.read_bytes()
    code, err = run(_resume(d, tmp_path), capsys)
    _one_line(code, err, f"{d / name}: is a symbolic link")
    assert (sorted(target.iterdir()) if target.is_dir() else target.read_bytes()) == before


def test_a_hard_linked_results_file_is_refused(clean, tmp_path, capsys):
    _, d0 = clean
    d = _copy(d0, tmp_path / "run")
    _drop_last_line(d)
    os.link(d / "results.jsonl", tmp_path / "mine.jsonl")
    before = (tmp_path / "mine.jsonl").read_bytes()
    code, err = run(_resume(d, tmp_path), capsys)
    _one_line(code, err, "results.jsonl: has 2 hard links")
    assert (tmp_path / "mine.jsonl").read_bytes() == before


@pytest.mark.parametrize("content", [b"my notes, no newline", b"x", b'{"case"',
                                     b"\xef\xbb\xbf12"])
def test_a_tail_armcal_did_not_write_is_refused_never_cut(clean, tmp_path, capsys, content):
    """Only a torn line that begins like armcal's own ({"case_id": ...) is cut; any other
    last line without a newline is someone else's: refused, the file unchanged."""
    _, d0 = clean
    d = _copy(d0, tmp_path / "run")
    (d / "results.jsonl").write_bytes(content)
    code, err = run(_resume(d, tmp_path), capsys)
    _one_line(code, err, "results.jsonl: line 1: not a line armcal wrote")
    assert (d / "results.jsonl").read_bytes() == content


def test_a_fifo_in_the_run_folder_is_refused_at_once(clean, tmp_path, capsys):
    _, d0 = clean
    d = _copy(d0, tmp_path / "run")
    os.mkfifo(d / "heldout" / "extra.csv")
    t = time.perf_counter()
    code, err = run(_resume(d, tmp_path), capsys)
    _one_line(code, err, "extra.csv: is a FIFO")
    assert time.perf_counter() - t < 30


# ------------------------------------------ issue 20: never adopt another run's results
def _other_line(d0: Path, tmp_path: Path) -> str:
    """A line of another suite for one of the clean run's case ids: same case, same
    dataset, other calibrate options (its suite_hash differs)."""
    other = {**MINI, "calibrate": {"max_iterations": 31}}
    suite = suite_from_dict(other, "other.toml")
    d = tmp_path / "other"
    run_suite(suite, d, progress=False)
    return (d / "results.jsonl").read_text().splitlines()[-1]


@pytest.mark.parametrize("damage,needle", [
    ("case-not-in-suite", "is not a case of the suite in suite.json"),
    ("other-suite-same-id", "suite_hash"),
    ("other-dataset-key", "dataset_key '0000000000000000' is not suite.json's"),
    ("nan", "NaN is not a finite number"),
    ("infinity", "Infinity is not a finite number"),
    ("overflow", "1e999 is not a finite number"),
])
@pytest.mark.parametrize("verb", ["resume", "report"])
def test_results_of_another_run_are_refused_by_resume_and_report(clean, tmp_path, capsys,
                                                                 damage, needle, verb):
    _, d0 = clean
    d = _copy(d0, tmp_path / "run")
    mine = _drop_last_line(d)
    line = json.dumps(mine)
    if damage == "case-not-in-suite":
        line = json.dumps({**mine, "case_id": "rpy-lm-s9-0123456789"})
    elif damage == "other-suite-same-id":
        line = _other_line(d0, tmp_path)
        assert json.loads(line)["case_id"] == mine["case_id"]
    elif damage == "other-dataset-key":
        line = json.dumps({**mine, "dataset_key": "0000000000000000"})
    else:
        value = {"nan": "NaN", "infinity": "Infinity", "overflow": "1e999"}[damage]
        line = line.replace(f'"heldout_rms_um": {mine["heldout_rms_um"]}',
                            f'"heldout_rms_um": {value}')
    with open(d / "results.jsonl", "a") as f:
        f.write(line + "\n")
    before = (d / "results.jsonl").read_bytes()
    argv = _resume(d, tmp_path) if verb == "resume" else ["report", d]
    code, err = run(argv, capsys)
    _one_line(code, err, "results.jsonl: line 3", needle)
    assert (d / "results.jsonl").read_bytes() == before and not (d / "report.md").exists()


def test_a_folder_without_its_suite_json_is_refused(clean, tmp_path, capsys):
    """The issue's case: suite.json deleted, then --resume of another suite would adopt the
    first suite's results; report would tabulate them."""
    _, d0 = clean
    d = _copy(d0, tmp_path / "run")
    (d / "suite.json").unlink()
    other = tmp_path / "other.toml"
    other.write_text(MINI_TOML.replace("max_iterations = 30", "max_iterations = 31"))
    code, err = run(["suite", "run", other, "--out", d, "--resume"], capsys)
    _one_line(code, err, "holds results.jsonl, checksums.jsonl, datasets/ but no suite.json")
    code, err = run(["report", d], capsys)
    _one_line(code, err, "no suite.json")
    assert sorted(p.name for p in d.iterdir()) == sorted(
        p.name for p in d0.iterdir() if p.name != "suite.json")


def test_a_folder_without_its_checksums_is_refused(clean, tmp_path, capsys):
    _, d0 = clean
    d = _copy(d0, tmp_path / "run")
    (d / "checksums.jsonl").unlink()
    for argv in (_resume(d, tmp_path), ["report", d]):
        code, err = run(argv, capsys)
        _one_line(code, err, "checksums.jsonl")
    assert not (d / "checksums.jsonl").exists() and not (d / "report.md").exists()


def test_a_suite_json_of_an_older_armcal_is_not_resumed_but_reported(clean, tmp_path,
                                                                     capsys):
    _, d0 = clean
    d = _copy(d0, tmp_path / "run")
    m = json.loads((d / "suite.json").read_text())
    old = {k: v for k, v in m.items() if k != "suite_hash"}
    (d / "suite.json").write_text(dumps({**old, "format": 2}))
    code, err = run(_resume(d, tmp_path), capsys)
    _one_line(code, err, "format 2, written by an older armcal")
    code, err = run(["report", d], capsys)
    assert code == 0 and err.startswith("armcal: warning: ") and "unchecked" in err
    assert "3 of 3 cases done" in (d / "report.md").read_text()


# ------------------------------------------------------ issue 20: every sidecar checked
@pytest.fixture(scope="module")
def clean_iso(tmp_path_factory):
    """One case with ISO tests: a dataset with every sidecar (held-out set, ISO touches,
    artifacts and layout)."""
    d = tmp_path_factory.mktemp("iso") / "run"
    one = {**MINI, "grid": {"encoder.read_noise_arcsec": [0.5]},
           "score": {"heldout": 10, "iso": True}}
    run_suite(suite_from_dict(one, "iso.toml"), d, progress=False)
    return one, d


def _edit_csv_cell(p: Path) -> None:  # +0.5 mm on the first true tip's x
    lines = p.read_text().splitlines()
    cells = lines[1].split(",")
    cells[4] = repr(float(cells[4]) + 0.5)
    p.write_text("\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n")


def _edit_layout(p: Path) -> None:  # clearance 999 mm
    p.write_text(dumps({**json.loads(p.read_text()), "closest_touch_to_calibration_mm": 999}))


@pytest.mark.parametrize("suffix,edit,needle", [
    (".heldout.csv", _edit_csv_cell, "does not match the checksum"),
    (".iso-layout.json", _edit_layout, "does not match the checksum"),
    (".iso.csv", lambda p: p.write_text(p.read_text()[:-40]), "does not match the checksum"),
    (".iso-errors.json", lambda p: p.write_text('["S1 (planted)"]\n'), "not recorded in"),
    (".mcap", lambda p: p.unlink(), "missing"),
])
def test_an_edited_dataset_sidecar_is_refused_naming_it(clean_iso, tmp_path, capsys, suffix,
                                                        edit, needle):
    one, d0 = clean_iso
    d = _copy(d0, tmp_path / "run")
    rec = _drop_last_line(d)  # the case runs again on its dataset
    f = d / "datasets" / f"{rec['dataset_key']}{suffix}"
    edit(f)
    toml = tmp_path / "iso.toml"
    toml.write_text(MINI_TOML.replace('[0.2, 0.5, 1.0]', '[0.5]').replace("iso = false",
                                                                          "iso = true"))
    code, err = run(["suite", "run", toml, "--out", d, "--resume"], capsys)
    if suffix == ".mcap":  # a dataset whose MCAP is gone is made again, whole
        assert code == 0, err
        assert _metrics(d) == _metrics(d0)
        return
    _one_line(code, err, f"{f}: {needle}", "the run stopped")
    assert (d / "results.jsonl").read_text() == ""


def test_report_refuses_an_edited_held_out_file(clean, tmp_path, capsys):
    _, d0 = clean
    d = _copy(d0, tmp_path / "run")
    f = sorted((d / "heldout").iterdir())[0]
    _edit_csv_cell(f)
    code, err = run(["report", d], capsys)
    _one_line(code, err, f"{f}: does not match the checksum")
    assert not (d / "report.md").exists()


def test_resume_removes_stale_temporaries_in_every_subfolder(clean, tmp_path):
    suite, d0 = clean
    d = _copy(d0, tmp_path / "run")
    _drop_last_line(d)
    stale = [d / ".x.tmp", d / "datasets" / ".k.mcap.1.tmp", d / "heldout" / ".c.csv.2.tmp"]
    for p in stale:
        p.write_text("half")
    run_suite(suite, d, resume=True, progress=False)
    assert not any(p.exists() for p in stale)
    assert _metrics(d) == _metrics(d0)


# ------------------------------------------------------ issue 20: failed cases, exit 3
def test_failed_cases_exit_3_and_are_retried_only_when_asked(clean, tmp_path, capsys):
    """A failed case stays failed on --resume (exit 3 names the cure); --resume
    --retry-failed runs it again (here the cause is gone: it succeeds)."""
    _, d0 = clean
    d = _copy(d0, tmp_path / "run")
    p = d / "results.jsonl"
    lines = p.read_text().splitlines()
    rec = json.loads(lines[1])
    failed = {k: rec[k] for k in ("case_id", "dataset_key", "seed", "model", "method",
                                  "variant", "axes")}
    lines[1] = json.dumps({**failed, "status": "failed", "error": "the cause, since gone",
                           "suite_hash": rec["suite_hash"]})
    p.write_text("\n".join(lines) + "\n")
    code, err = run(_resume(d, tmp_path), capsys)
    assert code == 3 and "1 case(s) failed (exit status 3)" in err and \
        "--resume --retry-failed" in err, err
    code, err = run(_resume(d, tmp_path, "--retry-failed"), capsys)
    assert code == 0, err
    assert _metrics(d) == _metrics(d0) and len(p.read_text().splitlines()) == 3
    code, err = run(["suite", "run", tmp_path / "mini.toml", "--out", tmp_path / "new",
                     "--retry-failed"], capsys)
    _one_line(code, err, "--retry-failed: needs --resume")


# ---------------------------------------------------- issue 20: disk full, named, resumable
def test_disk_full_at_the_lock_names_it_and_leaves_nothing(clean, tmp_path, monkeypatch,
                                                           capsys):
    """The issue's case: a full disk when the lock file gets its PID -- the message names
    the lock file, the fresh folder is removed, the retry works."""
    suite, d0 = clean
    d = tmp_path / "run"
    real = os.pwrite

    def full(fd, data, offset):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "pwrite", full)
    toml = tmp_path / "mini.toml"
    toml.write_text(MINI_TOML)
    code, err = run(["suite", "run", toml, "--out", d], capsys)
    _one_line(code, err, f"{d / '.lock'}: cannot write the run's lock file (No space left")
    assert not d.exists()
    monkeypatch.setattr(os, "pwrite", real)
    code, err = run(["suite", "run", toml, "--out", d], capsys)
    assert code == 0, err and _metrics(d) == _metrics(d0)
    code, err = run(["suite", "run", toml, "--out", d], capsys)
    _one_line(code, err, "already exists; use --resume")


# ------------------------------------------------------------------------- provenance
def test_provenance_is_recorded_outside_the_suite_hash(clean):
    """suite.json and every result line name the armcal version and commit; the suite hash
    is the suite's alone (the same as without provenance)."""
    from armcal.evaluation.runs import provenance
    from armcal.evaluation.runs.results import read_manifest, with_suite_hash

    suite, d = clean
    m = read_manifest(d)
    now = provenance.current()
    assert m[provenance.KEY] == now and now["version"] and now["commit"]
    assert m["suite_hash"] == with_suite_hash(suite.manifest())["suite_hash"]
    for r in read_results(d / "results.jsonl"):
        assert (r["armcal_version"], r["armcal_commit"]) == (now["version"], now["commit"])


def test_resuming_results_of_another_armcal_says_so_in_one_line(clean, tmp_path, capsys):
    """A resume over lines and a suite.json written by another version keeps them (same
    suite hash) and says which armcal made them, on one line; the report names both."""
    from armcal.evaluation.reports.report import write_report
    from armcal.evaluation.runs import provenance

    suite, d0 = clean
    d = tmp_path / "run"
    shutil.copytree(d0, d)
    old = {"version": "0.0.1", "commit": "0123456789ab"}
    m = json.loads((d / "suite.json").read_text())
    (d / "suite.json").write_text(json.dumps({**m, provenance.KEY: old}) + "\n")
    lines = (d / "results.jsonl").read_text().splitlines()[:2]  # one case left to run
    (d / "results.jsonl").write_text("".join(
        json.dumps({**json.loads(x), "armcal_version": "0.0.1",
                    "armcal_commit": "0123456789ab"}) + "\n" for x in lines))
    s = run_suite(suite, d, resume=True, progress=True)
    err = capsys.readouterr().err
    said = [x for x in err.splitlines() if "resuming results made by" in x]
    assert len(said) == 1 and "armcal 0.0.1 (commit 0123456789ab)" in said[0]
    assert s["ran"] == 1 and s["provenance_note"] in said[0]
    assert json.loads((d / "suite.json").read_text())[provenance.KEY] == old  # kept
    text = write_report(d).read_text()
    assert "2 by armcal 0.0.1 (commit 0123456789ab)" in text
    assert f"1 by {provenance.describe(provenance.current())}" in text
    s = run_suite(suite, d0, resume=True, progress=False)  # all this armcal's: no note
    assert s["provenance_note"] is None
