"""The append-only JSON-lines files of a run folder (``results.jsonl``, ``checksums.jsonl``).

* :func:`open_own_file`: a file armcal writes in place inside a run folder is opened without
  following a symbolic link (``O_NOFOLLOW``: armcal makes none there, so a link is someone
  else's) and must be a regular file with one name (a hard link would change another file
  too). Either is refused in one line, never followed.
* :func:`parse_lines`: every complete line must be a JSON object with finite numbers; a torn
  tail (a killed run: the last line without its newline) is left out, but only when it
  begins like a line armcal writes (``{"FIRST_KEY": ...``) -- any other tail was not written
  by armcal and is refused, never cut.
* :class:`AppendLog`: the handle of a run that holds the folder's lock. Opening it cuts a
  torn tail off in place (``ftruncate``, never a replacement file); each append is one
  ``write`` of whole lines, then ``fsync``; a failed append is undone and raises
  :class:`OutputError`, every earlier line intact.
"""

from __future__ import annotations

import codecs
import errno
import json
import math
import os
import stat
from collections.abc import Callable
from pathlib import Path

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import OutputError, file_kind, output_error
from armcal.calib.io.inputs import LIMIT_ENV, MIB, decode_text, limit_bytes


def open_own_file(path: Path, flags: int = os.O_RDWR | os.O_CREAT) -> int:
    """A file descriptor of ``path`` opened with ``flags``, never through a symbolic link;
    ArmcalError when it is a link, not a regular file, or has more than one hard link."""
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_CLOEXEC | os.O_NONBLOCK, 0o666)
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise ArmcalError(f"{path}: is a symbolic link; armcal never writes through a "
                              "link inside a run folder (it makes none there): remove it, or "
                              "use a new folder") from None
        raise output_error(path, e) from None
    st = os.fstat(fd)
    problem = None
    if not stat.S_ISREG(st.st_mode):
        problem = f"is {file_kind(st.st_mode)}, not a regular file armcal wrote"
    elif st.st_nlink > 1:
        problem = (f"has {st.st_nlink} hard links; armcal writes in place only into a run "
                   "folder's own files (another name would change too)")
    if problem:
        os.close(fd)
        raise ArmcalError(f"{path}: {problem}")
    os.set_blocking(fd, True)
    return fd


def read_fd(fd: int, path: Path) -> bytes:
    """The whole content of the open file ``fd`` (named ``path``), within the size limit of
    a results file (``calib.io.inputs.LIMITS_MIB``)."""
    limit = limit_bytes("results")
    size = os.fstat(fd).st_size
    if size > limit:
        raise ArmcalError(f"{path}: {size / MIB:.1f} MiB is more than the {limit / MIB:g} MiB "
                          f"accepted for a results file (set {LIMIT_ENV} to raise the limit)")
    chunks, pos = [], 0
    while pos <= size:
        chunk = os.pread(fd, size + 1 - pos, pos)
        if not chunk:
            break
        chunks.append(chunk)
        pos += len(chunk)
    return b"".join(chunks)


def _finite(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise ValueError(f"{text} is not a finite number")
    return v


def _no_constant(name: str):
    raise ValueError(f"{name} is not a finite number")


def loads_finite(line: str) -> object:
    """JSON with finite numbers only (NaN, Infinity and overflowing literals refused)."""
    return json.loads(line, parse_float=_finite, parse_constant=_no_constant)


def parse_lines(data: bytes, path, first_key: str, kind: str = "results"
                ) -> tuple[list[tuple[int, dict]], int]:
    """([(line number, object)] of the complete lines, length of the intact part [bytes]).

    A complete line (with its newline) that is not a JSON object of finite numbers raises
    ArmcalError naming the line. The tail is torn when it has no newline (each line is one
    write ending in its newline): it is left out if it begins like a line armcal writes
    (``{"first_key": ``), else refused."""
    text = decode_text(data, str(path), kind)
    lines = text.split("\n")
    head = f'{{"{first_key}": '
    out = []
    pos = end = len(codecs.BOM_UTF8) if data.startswith(codecs.BOM_UTF8) else 0
    for i, line in enumerate(lines):
        pos += len(line.encode("utf-8")) + 1  # offset after this line's newline
        if not line.strip():
            end = min(pos, len(data))
            continue
        where = f"{path}: line {i + 1}"
        torn = i == len(lines) - 1  # no newline after it: a killed run's last write
        try:
            rec = loads_finite(line)
        except (ValueError, RecursionError) as e:
            if not torn:  # a whole line (armcal writes each with its newline) is damaged
                raise ArmcalError(f"{where}: not valid JSON ({type(e).__name__}: "
                                  f"{str(e)[:80]})") from None
        if torn:
            if not (line.startswith(head) or head.startswith(line)):
                raise ArmcalError(f"{where}: not a line armcal wrote (its lines begin "
                                  f"{head}...): the file was edited or is not armcal's")
            break  # the torn last line of a killed run
        if not isinstance(rec, dict):
            raise ArmcalError(f"{where}: expected a JSON object")
        out.append((i + 1, rec))
        end = pos
    return out, end


class AppendLog:
    """An append-only JSON-lines file of a run that holds the folder's lock (see the module
    docstring). ``parse(data) -> (entries, intact length)`` reads its content."""

    def __init__(self, path: Path, parse: Callable[[bytes], tuple[list, int]]):
        self.path = Path(path)
        self.fd = open_own_file(self.path)
        try:
            self.entries, self.end = parse(read_fd(self.fd, self.path))
            if self.end < os.fstat(self.fd).st_size:
                os.ftruncate(self.fd, self.end)
                os.fsync(self.fd)
            os.lseek(self.fd, self.end, os.SEEK_SET)
        except BaseException as e:
            os.close(self.fd)
            if isinstance(e, OSError):
                raise output_error(self.path, e) from None
            raise

    def append_lines(self, objects: list[dict], what: str) -> None:
        """Append one line per object in one write, then fsync; on failure the partial
        write is truncated away and OutputError raised (``what`` names the lines)."""
        text = "".join(json.dumps(o, allow_nan=False) + "\n" for o in objects)
        data = memoryview(text.encode("utf-8"))
        try:
            while data:
                data = data[os.write(self.fd, data):]
            os.fsync(self.fd)
        except OSError as e:
            try:  # undo the partial write; the lines before it stay as they were
                os.ftruncate(self.fd, self.end)
                os.lseek(self.fd, self.end, os.SEEK_SET)
            except OSError:
                pass
            raise OutputError(f"{self.path}: cannot append {what} ({e.strerror or e})",
                              e.errno) from None
        self.end = os.lseek(self.fd, 0, os.SEEK_CUR)

    def close(self) -> None:
        os.close(self.fd)
