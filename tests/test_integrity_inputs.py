"""Adversarial inputs through the CLI (issue: integrity): every bad input exits 2 with one
line naming the file and what is wrong, writes nothing, and never overwrites an input;
legal oddities (a BOM) give the correct result."""

from __future__ import annotations

import errno
import json
import os
import stat
import time
from pathlib import Path

import numpy as np
import pytest
from integrity_data import SPHERE_RADIUS_MM, write_inputs

from armcal.calib.errors import ArmcalError
from armcal.calib.io.calibration import read_calibration
from armcal.calib.io.probes import read_probe_csv
from armcal.cli import main

HEADER = "artifact,d0_mm,theta1_rad,theta2_rad,theta3_rad\n"


@pytest.fixture(scope="module")
def f(tmp_path_factory):
    return write_inputs(tmp_path_factory.mktemp("inputs"))


def run(argv, capsys):
    code = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def assert_one_line(code, err, *needles):
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert err.startswith("armcal: error: ") and "Traceback" not in err
    for n in needles:
        assert n in err, err


def calibrate(probes, out, *extra):
    return ["calibrate", probes, "--model", "rpy", "--sphere-radius-mm", SPHERE_RADIUS_MM,
            "--out", out, "--quiet", *extra]


def _text(tmp_path, name, content, mode="w"):
    p = tmp_path / name
    if mode == "wb":
        p.write_bytes(content)
    else:
        p.write_text(content)
    return p


# ----------------------------------------------------------------------------- CSV readers
def _lines(f):
    return f["probes"].read_text().splitlines(keepends=True)


@pytest.mark.parametrize("mutate,needle", [
    (lambda t: t.replace("artifact,d0_mm,", "artifact,d0_mm,d0_mm,", 1),
     "column 'd0_mm' appears twice"),
    (lambda t: t[:-9], "the last line has no newline: the file may be truncated; add a "
                       "newline if the file is complete"),
    (lambda t: t.replace("\n", ",1\n", 5), "row 6: 9 fields, expected 10 as in the header"),
    (lambda t: t[:200] + "x" * 200_000 + t[200:], "not a readable CSV row"),
    (lambda t: t[:100] + "\0" + t[100:], "line 1: a NUL byte"),
])
def test_bad_probe_csv_text(tmp_path, f, capsys, mutate, needle):
    p = _text(tmp_path, "p.csv", mutate(f["probes"].read_text()))
    out = tmp_path / "cal.json"
    code, _, err = run(calibrate(p, out), capsys)
    assert_one_line(code, err, needle, str(p))
    assert not out.exists() and list(tmp_path.glob(".*tmp")) == []


def test_duplicate_column_with_zeros_is_refused_not_used(tmp_path, capsys):
    # the case: two d0_mm columns, the first all zeros, fit "converged" at f ~ 0
    rows = [HEADER.replace("d0_mm", "d0_mm,d0_mm").strip()]
    for k in range(8):
        rows.append(f"S,0,{100 + k},{0.1 * k},0.2,0.3")
    p = _text(tmp_path, "dup.csv", "\n".join(rows) + "\n")
    code, _, err = run(calibrate(p, tmp_path / "c.json"), capsys)
    assert_one_line(code, err, "column 'd0_mm' appears twice (columns 2 and 3)")


def test_non_utf8_csv(tmp_path, f, capsys):
    p = _text(tmp_path, "latin.csv", f["probes"].read_bytes().replace(b"S0", b"S\xe9", 1),
              "wb")
    code, _, err = run(calibrate(p, tmp_path / "c.json"), capsys)
    assert_one_line(code, err, "not UTF-8 text", str(p))


def test_bom_is_stripped_and_gives_the_same_result(tmp_path, f, capsys):
    p = _text(tmp_path, "bom.csv", b"\xef\xbb\xbf" + f["probes"].read_bytes(), "wb")
    assert list(read_probe_csv(p).labels) == list(read_probe_csv(f["probes"]).labels)
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert run(calibrate(p, a), capsys)[0] == 0
    assert run(calibrate(f["probes"], b), capsys)[0] == 0
    assert np.array_equal(read_calibration(a).params, read_calibration(b).params)


@pytest.mark.parametrize("kind", ["dev_zero", "fifo", "directory"])
def test_endless_or_special_inputs_are_refused_at_once(tmp_path, f, capsys, kind):
    if kind == "dev_zero":
        p, needle = Path("/dev/zero"), "is a character device"
    elif kind == "fifo":
        p, needle = tmp_path / "pipe.csv", "is a FIFO"
        os.mkfifo(p)
    else:
        p, needle = tmp_path / "folder.csv", "is a directory"
        p.mkdir()
    t = time.perf_counter()
    for argv in (calibrate(p, tmp_path / "c.json"),
                 ["predict", "--calibration", f["cal"], p, "--out", tmp_path / "t.csv"],
                 ["predict", "--calibration", p, f["joints"], "--out", tmp_path / "t.csv"],
                 ["calibrate", f["probes"], "--model", "rpy", "--artifacts", p,
                  "--out", tmp_path / "c.json"],
                 ["simulate", p, "--out", tmp_path / "d.mcap"],
                 ["export", Path(str(p)), "--truth", tmp_path / "t.json"]):
        code, _, err = run(argv, capsys)
        assert_one_line(code, err, needle)
    assert time.perf_counter() - t < 5.0


def test_size_limit_is_clear(tmp_path, f, capsys, monkeypatch):
    monkeypatch.setenv("ARMCAL_MAX_INPUT_MIB", "0.001")
    code, _, err = run(calibrate(f["probes"], tmp_path / "c.json"), capsys)
    assert_one_line(code, err, "MiB accepted for a CSV file (set ARMCAL_MAX_INPUT_MIB")


# ------------------------------------------------------------------------ JSON and TOML
@pytest.mark.parametrize("content,needle", [
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ('{"spheres": {"S0": {"radius_mm": 12.5}}, "spheres": {}}', "duplicate key 'spheres'"),
    ('{"spheres": {"S0": {"radius_mm": NaN}}}', "NaN is not a JSON number"),
    ('{"spheres": {"S0": {"radius_mm": ' + "1" * 5000 + "}}}", "not valid JSON"),
    ('{"spheres": {"S0": {"radius_mm": 1e999}}}', "spheres.S0.radius_mm"),
    ('{"spheres": {"S0": {"radius_mm": -12.5}}}', "radius_mm must be > 0"),
])
def test_bad_artifacts_json(tmp_path, f, capsys, content, needle):
    p = _text(tmp_path, "a.json", content)
    code, _, err = run(["calibrate", f["probes"], "--model", "rpy", "--artifacts", p,
                        "--out", tmp_path / "c.json"], capsys)
    assert_one_line(code, err, needle, str(p))


def test_non_utf8_and_deep_calibration_json(tmp_path, f, capsys):
    for name, data in (("latin.json", f["cal"].read_bytes().replace(b'"rpy"', b'"rp\xff"')),
                       ("deep.json", b'{"a": ' + b"[" * 50_000 + b"]" * 50_000 + b"}")):
        p = _text(tmp_path, name, data, "wb")
        code, _, err = run(["predict", "--calibration", p, f["joints"], "--out",
                            tmp_path / "t.csv"], capsys)
        assert_one_line(code, err, str(p))
        assert not (tmp_path / "t.csv").exists()


@pytest.mark.parametrize("content,needle", [
    (b'name = "caf\xe9"\n', "not UTF-8 text"),
    (b"a = " + b"[" * 100_000 + b"]" * 100_000 + b"\n", "nested too deeply"),
    (b'name = "x\n', "not valid TOML"),
])
def test_bad_scenario_toml(tmp_path, capsys, content, needle):
    p = _text(tmp_path, "s.toml", content, "wb")
    code, _, err = run(["simulate", p, "--out", tmp_path / "d.mcap"], capsys)
    assert_one_line(code, err, needle)
    assert not (tmp_path / "d.mcap").exists()


# --------------------------------------------------------------------- never overwrite
def test_no_verb_writes_over_its_input(tmp_path, f, capsys):
    import shutil

    d = tmp_path / "w"
    shutil.copytree(f["probes"].parent, d)
    g = {k: d / p.name for k, p in f.items()}
    before = {k: p.read_bytes() for k, p in g.items()}
    (d / "link.csv").symlink_to(g["probes"])
    os.link(g["joints"], d / "hard.csv")
    cases = [
        (calibrate(g["probes"], g["probes"]), "is the input PROBES"),
        (calibrate(g["probes"], d / "link.csv"), "is the input PROBES"),
        (["calibrate", g["probes"], "--model", "rpy", "--artifacts", g["artifacts"],
          "--out", g["artifacts"]], "never writes over its inputs"),
        (["calibrate", g["probes"], "--model", "rpy", "--sphere-radius-mm", 12.5,
          "--nominal", g["cal"], "--out", g["cal"]], "is the input --nominal"),
        (["predict", "--calibration", g["cal"], g["joints"], "--out", g["joints"]],
         "is the input JOINTS"),
        (["predict", "--calibration", g["cal"], g["joints"], "--out", d / "hard.csv"],
         "is the input JOINTS"),
        (["predict", "--calibration", g["cal"], g["joints"], "--out", g["cal"]],
         "is the input --calibration"),
        (["iso", g["probes"], "--calibration", g["cal"], "--artifacts", g["artifacts"],
          "--out", g["cal"]], "is the input --calibration"),
        (["iso", g["probes"], "--calibration", g["cal"], "--artifacts", g["artifacts"],
          "--out", g["probes"]], "is the input PROBES"),
        (["export", g["mcap"], "--csv", g["mcap"]], "is the input DATASET"),
        (["export", g["mcap"], "--truth", g["mcap"]], "is the input DATASET"),
        (["export", g["mcap"], "--csv", d / "x", "--truth", d / "x"], "is also --csv"),
        (["simulate", g["scenario"], "--out", g["scenario"]], "is the input SCENARIO"),
    ]
    for argv, needle in cases:
        code, _, err = run(argv, capsys)
        assert code == 2, (" ".join(map(str, argv)), err)
        assert_one_line(code, err, needle)
    assert {k: p.read_bytes() for k, p in g.items()} == before
    assert not (d / "x").exists()


# ------------------------------------------------------------------ numeric options
@pytest.mark.parametrize("extra,needle", [
    (["--loss", "huber", "--loss-scale-um", "0"], "--loss-scale-um: expected a finite number > 0"),
    (["--loss-scale-um", "nan"], "--loss-scale-um"),
    (["--encoder-noise-arcsec", "nan"], "--encoder-noise-arcsec: expected a finite number >= 0"),
    (["--encoder-noise-arcsec", "-1"], "--encoder-noise-arcsec"),
    (["--scale-noise-um", "-1"], "--scale-noise-um"),
    (["--seed", "-1"], "--seed: expected an integer >= 0"),
    (["--seed", "1e3"], "--seed"),
    (["--seed", str(2**64)], "--seed"),
    (["--max-iterations", "-5"], "--max-iterations"),
    (["--progress-every", "0"], "--progress-every"),
    (["--option", "population=" + "[" * 5000], "nested too deeply"),
    (["--method", "ga", "--option", "pc=NaN"], "option pc must be a number"),
])
def test_bad_numeric_options(tmp_path, f, capsys, extra, needle):
    out = tmp_path / "c.json"
    code, _, err = run(calibrate(f["probes"], out, *extra), capsys)
    assert_one_line(code, err, needle)
    assert not out.exists()


@pytest.mark.parametrize("argv,needle", [
    (["--sphere-radius-mm", "1e308"], "--sphere-radius-mm"),
    (["--sphere-radius-mm", "inf"], "--sphere-radius-mm"),
    (["--sphere-radius-mm", "0"], "--sphere-radius-mm"),
    (["--sphere-radius-mm", "12.5", "--noise-um", "nan"], "--noise-um"),
    (["--sphere-radius-mm", "12.5", "--noise-um", "-1"], "--noise-um"),
])
def test_bad_identify_options(f, capsys, argv, needle):
    code, _, err = run(["identify", f["probes"], "--model", "rpy", *argv], capsys)
    assert_one_line(code, err, needle)


@pytest.mark.parametrize("argv,needle", [
    (["simulate", "rigid", "--out", "x.mcap", "--seed", "-1"], "--seed"),
    (["simulate", "rigid", "--out", "x.mcap", "--workers", "0"], "--workers"),
    (["suite", "run", "smoke", "--out", "x", "--workers", "nan"], "--workers"),
    (["suite", "run", "smoke", "--out", "x", "--max-cases", "0"], "--max-cases"),
    (["calibrate", "p.csv"], "the following arguments are required"),
])
def test_usage_errors_are_one_line(capsys, argv, needle):
    code, _, err = run(argv, capsys)
    assert_one_line(code, err, needle)


# --------------------------------------------------------------------- output faults
def test_output_path_faults(tmp_path, f, capsys):
    blocker = _text(tmp_path, "file.txt", "x")
    for out, needle in ((blocker / "cal.json", "is a file, not a folder"),
                        (tmp_path, "is a folder; expected a file name"),
                        (Path("."), "is a folder")):
        code, _, err = run(calibrate(f["probes"], out), capsys)
        assert_one_line(code, err, needle)
    for argv in (["suite", "run", f["suite"], "--out", blocker],
                 ["suite", "run", f["suite"], "--out", blocker / "sub"],
                 ["reproduce-paper", "--quick", "--out", blocker]):
        code, _, err = run(argv, capsys)
        assert_one_line(code, err, "file")
    assert blocker.read_text() == "x"


@pytest.mark.parametrize("err_no", [errno.ENOSPC, errno.EROFS, errno.EACCES])
def test_write_failure_exits_2_and_leaves_nothing(tmp_path, f, capsys, monkeypatch, err_no):
    """Disk full / read-only / permission: fault injection on the write path (fsync)."""
    out = tmp_path / "cal.json"
    out.write_text("old")

    def fail(fd):
        raise OSError(err_no, os.strerror(err_no))

    monkeypatch.setattr(os, "fsync", fail)
    code, _, err = run(calibrate(f["probes"], out), capsys)
    assert_one_line(code, err, f"{out}: cannot write ({os.strerror(err_no)})")
    assert out.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cal.json"]


def test_read_only_folder(tmp_path, f, capsys):
    """A real read-only file system where one can be mounted (root), else skipped."""
    import subprocess

    ro = tmp_path / "ro"
    ro.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(ro)],
                       capture_output=True)
    if r.returncode != 0:
        pytest.skip("cannot mount a read-only file system here")
    try:
        for argv in (calibrate(f["probes"], ro / "cal.json"),
                     calibrate(f["probes"], ro / "sub" / "cal.json"),
                     ["suite", "run", f["suite"], "--out", ro / "run"]):
            code, _, err = run(argv, capsys)
            assert_one_line(code, err, "Read-only file system")
        assert list(ro.iterdir()) == []
    finally:
        subprocess.run(["umount", str(ro)], check=True)


# ----------------------------------------------------------- meaningless results refused
def _with_covariance(f, tmp_path, change):
    d = json.loads(f["cal"].read_text())
    m = np.array(d["covariance"]["matrix"])
    d["covariance"]["matrix"] = change(m).tolist()
    p = tmp_path / "cov.json"
    p.write_text(json.dumps(d))
    return p


@pytest.mark.parametrize("change,needle", [
    (lambda m: -m, "not positive semi-definite"),
    (lambda m: m - 2 * np.abs(m).max() * np.eye(len(m)), "not positive semi-definite"),
    (lambda m: m + np.triu(np.full(m.shape, np.abs(m).max()), 1), "not symmetric"),
])
def test_predict_refuses_a_covariance_that_is_not_psd(tmp_path, f, capsys, change, needle):
    p = _with_covariance(f, tmp_path, change)
    out = tmp_path / "t.csv"
    code, _, err = run(["predict", "--calibration", p, f["joints"], "--out", out,
                        "--uncertainty"], capsys)
    assert_one_line(code, err, needle, str(p))
    assert not out.exists()


def test_predict_uncertainty_of_a_real_calibration_is_accepted(tmp_path, f, capsys):
    out = tmp_path / "t.csv"
    code, _, err = run(["predict", "--calibration", f["cal"], f["joints"], "--out", out,
                        "--uncertainty"], capsys)
    assert code == 0, err
    sig = np.loadtxt(out, delimiter=",", skiprows=1)[:, 3:]
    assert np.all(sig > 0) and np.all(np.isfinite(sig))


def test_internal_error_asks_to_be_reported(capsys, monkeypatch):
    import armcal.cli.calib_commands as cc

    def boom(args):
        raise ZeroDivisionError("x")

    monkeypatch.setattr(cc, "cmd_identify", boom)
    monkeypatch.delenv("ARMCAL_DEBUG", raising=False)
    code, _, err = run(["identify", "p.csv", "--model", "rpy"], capsys)
    assert code == 1 and "please report it" in err and len(err.strip().splitlines()) == 1


def test_absurd_but_finite_values_are_refused(tmp_path, f, capsys):
    lines = f["probes"].read_text().splitlines()
    row = lines[1].split(",")
    row[1] = "1e308"
    p = _text(tmp_path, "huge.csv", "\n".join([lines[0], ",".join(row), *lines[2:]]) + "\n")
    code, _, err = run(calibrate(p, tmp_path / "c.json"), capsys)
    assert_one_line(code, err, "row 2, field d0_mm: 1e308 is beyond any arm")
    a = _text(tmp_path, "a.json", json.dumps({"spheres": {f"S{k}": {"radius_mm": 1e308}
                                                          for k in range(4)}}))
    code, _, err = run(["calibrate", f["probes"], "--model", "rpy", "--artifacts", a,
                        "--out", tmp_path / "c.json"], capsys)
    assert_one_line(code, err, "radius_mm must be > 0 and <= 10000")
    d = json.loads(f["cal"].read_text())
    d["parameters"][1]["dx_mm"] = 1e308
    c = _text(tmp_path, "c_huge.json", json.dumps(d))
    code, _, err = run(["predict", "--calibration", c, f["joints"], "--out",
                        tmp_path / "t.csv"], capsys)
    assert_one_line(code, err, "put the probe beyond 1000 m")
    assert not (tmp_path / "t.csv").exists() and not (tmp_path / "c.json").exists()


# ------------------------------------------------------- issue 20: output targets, links
def _special(tmp_path, kind) -> Path:
    """An output path that is not (and does not lead to) a regular file."""
    p = tmp_path / "out.json"
    if kind == "fifo":
        os.mkfifo(p)
    elif kind == "link-to-device":
        p.symlink_to("/dev/null")
    elif kind == "link-to-folder":
        (tmp_path / "folder").mkdir()
        p.symlink_to(tmp_path / "folder")
    return p


@pytest.mark.parametrize("kind,needle", [
    ("fifo", "is a FIFO, not a regular file"),
    ("link-to-device", "is a character device (through a symbolic link), not a regular file"),
    ("link-to-folder", "is a folder (through a symbolic link)"),
])
def test_an_output_that_is_not_a_regular_file_is_refused(tmp_path, f, capsys, kind, needle):
    """The issue's case (run as root, `--out /dev/stdout` replaced the device with a regular
    file): a device, FIFO or folder target is refused before any work, never replaced."""
    out = _special(tmp_path, kind)
    before = (os.lstat(out).st_mode, os.readlink(out) if out.is_symlink() else None)
    for argv in (calibrate(f["probes"], out),
                 ["predict", "--calibration", f["cal"], f["joints"], "--out", out],
                 ["export", f["mcap"], "--csv", out],
                 ["export-model", f["cal"], "--mjcf", out]):
        code, _, err = run(argv, capsys)
        assert_one_line(code, err, f"{out}: {needle}")
    assert (os.lstat(out).st_mode, os.readlink(out) if out.is_symlink() else None) == before
    assert os.path.exists("/dev/null") and not os.path.isfile("/dev/null")


@pytest.mark.parametrize("kind", ["stdout", "fd", "device"])
def test_streams_and_devices_are_never_replaced(tmp_path, f, capsys, kind):
    """`--out /dev/stdout` (a link into /proc/self/fd, on whatever stdout is open: a
    regular file under pytest) and a device node: refused, the name never replaced. Links
    made here stand for /dev/stdout and /dev/fd/1, so a regression cannot harm /dev."""
    out = tmp_path / "out"
    if kind == "stdout":
        out.symlink_to("/proc/self/fd/1")
    elif kind == "fd":
        (tmp_path / "fd").symlink_to("/proc/self/fd")
        out = tmp_path / "fd" / "1"
    else:
        if os.geteuid() != 0:
            pytest.skip("making a device node needs root")
        os.mknod(out, 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # like /dev/null
    before = os.lstat(out)
    code, _, err = run(calibrate(f["probes"], out), capsys)
    assert_one_line(code, err, f"--out {out}: ",
                    "is a character device" if kind == "device" else "leads into /proc")
    after = os.lstat(out)
    assert (after.st_mode, after.st_ino, after.st_rdev) == \
        (before.st_mode, before.st_ino, before.st_rdev)


def test_an_output_name_ending_in_a_slash_is_refused(tmp_path, f, capsys):
    """The issue's case: `--out newdir/` wrote a regular file named newdir."""
    for out in (f"{tmp_path / 'newdir'}/", f"{tmp_path}/"):
        code, _, err = run(calibrate(f["probes"], out), capsys)
        assert_one_line(code, err, "ends with '/', so it names a folder")
    assert not (tmp_path / "newdir").exists()


def test_a_symlinked_output_is_replaced_and_its_target_kept(tmp_path, f, capsys):
    target = _text(tmp_path, "target.json", "keep me")
    link = tmp_path / "cal.json"
    link.symlink_to(target)
    code, _, err = run(calibrate(f["probes"], link), capsys)
    assert code == 0, err
    assert target.read_text() == "keep me" and not link.is_symlink()
    assert json.loads(link.read_text())["model"] == "rpy"


def test_the_writer_itself_refuses_special_targets(tmp_path):
    """Defence in depth: calib.io.atomic refuses what the CLI check refuses."""
    from armcal.calib.io.atomic import OutputError, atomic_write_text

    for out in (_special(tmp_path, "link-to-device"), f"{tmp_path / 'x'}/"):
        with pytest.raises(OutputError):
            atomic_write_text(out, "x")
    assert not (tmp_path / "x").exists()


def test_staged_outputs_appear_only_when_the_block_succeeds(tmp_path):
    from armcal.calib.io.atomic import atomic_write_text, staged_outputs

    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text("old")
    with pytest.raises(RuntimeError), staged_outputs():
        atomic_write_text(a, "new")
        atomic_write_text(b, "new")
        assert a.read_text() == "old" and not b.exists()  # not yet
        raise RuntimeError("the verb fails half-way")
    assert a.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]
    with staged_outputs():
        atomic_write_text(a, "new")
        atomic_write_text(b, "new")
    assert a.read_text() == b.read_text() == "new"


def test_export_model_failing_half_way_writes_nothing(tmp_path, f, capsys, monkeypatch):
    """Every verb's outputs are staged: the URDF writer fails after the MJCF is made."""
    from armcal.models.export import writer

    def broken(ex):
        raise OSError(errno.EIO, os.strerror(errno.EIO))

    monkeypatch.setattr(writer, "urdf_text", broken)
    code, _, err = run(["export-model", f["cal"], "--mjcf", tmp_path / "a.xml", "--urdf",
                        tmp_path / "a.urdf"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []


def test_disk_full_suite_run_names_the_file_and_stays_resumable(tmp_path, f, capsys):
    """A real full file system where one can be mounted (root), else skipped: the message
    names the file; a fresh run into the folder is explained; --resume completes it."""
    import subprocess

    full = tmp_path / "full"
    full.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(full)],
                       capture_output=True)
    if r.returncode != 0:
        pytest.skip("cannot mount a small file system here")
    try:
        filler = full / "filler"
        fd = os.open(filler, os.O_WRONLY | os.O_CREAT)  # fill it, then leave 40 kB free
        try:
            while os.write(fd, b"\0" * 4096):
                pass
        except OSError:
            pass
        finally:
            os.close(fd)
        os.truncate(filler, max(0, filler.stat().st_size - 40_000))
        d = full / "run"
        code, _, err = run(["suite", "run", f["suite"], "--out", d], capsys)
        assert_one_line(code, err, str(full), "No space left on device")
        filler.unlink()
        if d.exists():
            code, _, err = run(["suite", "run", f["suite"], "--out", d], capsys)
            assert_one_line(code, err, "already exists; use --resume")
        code, _, err = run(["suite", "run", f["suite"], "--out", d, "--resume"], capsys)
        assert code == 0, err
    finally:
        subprocess.run(["umount", str(full)], check=True)


# --------------------------------------------------- issue 20: MJCF and URDF, defensively
def _mjcf(tmp_path, f, capsys, top="", asset=""):
    from armcal.cli import main as cli

    arm = tmp_path / "arm.xml"
    assert cli(["export-model", str(f["cal"]), "--mjcf", str(arm)]) == 0
    capsys.readouterr()
    text = arm.read_text()
    i = text.index(">", text.index("<mujoco")) + 1
    text = text[:i] + top + text[i:]
    if asset:
        text = text.replace("</mujoco>", f"<asset>{asset}</asset></mujoco>")
    arm.write_text(text)
    return arm


@pytest.mark.parametrize("where", ["include", "mesh", "mesh-in-meshdir"])
def test_an_mjcf_naming_a_fifo_is_refused_not_waited_on(tmp_path, f, capsys, where):
    os.mkfifo(tmp_path / "x.fifo") if where != "mesh-in-meshdir" else None
    if where == "include":
        arm = _mjcf(tmp_path, f, capsys, top='<include file="x.fifo"/>')
    elif where == "mesh":
        arm = _mjcf(tmp_path, f, capsys, asset='<mesh name="m" file="x.fifo"/>')
    else:
        (tmp_path / "meshes").mkdir()
        os.mkfifo(tmp_path / "meshes" / "x.fifo")
        arm = _mjcf(tmp_path, f, capsys, top='<compiler meshdir="meshes"/>',
                    asset='<mesh name="m" file="x.fifo"/>')
    t = time.perf_counter()
    code, _, err = run(["predict", "--calibration", arm, f["joints"], "--out",
                        tmp_path / "t.csv"], capsys)
    assert_one_line(code, err, "x.fifo: is a FIFO")  # the include (XML) or the mesh
    assert time.perf_counter() - t < 20 and not (tmp_path / "t.csv").exists()


def test_an_mjcf_with_a_real_mesh_and_include_still_loads(tmp_path, f, capsys):
    import struct

    tri = ((0, 0, 0), (1e-3, 0, 0), (0, 1e-3, 0)), ((0, 0, 0), (0, 1e-3, 0), (0, 0, 1e-3)), \
        ((0, 0, 0), (0, 0, 1e-3), (1e-3, 0, 0)), ((1e-3, 0, 0), (0, 0, 1e-3), (0, 1e-3, 0))
    stl = b"\0" * 80 + struct.pack("<I", len(tri)) + b"".join(
        struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *v) for v in t) + b"\0\0"
        for t in tri)
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "m.stl").write_bytes(stl)
    (tmp_path / "inc.xml").write_text('<mujoco><worldbody><body name="extra" pos="5 0 0">'
                                      '<geom type="mesh" mesh="m"/></body></worldbody>'
                                      '</mujoco>')
    arm = _mjcf(tmp_path, f, capsys,
                top='<compiler meshdir="meshes"/><include file="inc.xml"/>',
                asset='<mesh name="m" file="m.stl"/>')
    code, _, err = run(["predict", "--calibration", arm, f["joints"], "--out",
                        tmp_path / "t.csv"], capsys)
    assert code == 0, err


@pytest.mark.parametrize("kind", ["MJCF", "URDF"])
def test_mjcf_and_urdf_have_a_size_limit(tmp_path, f, capsys, monkeypatch, kind):
    from armcal.cli import main as cli

    arm = tmp_path / ("arm.xml" if kind == "MJCF" else "arm.urdf")
    assert cli(["export-model", str(f["cal"]), "--mjcf" if kind == "MJCF" else "--urdf",
                str(arm)]) == 0
    capsys.readouterr()
    with open(arm, "a") as fh:
        fh.write("<!--" + "x" * (2 << 20) + "-->\n")
    monkeypatch.setenv("ARMCAL_MAX_INPUT_MIB", "1")
    code, _, err = run(["predict", "--calibration", arm, f["joints"], "--out",
                        tmp_path / "t.csv"], capsys)
    assert_one_line(code, err, f"{arm}: 2.0 MiB is more than the 1 MiB accepted for a XML")


LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE lolz [
 <!ENTITY lol "lol">
 <!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
 <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
 <!ENTITY lol4 "&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;">
 <!ENTITY lol5 "&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;&lol4;">
 <!ENTITY lol6 "&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;&lol5;">
 <!ENTITY lol7 "&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;&lol6;">
 <!ENTITY lol8 "&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;&lol7;">
 <!ENTITY lol9 "&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;&lol8;">
]>
<ROOT name="&lol9;"><link name="a"/></ROOT>
"""


@pytest.mark.parametrize("name,text", [
    ("laughs.urdf", LAUGHS.replace("ROOT", "robot")),
    ("laughs.xml", LAUGHS.replace("ROOT", "mujoco")),
    ("xxe.urdf", '<?xml version="1.0"?><!DOCTYPE r [<!ENTITY x SYSTEM "file:///etc/passwd">]>'
                 '<robot name="&x;"><link name="a"/></robot>'),
])
def test_xml_entity_attacks_are_refused_in_exactly_one_line(tmp_path, f, capfd, name, text):
    """The issue's case: libxml2 refused the expansion but three lines reached stderr, the
    last a Python error text. capfd: what any library prints on fd 2 counts too."""
    p = _text(tmp_path, name, text)
    code = main(["predict", "--calibration", str(p), str(f["joints"]), "--out",
                 str(tmp_path / "t.csv")])
    err = capfd.readouterr().err
    assert_one_line(code, err, f"{p}: declares XML entities, which armcal refuses")
    assert "NoneType" not in err


# --------------------------------------------------------- issue 20: bounds, checked first
@pytest.mark.parametrize("extra,needle", [
    (["--poses", "1000000000"], "--poses: expected an integer >= 8 and <= 4096"),
    (["--poses", "1e8"], "--poses: expected an integer"),
    (["--touches", "1e7"], "--touches: expected an integer >= 1 and <= 10000"),
    (["--touches", "10000000"], "--touches: expected an integer >= 1 and <= 10000"),
    (["--seed", "-1"], "--seed: expected an integer >= 0"),
    (["--length-sigma-um", "inf"], "--length-sigma-um: expected a finite number > 0"),
    (["--length-sigma-um", "nan"], "--length-sigma-um: expected a finite number > 0"),
    (["--placements", "17"], "--placements: expected an integer >= 1 and <= 16"),
])
def test_plan_options_are_bounded_before_any_work(tmp_path, capsys, extra, needle):
    t = time.perf_counter()
    code, _, err = run(["plan", "rigid", "--touches", "40", "--model", "rpy", "--out",
                        tmp_path / "p.toml", *extra], capsys)
    assert_one_line(code, err, needle)
    assert time.perf_counter() - t < 5 and list(tmp_path.iterdir()) == []


def test_plan_failing_after_its_pictures_leaves_nothing(tmp_path, capsys, monkeypatch):
    """The issue's case: p-scene.png was left behind by a plan that failed later."""
    from armcal.evaluation.reports import pictures

    def broken(*a, **k):
        raise ArmcalError("identifiability cannot be drawn")

    monkeypatch.setattr(pictures, "identifiability_png", broken)
    code, _, err = run(["plan", "rigid", "--touches", "40", "--model", "rpy", "--poses", "8",
                        "--out", tmp_path / "p.toml"], capsys)
    assert_one_line(code, err, "identifiability cannot be drawn")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", [1e12, 1e6, float("nan")])
def test_export_model_refuses_a_calibration_no_arm_can_have(tmp_path, f, capsys, value):
    d = json.loads(f["cal"].read_text())
    d["parameters"][1]["dx_mm"] = value
    p = tmp_path / "cal.json"
    p.write_text(json.dumps(d))
    code, _, err = run(["export-model", p, "--mjcf", tmp_path / "a.xml", "--urdf",
                        tmp_path / "a.urdf"], capsys)
    assert_one_line(code, err, str(p))
    assert sorted(x.name for x in tmp_path.iterdir()) == ["cal.json"]
