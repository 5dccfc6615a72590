"""A suite run's folder: one run at a time, nothing followed that armcal did not make, and
nothing left behind that blocks a retry.

* :class:`FolderLock`: an exclusive ``flock`` on ``DIR/.lock`` for the life of a run, the
  holder's PID in the file (opened without following a link); a second run is refused
  naming it.
* :func:`claim_folder` / :func:`check_folder`: create the folder (fresh) or check that the
  one to resume is a run's, with no symbolic link, FIFO or device in it or in its
  subfolders (armcal makes none: someone else's link would be followed by every write
  into it); :func:`own_subfolder` makes a subfolder (a real folder, not a link);
  :func:`remove_fresh_folder` undoes a fresh run that produced nothing;
  :func:`remove_stale_temporaries` clears a killed run's temporary files, in every
  subfolder.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import stat
import time
from pathlib import Path

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import OutputError, file_kind, output_error
from armcal.evaluation.runs.jsonlines import open_own_file

LOCK_NAME = ".lock"
#: what a fresh run's folder holds before it has produced anything (removed on failure)
OWN_NAMES = {"suite.json", "results.jsonl", "checksums.jsonl", "datasets", LOCK_NAME,
             "report.md"}
#: a folder to resume holds at least one of these
RUN_MARKS = {"suite.json", "results.jsonl", "checksums.jsonl", "datasets"}


class FolderLock:
    """An exclusive ``flock`` on ``DIR/.lock`` for the life of a run (released by the OS
    when the process dies, even by kill -9). The file holds the holder's PID; it is left in
    place afterwards (removing it would let two runs lock two different files)."""

    def __init__(self, folder: Path):
        self.path = folder / LOCK_NAME
        try:
            self.fd = open_own_file(self.path)
        except OutputError as e:
            why = os.strerror(e.errno) if e.errno else str(e)
            raise OutputError(f"{self.path}: cannot create the run's lock file ({why})",
                              e.errno) from None
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = self._holder()
            os.close(self.fd)
            raise ArmcalError(f"{folder}: in use by another armcal run (PID {holder}); wait "
                              "for it to finish (or stop it), then run again with "
                              "--resume") from None
        try:
            os.ftruncate(self.fd, 0)
            os.pwrite(self.fd, f"{os.getpid()}\n".encode(), 0)
        except OSError as e:  # disk full: the lock is held all the same
            self.release()
            raise OutputError(f"{self.path}: cannot write the run's lock file "
                              f"({e.strerror or e})", e.errno) from None

    def _holder(self) -> str:
        for _ in range(20):  # the holder writes its PID right after locking
            text = os.pread(self.fd, 32, 0).decode("ascii", "replace").strip()
            if text:
                return text
            time.sleep(0.05)
        return "unknown"

    def release(self) -> None:
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)


def claim_folder(out: Path, resume: bool) -> bool:
    """Create the run's folder (always, when fresh; when missing, on resume); True when
    created here. Its content is checked once the lock is held (:func:`check_folder`)."""
    if out.exists() and not out.is_dir():
        raise ArmcalError(f"{out}: is a file; expected a suite folder")
    if resume and out.exists():
        return False
    try:
        out.mkdir(parents=True)
        return True
    except FileExistsError:
        raise ArmcalError(f"{out}: already exists; use --resume to continue it, or choose a "
                          "new folder") from None
    except OSError as e:
        raise output_error(out, e) from None


def check_folder(out: Path) -> None:
    """A folder to resume holds what a run writes (or nothing), and nothing armcal would
    follow or block on (:func:`check_entries`)."""
    names = {p.name for p in out.iterdir()} - {LOCK_NAME}
    if names and not names & RUN_MARKS:
        raise ArmcalError(f"{out}: not a suite folder (no suite.json, results.jsonl or "
                          "datasets); --resume needs the folder of an earlier run")
    check_entries(out)


def _entry_problem(path: Path, mode: int) -> str | None:
    if stat.S_ISLNK(mode):
        return ("is a symbolic link; armcal makes none in a run folder and never writes "
                "through one: remove it")
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        return f"is {file_kind(mode)}; a run folder holds regular files and folders only"
    return None


def check_entries(out: Path) -> None:
    """No symbolic link, FIFO, device or socket in the run folder or its subfolders."""
    with os.scandir(out) as top:
        entries = list(top)
    for e in entries:
        mode = e.stat(follow_symlinks=False).st_mode
        problem = _entry_problem(Path(e.path), mode)
        if problem:
            raise ArmcalError(f"{e.path}: {problem}")
        if stat.S_ISDIR(mode):
            with os.scandir(e.path) as sub:
                for f in sub:
                    problem = _entry_problem(Path(f.path), f.stat(follow_symlinks=False).st_mode)
                    if problem:
                        raise ArmcalError(f"{f.path}: {problem}")


def own_subfolder(out: Path, name: str) -> Path:
    """``DIR/name``, made if missing; a real folder (not a symbolic link to one)."""
    p = out / name
    try:
        p.mkdir(exist_ok=True)
        mode = os.lstat(p).st_mode
    except OSError as e:
        raise output_error(p, e) from None
    if not stat.S_ISDIR(mode):
        raise ArmcalError(f"{p}: {_entry_problem(p, mode) or 'is a file; expected a folder'}")
    return p


def remove_stale_temporaries(folder: Path) -> None:
    """Temporary files (``.NAME.XXXX.tmp``) of a killed run, in the folder and every
    subfolder: nobody writes them any more (we hold the lock and the killed run's workers
    exit with it)."""
    subs = [p for p in folder.iterdir() if p.is_dir() and not p.is_symlink()]
    for d in [folder, *subs]:
        for p in d.glob(".*.tmp"):
            try:
                p.unlink()
            except OSError:
                pass


def remove_fresh_folder(out: Path) -> None:
    """Undo a fresh run that failed before recording anything (no result line, no dataset
    vouched for in checksums.jsonl; files of tasks in flight do not count): nothing must be
    left that makes the retry refuse (\"already exists\")."""
    for name in ("results.jsonl", "checksums.jsonl"):
        p = out / name
        if p.exists() and p.stat().st_size > 0:
            return
    if all(p.name in OWN_NAMES or p.is_dir() for p in out.iterdir()):
        shutil.rmtree(out, ignore_errors=True)
