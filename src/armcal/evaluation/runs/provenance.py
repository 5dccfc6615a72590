"""Which armcal made a run's files: its version and git commit (docs/integrity.md,
'Provenance').

* ``suite.json`` carries ``"armcal": {"version": ..., "commit": ...}`` of the run that wrote
  it. The key is outside the suite hash (``results.HASHED_KEYS``), so an upgrade changes
  neither the hash nor resume; a resumed run keeps the first run's suite.json.
* every result line carries ``armcal_version`` and ``armcal_commit`` of the armcal that
  computed it (the case's metrics are unchanged).
* the commit is ``git rev-parse HEAD`` (12 hex digits) of the checkout armcal runs from
  (an editable install); ``"unknown"`` where there is none (an installed wheel) or git fails.
"""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path

#: the key of suite.json holding the provenance
KEY = "armcal"
#: the fields of a result line holding the provenance
LINE_FIELDS = ("armcal_version", "armcal_commit")
UNKNOWN = "unknown"
#: who made a line or a suite.json that carries no provenance
BEFORE = "an armcal before provenance was recorded"


def _checkout() -> Path | None:
    """The git checkout armcal's source lives in (a folder with .git), or None."""
    here = Path(__file__).resolve()
    for d in here.parents:
        if (d / ".git").exists():
            return d
    return None


@functools.lru_cache(maxsize=1)
def current() -> dict:
    """{"version": armcal's version, "commit": its git commit or "unknown"}."""
    from importlib import metadata

    try:
        version = metadata.version("armcal")
    except metadata.PackageNotFoundError:  # not installed
        version = "0+unknown"
    commit = UNKNOWN
    root = _checkout()
    if root is not None:
        try:
            out = subprocess.run(["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"],
                                 capture_output=True, text=True, timeout=5, check=False)
            if out.returncode == 0 and out.stdout.strip():
                commit = out.stdout.strip()
        except (OSError, subprocess.SubprocessError):
            pass
    return {"version": version, "commit": commit}


def line_fields() -> dict:
    """The provenance fields of a result line."""
    c = current()
    return {"armcal_version": c["version"], "armcal_commit": c["commit"]}


def describe(p: dict) -> str:
    """``armcal 0.1.0 (commit 098d0be4a1b2)``."""
    return f"armcal {p.get('version', UNKNOWN)} (commit {p.get('commit', UNKNOWN)})"


def of_lines(records) -> dict[str, int]:
    """{description: number of result lines} of the armcal versions that made ``records``
    (lines written before provenance was recorded count as :data:`BEFORE`)."""
    out: dict[str, int] = {}
    for r in records:
        d = describe({"version": r["armcal_version"], "commit": r.get("armcal_commit", UNKNOWN)}) \
            if "armcal_version" in r else BEFORE
        out[d] = out.get(d, 0) + 1
    return out


def resume_note(manifest: dict, records) -> str | None:
    """One line when a run resumes results made by another armcal version or commit than
    this one; None when they are all this one's (or there are none)."""
    now = describe(current())
    made = set(of_lines(records))
    if KEY in manifest:
        made.add(describe(manifest[KEY]))
    other = sorted(made - {now})
    if not records or not other:
        return None
    return (f"resuming results made by {', '.join(other)} with {now}: the cases already done "
            "are kept as they were computed")


def provenance_lines(manifest: dict, records) -> list[str]:
    """The report's provenance paragraph."""
    made = manifest.get(KEY)
    lines = ", ".join(f"{n} by {d}" for d, n in sorted(of_lines(records).items()))
    writer = describe(made) if made else BEFORE
    return [f"Provenance: suite.json written by {writer}; result lines: {lines}; this "
            f"report by {describe(current())}."]
