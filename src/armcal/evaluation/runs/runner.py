"""Run a suite: simulate the datasets it needs, then calibrate and score every case.

Two phases, each spread over worker processes (a local process pool, or dask.distributed):
1. datasets: every (scenario, seed) the missing cases need and ``DIR/datasets`` lacks is
   simulated once and written atomically as MCAP;
2. cases: calibrate and score, each submitted as soon as its dataset exists (the phases
   overlap, so the workers stay busy). The parent appends one JSON line per finished case to
   ``DIR/results.jsonl`` (one write, fsynced), so a killed run loses at most the cases in
   flight.

Integrity (docs/integrity.md): a run holds an exclusive lock on ``DIR/.lock`` for its whole
life (:mod:`armcal.evaluation.runs.folder`), so a second run into the same folder, fresh or
``--resume``, is refused naming the holder's PID; ``--resume`` cuts a torn last line off
``results.jsonl`` in place (:mod:`armcal.evaluation.runs.results`: truncate, never a replacement
file); a failed append or dataset write (disk full) stops the run with every earlier line
kept; the workers watch the parent and exit when it dies. The local Dask cluster is private:
TLS with temporary credentials, no HTTP server unless asked.

Determinism: every random draw of a case comes from its own seed; BLAS/OpenMP threads are
pinned to 1 in the workers; so every metric except ``*seconds*`` is identical whatever the
executor or the number of workers.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import OutputError, atomic_write_text, recorded_outputs
from armcal.calib.io.jsonfile import dumps
from armcal.evaluation.runs import provenance
from armcal.evaluation.runs.checksums import NAME as CHECKSUMS
from armcal.evaluation.runs.checksums import (
    Checksums,
    DamagedFileError,
    describe,
    stale_group,
    verify_group,
)
from armcal.evaluation.runs.folder import (
    FolderLock,
    check_folder,
    claim_folder,
    own_subfolder,
    remove_fresh_folder,
    remove_stale_temporaries,
)
from armcal.evaluation.runs.results import (
    HASHED_KEYS,
    ResultsFile,
    is_bound,
    read_manifest,
    read_results,
    with_suite_hash,
)
from armcal.evaluation.runs.suite import Case, Suite
from armcal.scenarios.schema import Scenario

__all__ = ["DaskExecutor", "FolderLock", "LocalExecutor", "ResultsFile", "case_task",
           "one_thread_for_workers", "pin_threads", "read_manifest", "read_results",
           "run_suite", "simulate_task"]

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
               "NUMBA_NUM_THREADS")


def _warn_one_line(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"armcal: warning: {message}", file=file or sys.stderr)


def pin_threads() -> None:
    """One BLAS/OpenMP thread in this process (deterministic reductions, no oversubscription);
    warnings printed as one line, as the CLI prints them."""
    warnings.showwarning = _warn_one_line
    for v in THREAD_VARS[:3]:
        os.environ[v] = "1"
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:  # pragma: no cover
        pass


@contextmanager
def one_thread_for_workers() -> Iterator[None]:
    """While the block runs, the BLAS/OpenMP thread variables are 1 in this process's
    environment, so that every worker process started in it (forkserver, Dask) inherits them
    before it imports numpy; afterwards the caller's environment is as it was."""
    saved = {v: os.environ.get(v) for v in THREAD_VARS[:3]}
    os.environ.update({v: "1" for v in saved})
    try:
        yield
    finally:
        for v, old in saved.items():
            if old is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = old


def watch_parent(pid: int) -> None:
    """Exit this (worker) process as soon as process ``pid`` (the run's parent) is gone, so
    that killing the parent never leaves workers running. A daemon thread waits on a pidfd
    (Linux), else polls once a second."""

    def wait_pidfd(fd):
        import select

        select.select([fd], [], [])
        os._exit(3)

    def poll():
        while True:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                os._exit(3)
            except PermissionError:
                pass
            time.sleep(1.0)

    try:
        fd = os.pidfd_open(pid)
        target, args = wait_pidfd, (fd,)
    except ProcessLookupError:
        os._exit(3)
    except (AttributeError, OSError):
        target, args = poll, ()
    threading.Thread(target=target, args=args, name="armcal-watch-parent", daemon=True).start()


def init_worker(parent_pid: int) -> None:
    """Pool worker initialiser: one BLAS thread, exit when the parent dies, and leave
    Ctrl-C and SIGTERM sent to the whole process group to the parent (which stops the
    workers itself: no traceback from every worker, one line from the parent)."""
    import signal

    pin_threads()
    watch_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


# ------------------------------------------------------------------------ worker tasks
def simulate_task(key: str, scenario: Scenario, seed: int, path: str, heldout: int,
                  iso: bool) -> dict:
    """Simulate one dataset into ``path`` (atomic). Returns {key, ok, error, seconds, files}
    (``files``: the checksums of what it wrote, ``runs.checksums.describe``); a failure to
    write (disk full, ...) is ``fatal``: it stops the run, nothing is recorded."""
    pin_threads()
    t = time.perf_counter()
    out = {"key": key, "ok": False, "error": None, "fatal": None, "files": {}}
    try:
        from armcal.evaluation.scoring.case import prepare_dataset

        with recorded_outputs() as written:
            prepare_dataset(scenario, seed, path[: -len(".mcap")], heldout, iso)
        out["files"] = describe(Path(path).parents[1], written)
        out["ok"] = True
    except OutputError as e:
        out["fatal"] = str(e)
    except ArmcalError as e:
        out["error"] = str(e)
    except Exception as e:  # a failing dataset fails its cases, not the suite
        out["error"] = f"{type(e).__name__}: {e}"
    return {**out, "seconds": time.perf_counter() - t}


def _non_finite(x, key: str = "") -> list[str]:
    """The fields of a result holding NaN or an infinity (nested values: their top key)."""
    if isinstance(x, float):
        return [] if math.isfinite(x) else [key]
    if isinstance(x, dict):
        return [k2 for k, v in x.items() for k2 in _non_finite(v, key or k)]
    if isinstance(x, list | tuple):
        return [k2 for v in x for k2 in _non_finite(v, key)]
    return []


def case_task(case: Case, dataset_path: str, expected: dict | None = None) -> dict:
    """Calibrate and score one case, after checking its dataset's files against
    ``expected`` (their checksums, ``runs.checksums``). Never raises: failures become
    status 'failed' (a failure to write, or a damaged file, is ``fatal`` instead, see
    :func:`simulate_task`); ``files``: the checksums of the files it wrote."""
    pin_threads()
    t = time.perf_counter()
    head = case.head()
    folder = Path(dataset_path).parents[1]
    try:
        from armcal.evaluation.scoring.case import score_case

        if expected is not None:
            verify_group(folder, "datasets", case.dataset_key, expected)
        with recorded_outputs() as written:
            metrics = score_case(case, dataset_path)
        bad = sorted(set(_non_finite(metrics)))
        if bad:
            raise ArmcalError(f"metric(s) {', '.join(bad)} not finite (NaN or infinite)")
        return {**head, "status": "ok", **metrics, "case_seconds": time.perf_counter() - t,
                "files": describe(folder, written)}
    except (OutputError, DamagedFileError) as e:
        return {**head, "status": "fatal", "error": str(e)}
    except Exception as e:
        msg = str(e) if isinstance(e, ArmcalError) else f"{type(e).__name__}: {e}"
        return {**head, "status": "failed", "error": msg,
                "case_seconds": time.perf_counter() - t}


# ---------------------------------------------------------------------------- executors
class LocalExecutor:
    """A process pool. 'forkserver' (where available): workers fork from a clean server
    process that has imported the simulator and calibrators once — no state forked from the
    parent's threads, and no per-worker import cost; 'spawn' elsewhere. Every worker exits
    when this process dies (:func:`watch_parent`); so does the forkserver (its pipe to us
    closes)."""

    def __init__(self, workers: int):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        if "forkserver" in mp.get_all_start_methods():
            ctx = mp.get_context("forkserver")
            # the calibrators' backends are imported on first lookup (solvers.calibrators):
            # a suite's workers get them, numba and the compiled FK, once, from the server
            ctx.set_forkserver_preload(["armcal.evaluation.scoring.case", "armcal.sim",
                                        "armcal.calib.solvers.calibrators",
                                        "armcal.calib.solvers.ga", "armcal.calib.solvers.cmaes",
                                        "armcal.calib.solvers.de",
                                        "armcal.calib.kinematics.fastfk"])
        else:  # pragma: no cover - non-POSIX
            ctx = mp.get_context("spawn")
        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                        initializer=init_worker, initargs=(os.getpid(),))

    def submit(self, fn: Callable, *args):
        return self.pool.submit(fn, *args)

    @staticmethod
    def wait_first(pending: set):
        """(done, still pending) once at least one future of ``pending`` has finished."""
        from concurrent.futures import FIRST_COMPLETED, wait

        return wait(pending, return_when=FIRST_COMPLETED)

    def close(self, cancel: bool = False):
        """Shut the pool down: ``cancel`` (a run that stopped: an error, SIGTERM) drops the
        tasks not yet started and kills the workers of those in flight (they ignore SIGTERM,
        :func:`init_worker`); else every submitted task finishes first."""
        if cancel:
            procs = getattr(self.pool, "_processes", None) or {}  # the pool's own workers
            for p in list(procs.values()):
                p.kill()
        self.pool.shutdown(wait=True, cancel_futures=cancel)


class DaskExecutor:
    """dask.distributed: a LocalCluster of ``workers`` single-threaded processes, or the
    scheduler at ``address``.

    The LocalCluster is private: TLS with temporary credentials made for this run
    (``Security.temporary()``: only this process holds the key, so no other process on the
    machine can connect and run code in the workers), listening on 127.0.0.1 only, and no
    HTTP server in any of its processes unless ``dashboard`` (then the dashboard on
    127.0.0.1:8787; ``runs.dask_private``). A remote ``address`` uses the security of the
    dask configuration (docs/integrity.md)."""

    def __init__(self, workers: int, address: str | None, dashboard: bool = False):
        try:
            from dask.distributed import Client
            from distributed.security import Security
        except ImportError:
            raise ArmcalError("--executor dask needs dask.distributed: "
                              "pip install 'armcal[dask]'") from None
        self.cluster = None
        self.unfinished: set = set()  # submitted futures not yet seen done
        if address:
            try:
                self.client = Client(address, timeout="20s")
            except Exception as e:  # refused, timed out, bad address, TLS not configured
                hint = ("; a TLS scheduler needs the dask TLS configuration "
                        "(docs/integrity.md)" if address.startswith("tls") else "")
                raise ArmcalError(f"--scheduler {address}: cannot connect "
                                  f"({type(e).__name__}: {e}){hint}") from None
            return
        try:
            security = Security.temporary()
        except ImportError:
            raise ArmcalError("--executor dask needs the cryptography package for its TLS "
                              "credentials: pip install 'armcal[dask]'") from None
        from armcal.evaluation.runs.dask_private import private_cluster

        self.cluster = private_cluster(workers, security, dashboard)
        self.client = Client(self.cluster, security=security)

    def submit(self, fn: Callable, *args):
        future = self.client.submit(fn, *args, pure=False)
        self.unfinished.add(future)
        return future

    def wait_first(self, pending: set):
        from dask.distributed import wait

        done, not_done = wait(list(pending), return_when="FIRST_COMPLETED")
        self.unfinished -= set(done)
        return set(done), set(not_done)

    def close(self, cancel: bool = False):
        """Close the client (and the private cluster): ``cancel`` drops the tasks not yet
        finished (a run that stopped), else every submitted task finishes first."""
        from dask.distributed import wait

        if cancel:
            self.client.cancel(list(self.unfinished))
        else:
            wait(list(self.unfinished))
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


# -------------------------------------------------------------------------------- run
def _check_resumable(out: Path, new: dict) -> bool:
    """On resume, suite.json must describe the same suite: the same ``suite_hash`` (cases,
    datasets, order, scenario, calibrate and score options; ``results.with_suite_hash``).
    A folder with results or checksums but no suite.json, or whose suite.json an older armcal
    wrote (results not bound to it, files without checksums), is refused: nothing is adopted
    that cannot be checked. True when suite.json is already the manifest ``new``."""
    if not (out / "suite.json").exists():
        left = [n for n in ("results.jsonl", "checksums.jsonl") if (out / n).exists()]
        if (out / "datasets").is_dir() and any((out / "datasets").iterdir()):
            left.append("datasets/")
        if left:
            raise ArmcalError(f"{out}: holds {', '.join(left)} but no suite.json: armcal "
                              "cannot tell which suite made them, so it adopts none; run into "
                              "a new folder")
        return False
    old = read_manifest(out)
    if not is_bound(old):
        raise ArmcalError(f"{out / 'suite.json'}: format {old.get('format', 1)}, written by "
                          "an older armcal: its results are not bound to the suite and its "
                          "files carry no checksums, so --resume cannot check them; run the "
                          "suite into a new folder (armcal report still reads this one)")
    if old["suite_hash"] != new["suite_hash"]:
        differ = [k for k in HASHED_KEYS if old.get(k) != new.get(k)] or ["suite_hash"]
        raise ArmcalError(f"{out}: was made by a different suite definition ({', '.join(differ)} "
                          "differ); resume needs the same suite file")
    results = out / "results.jsonl"
    if results.exists() and results.stat().st_size and not (out / CHECKSUMS).exists():
        raise ArmcalError(f"{out}: holds results but no {CHECKSUMS}: the files they depend on "
                          "cannot be checked (removed?); run into a new folder")
    return {k: v for k, v in old.items() if k != provenance.KEY} == new


class _Stop(Exception):
    """A task reported a fatal failure (it could not write): stop the run."""


def _run_pipelined(ex, todo: list[Case], datasets: Path, results: ResultsFile,
                   checksums: Checksums, progress: bool) -> int:
    """Simulate missing datasets and run cases on ``ex``; a dataset's cases are submitted as
    soon as it is written (no barrier between the phases). A dataset exists when its MCAP
    (written last) is there and checksums.jsonl vouches for it; the files of any other (a
    killed run's, or one whose MCAP was deleted) are removed and made again. Returns the
    number failed."""
    from tqdm import tqdm

    by_key: dict[str, list[Case]] = {}
    for c in todo:
        by_key.setdefault(c.dataset_key, []).append(c)
    bar = tqdm(total=len(todo), desc="cases", unit="case", file=sys.stderr,  # on a terminal
               disable=not (progress and sys.stderr.isatty()), dynamic_ncols=True)
    pending: dict = {}  # future -> ("sim", key) | ("case", None)

    def submit_cases(key):
        expected = checksums.group("datasets", key)
        for c in by_key[key]:
            f = ex.submit(case_task, c, str(datasets / f"{key}.mcap"), expected)
            pending[f] = ("case", None)

    for key, cases in by_key.items():
        if f"datasets/{key}.mcap" in checksums.entries and \
                (datasets / f"{key}.mcap").exists():
            submit_cases(key)
        else:
            stale_group(datasets.parent, "datasets", key)
            c = cases[0]
            f = ex.submit(simulate_task, key, c.scenario, c.seed,
                          str(datasets / f"{key}.mcap"), c.score["heldout"], c.score["iso"])
            pending[f] = ("sim", key)
    n_failed = 0
    try:
        while pending:
            done, _ = ex.wait_first(set(pending))
            for f in done:
                n_failed += _collect(f, pending.pop(f), results, checksums, by_key,
                                     submit_cases, bar)
    finally:
        bar.close()
    return n_failed


def _collect(f, task, results: ResultsFile, checksums: Checksums, by_key, submit_cases,
             bar) -> int:
    """Record a finished future's outcome (the checksums of the files it wrote first, then
    what depends on them); returns the number of failed cases recorded."""
    kind, key = task
    try:
        r = f.result()
    except Exception as e:  # the worker process died (killed, out of memory, crashed)
        raise ArmcalError(f"a worker process died ({type(e).__name__}: {e}); the "
                          f"{len(results.records)} result(s) recorded are kept: run again "
                          "with --resume") from None
    if kind == "case":
        if r["status"] == "fatal":
            raise _Stop(r["error"])
        checksums.record(r.pop("files", {}))
        results.append(r)
        bar.update(1)
        return int(r["status"] != "ok")
    if r["fatal"]:
        raise _Stop(r["fatal"])
    if r["ok"]:
        checksums.record(r["files"])
        submit_cases(key)
        return 0
    for c in by_key[key]:
        results.append({**c.head(), "status": "failed",
                        "error": f"simulation: {r['error']}"})
        bar.update(1)
    return len(by_key[key])


def _run_on(executor: str, workers: int, scheduler, dashboard, todo: list[Case], out: Path,
            results: ResultsFile, checksums: Checksums, progress: bool) -> int:
    """Run ``todo`` on a new executor, closed afterwards (when the run stops early the tasks
    not yet started are dropped and those in flight stopped). Returns the number of failed
    cases."""
    ex = DaskExecutor(workers, scheduler, dashboard) if executor == "dask" \
        else LocalExecutor(workers)
    finished = False
    try:
        n_failed = _run_pipelined(ex, todo, out / "datasets", results, checksums, progress)
        finished = True
        return n_failed
    except _Stop as e:
        raise OutputError(f"{e}; the run stopped: the {len(results.records)} result(s) "
                          "recorded are kept: fix the cause, then run again with "
                          "--resume") from None
    finally:
        ex.close(cancel=not finished)


def run_suite(suite: Suite, out_dir: str | Path, workers: int = 1, executor: str = "local",
              scheduler: str | None = None, resume: bool = False,
              progress: bool = True, dashboard: bool = False,
              retry_failed: bool = False) -> dict:
    """Run (or resume) ``suite`` into ``out_dir`` under the folder's lock. Returns a summary
    dict. A fresh run that fails before producing anything removes its folder again.
    ``retry_failed`` (with ``resume``): the cases recorded as failed run again."""
    out = Path(out_dir)
    if workers < 1:
        raise ArmcalError(f"--workers: expected >= 1, got {workers}")
    if executor not in ("local", "dask"):
        raise ArmcalError(f"--executor: expected local or dask, got {executor!r}")
    if retry_failed and not resume:
        raise ArmcalError("--retry-failed: needs --resume (a fresh run has no failed cases)")
    created = claim_folder(out, resume)
    try:
        if not created:
            check_folder(out)  # before the lock file is made in a folder that is not a run's
        lock = FolderLock(out)
    except BaseException:
        if created:
            remove_fresh_folder(out)
        raise
    try:
        return _run_locked(suite, out, workers, executor, scheduler, progress, dashboard,
                           retry_failed)
    except BaseException:
        if created:
            remove_fresh_folder(out)
        raise
    finally:
        lock.release()


def _open_run_files(suite: Suite, out: Path, retry_failed: bool):
    """(manifest, Checksums, ResultsFile) of a locked run folder, checked: the folder
    (no link, FIFO or device), the manifest against the suite, the result lines against the
    manifest; suite.json written when new, stale temporaries removed."""
    check_folder(out)
    manifest = with_suite_hash(suite.manifest())
    same = _check_resumable(out, manifest)
    remove_stale_temporaries(out)
    if not same:  # the first run's provenance beside the manifest (outside the suite hash)
        atomic_write_text(out / "suite.json",
                          dumps({**manifest, provenance.KEY: provenance.current()}))
    own_subfolder(out, "datasets")
    checksums = Checksums(out)
    try:
        results = ResultsFile(out / "results.jsonl", manifest, retry_failed)
    except BaseException:
        checksums.close()
        raise
    return manifest, checksums, results


def _run_locked(suite: Suite, out: Path, workers: int, executor: str, scheduler, progress,
                dashboard, retry_failed: bool = False) -> dict:
    started = time.perf_counter()
    _, checksums, results = _open_run_files(suite, out, retry_failed)
    note = provenance.resume_note(read_manifest(out), results.records)
    if note and progress:  # beside the progress bars, before the run
        print(f"armcal suite: {note}", file=sys.stderr)
    try:
        done = {r["case_id"] for r in results.records}
        todo = [c for c in suite.cases if c.case_id not in done]
        with one_thread_for_workers():
            n_failed = _run_on(executor, workers, scheduler, dashboard, todo, out, results,
                               checksums, progress)
        recorded = results.records
    finally:
        results.close()
        checksums.close()
    total = len(suite.cases)
    return {"cases": total, "ran": len(todo), "skipped": total - len(todo),
            "failed_this_run": n_failed,
            "failed_total": sum(r.get("status") != "ok" for r in recorded),
            "provenance_note": note,
            "seconds": time.perf_counter() - started}
