"""What the CLI checks before any work starts: numeric options and output paths.

* :func:`number` / :func:`integer` are argparse ``type=`` functions with a range: NaN, inf,
  1e308, zero or negative values where they make no sense are refused by argparse (exit 2,
  one line: :class:`OneLineParser`).
* :func:`check_outputs` refuses, before anything is computed, an output that is one of the
  verb's inputs (``os.path.samefile`` when both exist, else the resolved path) or another of
  its outputs, an output that is a folder (or a name ending in ``/``), a device, FIFO or socket
  (``--out /dev/stdout``), and one whose folder is a file or not writable.
"""

from __future__ import annotations

import argparse
import math
import os
import stat
import sys
from pathlib import Path

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import file_kind, target_problem


class OneLineParser(argparse.ArgumentParser):
    """argparse with one-line errors: ``armcal: error: PROG: MESSAGE (PROG --help)``."""

    def error(self, message):
        self.exit(2, f"armcal: error: {self.prog}: {message} (see {self.prog} --help)\n")


def _range_text(lo, hi, lo_open: bool) -> str:
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {lo if isinstance(lo, int) else f'{lo:g}'}")
    if hi is not None:
        parts.append(f"<= {hi if isinstance(hi, int) else f'{hi:g}'}")
    return " and ".join(parts)


def number(lo: float | None = None, hi: float | None = None, lo_open: bool = False):
    """argparse type: a finite float in [lo, hi] (or (lo, hi] with ``lo_open``)."""
    want = f"a finite number {_range_text(lo, hi, lo_open)}".strip()

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        ok = math.isfinite(v) and (lo is None or (v > lo if lo_open else v >= lo)) \
            and (hi is None or v <= hi)
        if not ok:
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}")
        return v

    parse.__name__ = "number"
    return parse


def integer(lo: int | None = None, hi: int | None = None):
    """argparse type: an integer in [lo, hi]."""
    want = f"an integer {_range_text(lo, hi, False)}".strip()

    def parse(text: str) -> int:
        try:
            v = int(text.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}") from None
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}")
        return v

    parse.__name__ = "integer"
    return parse


SEED = integer(0, 2**63 - 1)
WORKERS = integer(1, 256)


def _same(a: str, b: str) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:  # one does not exist (yet): compare where they would be
        return os.path.realpath(a) == os.path.realpath(b)


def _check_writable(name: str, path: str) -> None:
    """An output file ``path`` can be created: not a folder nor a name ending in ``/``, not
    (nor linking to) a device, FIFO or socket (:func:`calib.io.atomic.target_problem`), its
    nearest existing ancestor a folder we may write into."""
    problem = target_problem(path)
    if problem:
        raise ArmcalError(f"{name} {path}: {problem}")
    _check_parent(name, path)


def _check_parent(name: str, path: str) -> None:
    """The nearest existing ancestor of ``path`` is a folder we may write into."""
    folder = Path(path).parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise ArmcalError(f"{name} {path}: {folder} is a file, not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        ro = os.statvfs(folder).f_flag & os.ST_RDONLY
        raise ArmcalError(f"{name} {path}: cannot write into {folder} "
                          f"({'Read-only file system' if ro else 'Permission denied'})")


def check_outputs(inputs: dict[str, str | None], outputs: dict[str, str | None]) -> None:
    """Refuse an output equal to an input or to another output, or that cannot be written.
    ``inputs`` / ``outputs``: {option name: path or None}."""
    outs = [(n, str(p)) for n, p in outputs.items() if p is not None and str(p) != ""]
    ins = [(n, str(p)) for n, p in inputs.items() if p is not None]
    for k, (name, path) in enumerate(outs):
        for in_name, in_path in ins:
            if _same(path, in_path):
                raise ArmcalError(f"{name} {path}: is the input {in_name} {in_path}; armcal "
                                  "never writes over its inputs: choose another output")
        for other_name, other in outs[:k]:
            if _same(path, other):
                raise ArmcalError(f"{name} {path}: is also {other_name}: give two different "
                                  "outputs")
        _check_writable(name, path)


def check_output_folder(name: str, path: str) -> None:
    """An output folder: not an existing file, inside something we can create it in."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        mode = p.stat().st_mode
        kind = "a file" if stat.S_ISREG(mode) else file_kind(mode)
        raise ArmcalError(f"{name} {path}: is {kind}; expected a folder")
    if not p.exists():
        _check_parent(name, path)


def print_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """``warnings.showwarning`` for the CLI: one line, ``armcal: warning: MESSAGE``."""
    print(f"armcal: warning: {message}", file=file or sys.stderr)
