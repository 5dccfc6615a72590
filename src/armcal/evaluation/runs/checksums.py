"""``DIR/checksums.jsonl``: the SHA-256 of every file a suite run writes into its folder and
reads back, checked on every read.

A worker that writes files into the run folder (a dataset's ``datasets/KEY.*``: MCAP,
held-out set, ISO touches and layout; a case's ``SUB/<case_id>.*``: ``heldout/``, and any
folder a scorer adds) returns their digests (:func:`describe`); the run's parent, which holds
the folder's lock, appends them here (one line per file: ``{"file": relative path, "sha256":
hex, "bytes": size}``; a later line of the same file replaces the earlier) *before* it
records anything that depends on them. Whoever reads such a file back -- a case worker its
dataset (:func:`verify_group`), ``armcal report`` the held-out errors (:func:`verify`) --
checks it first: an edited, replaced, truncated or added file is refused in one line naming
it, never used.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import OutputError
from armcal.calib.io.inputs import read_bytes
from armcal.evaluation.runs.jsonlines import AppendLog, parse_lines

NAME = "checksums.jsonl"


class DamagedFileError(ArmcalError):
    """A run-folder file that does not match the checksum recorded when armcal wrote it."""


def _parse(data: bytes, path) -> tuple[dict[str, dict], int]:
    lines, end = parse_lines(data, path, "file", "results")
    out = {}
    for n, e in lines:
        ok = isinstance(e.get("file"), str) and isinstance(e.get("sha256"), str) and \
            isinstance(e.get("bytes"), int) and not isinstance(e.get("bytes"), bool)
        if not ok or _unsafe(e["file"]):
            raise ArmcalError(f"{path}: line {n}: expected {{\"file\": a path inside the "
                              "folder, \"sha256\": hex digits, \"bytes\": an integer}")
        out[e["file"]] = {"sha256": e["sha256"], "bytes": e["bytes"]}
    return out, end


def _unsafe(rel: str) -> bool:
    parts = Path(rel).parts
    return not parts or Path(rel).is_absolute() or ".." in parts


class Checksums:
    """The run's ``DIR/checksums.jsonl`` (``jsonlines.AppendLog``); ``entries`` {relative
    path: {"sha256", "bytes"}}."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        path = self.folder / NAME
        self.log = AppendLog(path, lambda data: _parse(data, path))
        self.entries: dict[str, dict] = self.log.entries

    def record(self, files: dict[str, dict]) -> None:
        """Append ``files`` {relative path: {"sha256", "bytes"}} in one write (fsynced)."""
        if not files:
            return
        try:
            self.log.append_lines([{"file": k, **v} for k, v in sorted(files.items())],
                                  "checksums")
        except OutputError as e:
            raise OutputError(f"{e}; the run stopped, every line before it kept: fix the "
                              "cause, then run again with --resume", e.errno) from None
        self.entries.update(files)

    def group(self, sub: str, stem: str) -> dict[str, dict]:
        """The entries of the files ``SUB/STEM.*`` (a dataset's, or a case's)."""
        prefix = f"{sub}/{stem}."
        return {k: v for k, v in self.entries.items() if k.startswith(prefix)}

    def close(self) -> None:
        self.log.close()


def read_checksums(folder: Path) -> dict[str, dict] | None:
    """{relative path: {"sha256", "bytes"}} of ``DIR/checksums.jsonl``, None when absent."""
    path = Path(folder) / NAME
    if not path.exists():
        return None
    return _parse(read_bytes(path, "results"), path)[0]


def _digest(path: Path) -> dict:
    data = read_bytes(path, "MCAP")  # regular files only; the largest limit of a run's files
    return {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}


def group_files(folder: Path, sub: str, stem: str) -> list[str]:
    """Relative paths of the files ``SUB/STEM.*`` in the run folder (temporaries, which
    start with a dot, excluded)."""
    try:
        with os.scandir(Path(folder) / sub) as it:
            return sorted(f"{sub}/{e.name}" for e in it if e.name.startswith(f"{stem}."))
    except FileNotFoundError:
        return []


def describe(folder: Path, written) -> dict[str, dict]:
    """{relative path: {"sha256", "bytes"}} of the files of ``written`` (absolute paths,
    ``calib.io.atomic.recorded_outputs``) that lie inside the run folder."""
    root = Path(folder).absolute()
    out = {}
    for p in written:
        try:
            rel = Path(p).relative_to(root).as_posix()
        except ValueError:
            continue
        out[rel] = _digest(root / rel)
    return out


def verify(folder: Path, rel: str, entries: dict[str, dict]) -> None:
    """Refuse (DamagedFileError naming it) the run-folder file ``rel`` unless it matches its
    entry of ``entries``."""
    path = Path(folder) / rel
    want = entries.get(rel)
    if want is None:
        raise DamagedFileError(f"{path}: not recorded in {Path(folder) / NAME}: armcal did "
                               "not write it in this run (added or renamed?); remove it")
    try:
        got = _digest(path)
    except ArmcalError as e:
        raise DamagedFileError(str(e)) from None
    if got != want:
        what = (f"{got['bytes']} bytes, {want['bytes']} when written" if got["bytes"] !=
                want["bytes"] else "same size, other content")
        raise DamagedFileError(f"{path}: does not match the checksum armcal recorded when it "
                               f"wrote it ({what}): the file was edited or damaged; delete "
                               "it, and the results that depend on it, to have it made again")


def verify_group(folder: Path, sub: str, stem: str, entries: dict[str, dict]) -> None:
    """Every file ``SUB/STEM.*`` present matches its entry, and every entry's file is
    present: nothing edited, missing or added."""
    present = set(group_files(folder, sub, stem))
    for rel in sorted(present | set(entries)):
        if rel not in present:
            raise DamagedFileError(f"{Path(folder) / rel}: missing (recorded in {NAME} when "
                                   "armcal wrote it)")
        verify(folder, rel, entries)


def stale_group(folder: Path, sub: str, stem: str) -> None:
    """Remove the files ``SUB/STEM.*`` of a dataset no line of checksums.jsonl vouches for
    (a killed run's, about to be made again)."""
    for rel in group_files(folder, sub, stem):
        try:
            os.unlink(Path(folder) / rel)
        except FileNotFoundError:
            pass
