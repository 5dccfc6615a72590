"""Runs as processes (issue: integrity): the concurrent-resume scenario, kill -9 of the
parent at random moments then --resume, workers that die with their parent, and the private
Dask cluster (an unauthenticated client cannot connect, no HTTP server)."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_integrity_runs import MINI_TOML

psutil = pytest.importorskip("psutil")
ARMCAL = str(Path(sys.executable).with_name("armcal"))
EIGHT = MINI_TOML.replace("[0.2, 0.5, 1.0]", "[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]")
# 48 cases, 48 datasets: enough work left for several kills however fast the cases run
MANY = EIGHT.replace("seeds = [1]", "seeds = [1, 2, 3, 4, 5, 6]")


def _lines(d: Path) -> list[dict]:
    p = d / "results.jsonl"
    return [json.loads(x) for x in p.read_text().splitlines() if x.strip()] if p.exists() \
        else []


def _metrics(recs) -> dict:
    return {r["case_id"]: {k: v for k, v in r.items() if "seconds" not in k} for r in recs}


def _progress(d: Path) -> tuple[int, int]:
    """(result lines, dataset files) of a run folder."""
    ds = d / "datasets"
    return len(_lines(d)), len(list(ds.glob("*.mcap"))) if ds.is_dir() else 0


def _gone(procs, timeout: float) -> list[int]:
    """PIDs of ``procs`` still running after ``timeout`` seconds."""
    end = time.time() + timeout
    alive = procs
    while alive and time.time() < end:
        time.sleep(0.2)
        alive = [p for p in alive if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
    return [p.pid for p in alive]


def _wait_for_lock(d: Path, proc, timeout=60.0) -> str:
    end = time.time() + timeout
    while time.time() < end and proc.poll() is None:
        lock = d / ".lock"
        if lock.exists() and lock.read_text().strip():
            return lock.read_text().strip()
        time.sleep(0.05)
    raise AssertionError("the first run never took the lock")


@pytest.mark.slow
def test_concurrent_resume_keeps_every_result_or_is_refused(tmp_path):
    """The issue's scenario: `suite run smoke --out DIR`, then while it runs
    `--resume` into DIR (stopped a second later): all 8 results kept, the second refused."""
    d = tmp_path / "run"
    first = subprocess.Popen([ARMCAL, "suite", "run", "smoke", "--out", str(d), "--workers",
                              "2"], stderr=subprocess.PIPE, text=True)
    pid = _wait_for_lock(d, first)
    assert pid == str(first.pid)
    for extra, needle in ((["--resume"], f"in use by another armcal run (PID {pid})"),
                          ([], "already exists")):
        second = subprocess.run([ARMCAL, "suite", "run", "smoke", "--out", str(d), *extra],
                                capture_output=True, text=True, timeout=120)
        assert second.returncode == 2, second.stderr
        assert needle in second.stderr and len(second.stderr.strip().splitlines()) == 1
    # literally the steps: a --resume stopped a second later
    third = subprocess.Popen([ARMCAL, "suite", "run", "smoke", "--out", str(d), "--resume"],
                             stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    third.send_signal(signal.SIGTERM)
    third.wait()
    err = first.communicate()[1]
    assert first.returncode == 0, err
    recs = _lines(d)
    assert len(recs) == 8 == len({r["case_id"] for r in recs})
    assert all(r["status"] == "ok" for r in recs)


@pytest.mark.slow
@pytest.mark.parametrize("executor", ["local", "dask"])
def test_kill_9_at_random_moments_then_resume(tmp_path, executor):
    """kill -9 of the parent mid-run, repeatedly, then --resume: every case exactly once,
    metrics identical to an uninterrupted run, no worker outlives its parent."""
    suite = tmp_path / "many.toml"
    suite.write_text(MANY)
    clean = tmp_path / "clean"
    subprocess.run([ARMCAL, "suite", "run", str(suite), "--out", str(clean), "--workers", "2"],
                   check=True, capture_output=True)
    d, rng, kills, in_flight = tmp_path / "run", random.Random(7), 0, 0
    for k in range(6):
        before = _progress(d)
        p = subprocess.Popen([ARMCAL, "suite", "run", str(suite), "--out", str(d),
                              "--workers", "2", "--executor", executor,
                              *(["--resume"] if k else [])],
                             stderr=subprocess.DEVNULL)
        end = time.time() + 120  # wait until this run has written something, then a bit
        while p.poll() is None and _progress(d) == before and time.time() < end:
            time.sleep(0.05)
        time.sleep(rng.uniform(0.0, 1.0))
        if p.poll() is not None:
            break
        kids = psutil.Process(p.pid).children(recursive=True)
        os.kill(p.pid, signal.SIGKILL)
        p.wait()
        kills += 1
        in_flight += len(kids) >= 3  # forkserver/nanny and busy workers
        assert _gone(kids, 15.0) == [], f"workers outlived the killed parent (try {k})"
        recs = _lines(d)
        assert len(recs) == len({r["case_id"] for r in recs})  # no duplicate ever
        print(f"kill {kills}: {len(recs)} results kept, {len(kids)} processes stopped")
    r = subprocess.run([ARMCAL, "suite", "run", str(suite), "--out", str(d), "--resume"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert kills >= 3 and in_flight >= 2
    assert _metrics(_lines(d)) == _metrics(_lines(clean))
    assert list((d / "datasets").glob(".*.tmp")) == []


def test_private_dask_cluster_refuses_strangers():
    """The local cluster speaks TLS with credentials only this process holds: a plain TCP
    client and a TLS client with its own (untrusted) certificate cannot connect; no HTTP
    server (dashboard) listens in any of its processes."""
    pytest.importorskip("dask.distributed")
    pytest.importorskip("cryptography")
    from distributed import Client
    from distributed.security import Security

    from armcal.evaluation.runs.runner import DaskExecutor

    ex = DaskExecutor(1, None)
    try:
        addr = ex.cluster.scheduler_address
        assert addr.startswith("tls://127.0.0.1:")
        assert ex.submit(os.getpid).result() != os.getpid()  # it works for us
        hostport = addr.split("://")[1]
        for kwargs in ({"address": f"tcp://{hostport}"},
                       {"address": addr, "security": Security.temporary()}):
            with pytest.raises((OSError, TimeoutError)):
                Client(timeout="3s", **kwargs)
        procs = [psutil.Process()] + psutil.Process().children(recursive=True)
        ports = {c.laddr.port for p in procs for c in p.net_connections("tcp")
                 if c.status == psutil.CONN_LISTEN}
        comm = {int(addr.rsplit(":", 1)[1])}
        assert 8787 not in ports
        assert all(c.laddr.ip == "127.0.0.1" for p in procs for c in p.net_connections("tcp")
                   if c.status == psutil.CONN_LISTEN)
        assert comm <= ports and len(ports) <= 3  # scheduler, nanny, worker: comms only
        # no HTTP server was ever started (not one started, then stopped)
        assert ex.cluster.scheduler.http_server is None
        assert set(ex.client.run(lambda dask_worker: dask_worker.http_server).values()) == \
            {None}
    finally:
        ex.close()


def _http_ports(procs) -> set[int]:
    """The listening TCP ports of ``procs`` that answer an HTTP request with HTTP."""
    import socket

    found = set()
    for p in procs:
        try:
            conns = p.net_connections("tcp")
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        for c in conns:
            if c.status != psutil.CONN_LISTEN:
                continue
            try:
                with socket.create_connection(("127.0.0.1", c.laddr.port), timeout=1) as s:
                    s.settimeout(1)
                    s.sendall(b"GET / HTTP/1.0\r\nHost: localhost\r\n\r\n")
                    if s.recv(5).startswith(b"HTTP"):
                        found.add(c.laddr.port)
            except OSError:
                pass
    return found


@pytest.mark.slow
def test_no_port_serves_http_at_any_moment_of_a_dask_run(tmp_path):
    """The issue's case: dask used to start its HTTP server and stop it later (~5 s open to
    any local user). Every listening port of the run's processes is probed with an HTTP
    request, every 0.1 s, from before the cluster starts until the run ends: none answers."""
    import threading

    pytest.importorskip("dask.distributed")
    from test_integrity_runs import MINI

    from armcal.evaluation.runs.runner import run_suite
    from armcal.evaluation.runs.suite import suite_from_dict

    seen, probes, done = set(), [0], threading.Event()

    def watch():
        me = psutil.Process()
        while not done.is_set():
            seen.update(_http_ports([me, *me.children(recursive=True)]))
            probes[0] += 1
            time.sleep(0.1)

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    try:
        s = run_suite(suite_from_dict(MINI, "mini.toml"), tmp_path / "run", workers=2,
                      executor="dask", progress=False)
    finally:
        done.set()
        t.join()
    assert s["failed_total"] == 0 and probes[0] > 20
    assert seen == set()


@pytest.mark.slow
def test_sigterm_ends_a_run_with_one_line_exit_143_then_resume_completes(tmp_path):
    """SIGTERM to a running suite: one `armcal:` line, exit 128 + 15, no multiprocessing
    warning, no worker left; a resume then completes every case exactly once."""
    suite = tmp_path / "eight.toml"
    suite.write_text(EIGHT)
    d = tmp_path / "run"
    p = subprocess.Popen([ARMCAL, "suite", "run", str(suite), "--out", str(d), "--workers",
                          "2"], stderr=subprocess.PIPE, text=True)
    end = time.time() + 120
    while p.poll() is None and not _lines(d) and time.time() < end:
        time.sleep(0.05)
    assert p.poll() is None, "the run ended before it could be stopped"
    kids = psutil.Process(p.pid).children(recursive=True)
    p.send_signal(signal.SIGTERM)
    err = p.communicate(timeout=120)[1]
    assert p.returncode == 143, err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("armcal: terminated (SIGTERM)"), err
    assert _gone(kids, 15.0) == []
    kept = len(_lines(d))
    r = subprocess.run([ARMCAL, "suite", "run", str(suite), "--out", str(d), "--resume"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    recs = _lines(d)
    assert kept >= 1 and len(recs) == 8 == len({x["case_id"] for x in recs})
