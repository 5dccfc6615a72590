"""A run folder read back (``armcal report``, ``armcal demo``), checked like a resume checks it.

:func:`read_run` gives the manifest and the result records only when every line belongs to
the suite of ``suite.json`` (``results.check_bound``: no line of another run, no case the
suite lacks, finite numbers), and :class:`RunFolder` hands out the paths of the files the
caller reads after checking each against ``checksums.jsonl`` (an edited held-out file or
dataset is refused, naming it). A folder an older armcal wrote (``suite.json`` format 1 or 2:
no suite hash, no checksums) is read with one warning saying what cannot be checked.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from armcal.calib.errors import ArmcalError
from armcal.calib.io.inputs import read_bytes
from armcal.evaluation.runs.checksums import NAME as CHECKSUMS
from armcal.evaluation.runs.checksums import read_checksums, verify
from armcal.evaluation.runs.results import (
    check_bound,
    is_bound,
    parse_result_lines,
    read_manifest,
)


class RunFolder:
    """A run folder whose files are checked before they are read (:meth:`checked`)."""

    def __init__(self, folder: Path, checksums: dict | None):
        self.folder = Path(folder)
        self.checksums = checksums

    def checked(self, path: Path) -> Path:
        """``path`` (inside the folder), after checking it against checksums.jsonl (folders
        of an older armcal: unchecked)."""
        if self.checksums is not None:
            verify(self.folder, Path(path).relative_to(self.folder).as_posix(), self.checksums)
        return Path(path)


def read_run(folder: str | Path) -> tuple[dict, list[dict], RunFolder]:
    """(manifest, records, RunFolder) of a run folder, checked (see the module docstring);
    ArmcalError naming the file and line otherwise."""
    d = Path(folder)
    rpath = d / "results.jsonl"
    if not rpath.exists():
        raise ArmcalError(f"{d}: no results.jsonl (run `armcal suite run` first)")
    lines = parse_result_lines(read_bytes(rpath, "results"), rpath)[0]
    if not (d / "suite.json").exists():
        raise ArmcalError(f"{d}: no suite.json: armcal cannot tell which suite made "
                          "results.jsonl, so it reports none")
    manifest = read_manifest(d)
    check_bound(lines, manifest, rpath)
    if is_bound(manifest):
        checksums = read_checksums(d)
        if checksums is None:
            raise ArmcalError(f"{d}: no {CHECKSUMS}: the run's files cannot be checked "
                              "(removed?)")
    else:
        checksums = None
        warnings.warn(f"{d / 'suite.json'}: format {manifest.get('format', 1)}, written by "
                      "an older armcal: results are checked against its cases, but the "
                      "folder's files carry no checksums and are read unchecked",
                      stacklevel=2)
    return manifest, [rec for _, rec in lines], RunFolder(d, checksums)
