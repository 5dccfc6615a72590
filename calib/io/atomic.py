"""Atomic output: readers see either the old file or the whole new one.

Every file armcal writes goes through :func:`atomic_write_bytes`: a temporary file made with
``O_EXCL`` in the target's folder (never a file someone else made, never through a link),
fsynced, then renamed over the target. A target that is a symbolic link to a regular file is
replaced (the link, not its target); one that is, or links to, something other than a regular
file (a device such as ``/dev/stdout``, a FIFO, a folder) is refused, and so is a path ending
in ``/`` (it names a folder): :func:`target_problem` says why, and ``armcal.cli.checks`` asks
it before any work starts.

Inside :func:`staged_outputs` the renames wait until the block ends without an exception, so
a command that fails half-way leaves none of its outputs behind; :func:`recorded_outputs`
lists what was written (a suite run records the checksums of its tasks' files).
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import os
import stat
import tempfile
from pathlib import Path

from ..errors import ArmcalError


class OutputError(ArmcalError):
    """An output cannot be written (disk full, read-only folder, parent is a file, ...).
    ``errno`` is the operating system's error number, when there is one."""

    def __init__(self, message: str, errno: int | None = None):
        super().__init__(message)
        self.errno = errno


def output_error(path, e: OSError) -> OutputError:
    return OutputError(f"{path}: cannot write ({e.strerror or e})", e.errno)


def file_kind(mode: int) -> str:
    """What a non-regular file is, for messages ("a FIFO", "a character device", ...)."""
    for test, name in ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def _via_proc(path: str) -> bool:
    """True when ``path`` leads into ``/proc`` (``/dev/stdout`` -> ``/proc/self/fd/1``,
    ``/dev/fd/N``): a stream of this process, whatever file or pipe it is open on."""
    if os.path.realpath(os.path.dirname(os.path.abspath(path))).startswith("/proc/"):
        return True
    p = os.path.abspath(path)
    for _ in range(40):  # the symbolic links of the last component, one hop at a time
        if p.startswith("/proc/"):
            return True
        if not os.path.islink(p):
            return False
        p = os.path.normpath(os.path.join(os.path.dirname(p), os.readlink(p)))
    return True  # a loop of links: not a file


def target_problem(path: str | os.PathLike) -> str | None:
    """Why ``path`` cannot be an output file (None when it can): it ends with ``/``, it
    leads to a stream of this process (``/dev/stdout``, ``/dev/fd/1``: even on a regular
    file, replacing that name would replace the system's link), or it exists (directly or
    through a symbolic link) as something other than a regular file."""
    text = os.fspath(path)
    if text.endswith(("/", os.sep)):
        return "ends with '/', so it names a folder; expected a file name"
    if _via_proc(text):
        return ("leads into /proc (a stream of this process such as /dev/stdout, not a "
                "file); armcal replaces its outputs whole, so give a file name")
    try:
        st = os.stat(text)  # follows a link: what the name leads to
    except (FileNotFoundError, NotADirectoryError):
        return None  # new, or a dangling link (replaced); a parent that is a file: the
        # caller's folder check names it
    except OSError as e:
        return f"cannot be checked ({e.strerror or e})"
    if stat.S_ISREG(st.st_mode):
        return None
    via = " (through a symbolic link)" if os.path.islink(text) else ""
    if stat.S_ISDIR(st.st_mode):
        return f"is a folder{via}; expected a file name"
    return (f"is {file_kind(st.st_mode)}{via}, not a regular file; armcal writes its outputs "
            "as regular files only (it replaces them whole, never writes into a device)")


_STAGED: contextvars.ContextVar[list | None] = contextvars.ContextVar("armcal_staged",
                                                                      default=None)
_RECORDED: contextvars.ContextVar[list | None] = contextvars.ContextVar("armcal_recorded",
                                                                        default=None)


@contextlib.contextmanager
def recorded_outputs():
    """Yields the list of the paths :func:`atomic_write_bytes` writes inside this block (in
    order, absolute): how a suite run learns which files a task wrote into its folder."""
    written: list[Path] = []
    token = _RECORDED.set(written)
    try:
        yield written
    finally:
        _RECORDED.reset(token)


@contextlib.contextmanager
def staged_outputs():
    """Inside this block :func:`atomic_write_bytes` leaves each output in its fsynced
    temporary file; the temporaries are renamed over their targets when the block ends
    without an exception, and removed otherwise: nothing half-done is left behind."""
    pending: list[tuple[str, Path]] = []
    token = _STAGED.set(pending)
    try:
        yield
    except BaseException:
        _STAGED.reset(token)
        _discard(pending)
        raise
    _STAGED.reset(token)
    for k, (tmp, path) in enumerate(pending):
        try:
            os.replace(tmp, path)
        except OSError as e:
            _discard(pending[k:])
            raise output_error(path, e) from None


def _discard(pending) -> None:
    for tmp, _ in pending:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see either the old file or the whole new one.
    Any failure (OutputError) leaves the old file, and no temporary file, behind."""
    problem = target_problem(path)
    if problem:
        raise OutputError(f"{os.fspath(path)}: {problem}")
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as e:
        raise output_error(path, e) from None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        pending = _STAGED.get()
        if pending is not None:
            pending.append((tmp, path))
        else:
            os.replace(tmp, path)
        written = _RECORDED.get()
        if written is not None:
            written.append(path.absolute())
    except BaseException as e:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(e, OSError):
            raise output_error(path, e) from None
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def bytes_sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def file_sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
