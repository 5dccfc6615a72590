"""The files a suite run leaves: ``results.jsonl`` (one result line per case) and
``suite.json`` (the manifest), read and written so that no accepted line is ever lost and no
line of another run is ever adopted.

* :func:`read_results` / :func:`parse_results`: every complete line must be a valid record
  (:func:`check_record`: the types report and resume rely on; finite numbers) and each case
  appear once; only a torn last line (a killed run) is ignored.
* :func:`check_bound`: every line is one of the suite's cases (same dataset key, model,
  method, seed, variant) with the manifest's ``suite_hash``.
* :class:`ResultsFile`: the run's append handle (``jsonlines.AppendLog``).
* :func:`read_manifest`: ``suite.json`` of format 3 (compact, with its :func:`suite_hash`),
  2 (compact, before the hash) or 1 (full cases).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import OutputError, atomic_write_text
from armcal.calib.io.inputs import parse_json, read_bytes, read_text
from armcal.evaluation.runs import provenance
from armcal.evaluation.runs.jsonlines import AppendLog, parse_lines

_STR_FIELDS = ("dataset_key", "model", "method", "calib_status", "suite_hash",
               *provenance.LINE_FIELDS)
_INT_FIELDS = ("seed", "n_touches", "iterations", "evaluations", "rank", "n_unknowns")
_NUMBER_SUFFIXES = ("_um", "_seconds", "_ratio")
_NUMBER_FIELDS = ("param_error_id",)


def check_record(rec: object, where: str) -> dict:
    """One result line, checked: the types every reader (report, resume) relies on."""
    if not isinstance(rec, dict):
        raise ArmcalError(f"{where}: expected a JSON object")
    cid = rec.get("case_id")
    if not isinstance(cid, str) or not cid:
        raise ArmcalError(f"{where}: case_id: expected a non-empty string")
    if rec.get("status") not in ("ok", "failed"):
        raise ArmcalError(f"{where}: status: expected \"ok\" or \"failed\", "
                          f"got {rec.get('status')!r}")
    for k in ("model", "method"):
        if not isinstance(rec.get(k), str):
            raise ArmcalError(f"{where}: {k}: expected a string")
    for k, v in rec.items():
        bad = (k in _STR_FIELDS and not isinstance(v, str)) or \
            (k in ("variant", "error") and not isinstance(v, str | None)) or \
            (k in _INT_FIELDS and (isinstance(v, bool) or not isinstance(v, int | None))) or \
            (k == "axes" and not isinstance(v, dict)) or \
            (k == "history" and not _is_history(v)) or \
            ((k.endswith(_NUMBER_SUFFIXES) or k in _NUMBER_FIELDS) and not _is_number(v) and
             not (isinstance(v, dict) and all(_is_number(x) for x in v.values())))
        if bad:
            raise ArmcalError(f"{where}: field {k}: unexpected value {str(v)[:60]!r}")
    return rec


def _is_number(v) -> bool:
    """A number or None (a metric that could not be computed)."""
    return v is None or (isinstance(v, int | float) and not isinstance(v, bool))


def _is_history(v) -> bool:
    return isinstance(v, list) and all(
        isinstance(p, list) and len(p) == 2 and
        all(isinstance(x, int | float) and not isinstance(x, bool) for x in p) for p in v)


def parse_result_lines(data: bytes, path) -> tuple[list[tuple[int, dict]], int]:
    """([(line number, record)], length of the intact part [bytes]) of a results.jsonl
    content: every complete line a valid record (:func:`check_record`, finite numbers), each
    case once; a torn tail of a killed run is left out (``jsonlines.parse_lines``)."""
    lines, end = parse_lines(data, path, "case_id")
    seen: dict[str, int] = {}
    for n, rec in lines:
        check_record(rec, f"{path}: line {n}")
        if rec["case_id"] in seen:
            raise ArmcalError(f"{path}: line {n}: case {rec['case_id']} is already recorded on "
                              f"line {seen[rec['case_id']]}")
        seen[rec["case_id"]] = n
    return lines, end


def parse_results(data: bytes, path) -> tuple[list[dict], int]:
    """(records, length of the intact part [bytes]): :func:`parse_result_lines` without
    the line numbers."""
    lines, end = parse_result_lines(data, path)
    return [rec for _, rec in lines], end


def read_results(path: Path) -> list[dict]:
    """The complete, valid result lines of ``path`` (a torn tail is dropped); a damaged
    earlier line, a bad record or a duplicate case raises ArmcalError naming the line."""
    path = Path(path)
    if not path.exists():
        return []
    return parse_results(read_bytes(path, "results"), path)[0]


def check_bound(lines: list[tuple[int, dict]], manifest: dict, path) -> None:
    """Every result line belongs to the suite of ``manifest`` (suite.json): its case is one
    of the suite's, with the same dataset key, model, method, seed and variant, and (format
    3) the line's ``suite_hash`` is the manifest's. Else ArmcalError naming the line: results
    of another run are never adopted."""
    cases = {c["case_id"]: c for c in manifest["cases"]}
    want = manifest.get("suite_hash")
    for n, rec in lines:
        where, cid = f"{path}: line {n}: case {rec['case_id']}", rec["case_id"]
        entry = cases.get(cid)
        if entry is None:
            raise ArmcalError(f"{where} is not a case of the suite in suite.json "
                              f"({manifest.get('suite')!r}, {len(cases)} cases): a line of "
                              "another run")
        for k in ("dataset_key", "model", "method", "seed", "variant"):
            if k in entry and rec.get(k) != entry[k]:
                raise ArmcalError(f"{where}: {k} {rec.get(k)!r} is not suite.json's "
                                  f"{entry[k]!r}: a line of another suite")
        if want is not None and rec.get("suite_hash") != want:
            raise ArmcalError(f"{where}: suite_hash {rec.get('suite_hash')!r} is not "
                              f"suite.json's {want!r}: a line of another suite (same case id)")


class ResultsFile:
    """``DIR/results.jsonl`` of a run that holds the folder's lock (``jsonlines.AppendLog``:
    never through a link, a torn tail cut in place, one ``write`` + ``fsync`` per line, a
    failed append undone with :class:`OutputError`: no accepted line is ever lost).

    With ``manifest`` (the run's suite.json) every line read must belong to it
    (:func:`check_bound`) and every appended line carries its ``suite_hash``. With
    ``retry_failed`` the failed cases' lines are dropped (the file rewritten whole, then
    reopened), so that they run again."""

    def __init__(self, path: Path, manifest: dict | None = None, retry_failed: bool = False):
        self.path = Path(path)
        self.suite_hash = (manifest or {}).get("suite_hash")
        self.log = AppendLog(self.path, lambda data: parse_result_lines(data, self.path))
        try:
            if manifest is not None:
                check_bound(self.log.entries, manifest, self.path)
            if retry_failed and any(r["status"] != "ok" for _, r in self.log.entries):
                self._drop_failed()
        except BaseException:
            self.log.close()
            raise
        self.records = [rec for _, rec in self.log.entries]

    @property
    def fd(self) -> int:
        return self.log.fd

    def _drop_failed(self) -> None:
        """Rewrite the file without its failed lines (atomically: a crash leaves the old or
        the new file), then reopen it."""
        keep = [r for _, r in self.log.entries if r["status"] == "ok"]
        text = "".join(json.dumps(r, allow_nan=False) + "\n" for r in keep)
        self.log.close()
        atomic_write_text(self.path, text)
        self.log = AppendLog(self.path, lambda data: parse_result_lines(data, self.path))

    def append(self, rec: dict) -> None:
        """Record one case (with the run's ``suite_hash``); OutputError when it cannot."""
        rec = {**rec, **provenance.line_fields()}
        if self.suite_hash is not None:
            rec = {**rec, "suite_hash": self.suite_hash}
        try:
            self.log.append_lines([rec], "a result")
        except OutputError as e:
            raise OutputError(f"{e}; the {len(self.records)} result line(s) before it are "
                              "kept: fix the cause, then run again with --resume",
                              e.errno) from None
        self.records.append(rec)

    def close(self) -> None:
        self.log.close()


#: what a suite's results depend on: the suite hash covers these manifest keys
HASHED_KEYS = ("format", "base_scenario", "variants", "variant_bases", "calibrate", "score",
               "cases")
#: the first manifest format whose suite.json and result lines carry the suite hash (and
#: whose folder has checksums.jsonl)
BOUND_FORMAT = 3


def suite_hash(manifest: dict) -> str:
    """The suite's identity: SHA-256 (first 16 hex digits, like a dataset key) of the
    canonical JSON of the manifest's :data:`HASHED_KEYS` (not its name, description or
    source path, which do not change a result)."""
    body = {k: manifest.get(k) for k in HASHED_KEYS}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def with_suite_hash(manifest: dict) -> dict:
    """``manifest`` (JSON-normalised) with its ``suite_hash``."""
    m = json.loads(json.dumps(manifest, allow_nan=False))
    m["suite_hash"] = suite_hash(m)
    return m


def read_manifest(folder: Path) -> dict:
    """``DIR/suite.json`` (format 3 with its suite hash, 2 compact, 1 with full cases),
    checked enough for resume and report: an object with a ``cases`` array of objects with
    ``case_id``; format 3 must match its own ``suite_hash`` (else it was edited)."""
    path = Path(folder) / "suite.json"
    m = parse_json(read_text(path, "JSON"), str(path))
    if not isinstance(m, dict) or not isinstance(m.get("cases"), list) or not all(
            isinstance(c, dict) and isinstance(c.get("case_id"), str) for c in m["cases"]):
        raise ArmcalError(f"{path}: not a suite manifest (expected an object with a 'cases' "
                          "array of objects with case_id)")
    fmt = m.get("format", 1)
    if isinstance(fmt, int) and not isinstance(fmt, bool) and fmt >= BOUND_FORMAT:
        if m.get("suite_hash") != suite_hash(m):
            raise ArmcalError(f"{path}: does not match its suite_hash "
                              f"{m.get('suite_hash')!r}: the file was edited or damaged")
    elif "suite_hash" in m:
        raise ArmcalError(f"{path}: format {fmt!r} with a suite_hash: not a manifest armcal "
                          "wrote")
    return m


def is_bound(manifest: dict) -> bool:
    """True for a manifest of format 3 or later (results bound to it, files checksummed)."""
    return "suite_hash" in manifest
