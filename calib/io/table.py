"""The strict CSV table reader every CSV format uses, and the float format of every writer."""

from __future__ import annotations

import csv
import io
import math
import os

import numpy as np

from ..errors import ArmcalError
from .inputs import read_text


def fmt(x: float) -> str:
    """A float with 17 significant digits (round-trips exactly)."""
    return repr(float(x)) if math.isfinite(x) else "nan"


def read_table(path: str | os.PathLike, required: tuple[str, ...], numeric: tuple[str, ...],
                optional: tuple[str, ...] = (), blank_ok: tuple[str, ...] = ()):
    """(rows of the ``required`` cells, (N, len(numeric)) floats) of a CSV file, strictly:
    UTF-8 (BOM dropped), unique column names, every row as long as the header, a newline
    after the last row (a file cut mid-number is refused), finite numbers.

    ``optional``: numeric columns that are all present or all absent; when present their
    values follow the ``numeric`` ones. Then (rows, values, present) is returned. Several
    such groups: ``optional`` a tuple of tuples, ``present`` a tuple of bools, their values
    in that order."""
    path = str(path)
    text = read_text(path, "CSV")
    if not text.strip():
        raise ArmcalError(f"{path}: empty file; expected header {','.join(required)}")
    if "\0" in text:
        line = text.count("\n", 0, text.index("\0")) + 1
        raise ArmcalError(f"{path}: line {line}: a NUL byte: not a text CSV file (damaged?)")
    if not text.endswith(("\n", "\r")):
        raise ArmcalError(f"{path}: the last line has no newline: the file may be truncated; "
                          "add a newline if the file is complete")
    reader = csv.reader(io.StringIO(text))
    try:
        header = [h.strip() for h in next(reader)]
        groups = optional if optional and isinstance(optional[0], tuple) else (optional,)
        flags = tuple(_optional_present(path, header, g) for g in groups)
        present = flags if groups is optional else flags[0]
        have = tuple(c for g, f in zip(groups, flags, strict=True) if f for c in g)
        numeric = (*numeric, *have)
        col = _columns(path, header, (*required, *have))
        rows, values = [], []
        for row in reader:
            if not row or all(not c.strip() for c in row):
                continue
            line_no = reader.line_num
            if len(row) != len(header):
                raise ArmcalError(f"{path}: row {line_no}: {len(row)} fields, expected "
                                  f"{len(header)} as in the header (truncated or ragged?)")
            values.append([np.nan if c in blank_ok and not row[col[c]].strip()
                           else _cell_number(path, line_no, c, row[col[c]]) for c in numeric])
            rows.append([row[col[c]].strip() for c in required])
    except csv.Error as e:  # NUL byte, a field longer than csv.field_size_limit(), ...
        raise ArmcalError(f"{path}: row {reader.line_num}: not a readable CSV row ({e})") \
            from None
    if not rows:
        raise ArmcalError(f"{path}: no data rows")
    values = np.array(values, dtype=float)
    return (rows, values, present) if optional else (rows, values)


def _optional_present(path: str, header: list[str], optional: tuple[str, ...]) -> bool:
    """Whether the all-or-none group of ``optional`` columns is in ``header``."""
    have = [c for c in optional if c in header]
    if have and len(have) < len(optional):
        missing = [c for c in optional if c not in have]
        raise ArmcalError(f"{path}: columns {','.join(optional)} go together; missing "
                          f"{','.join(missing)}")
    return bool(have)


def _columns(path: str, header: list[str], required: tuple[str, ...]) -> dict[str, int]:
    """Column index of every required name; a missing or repeated name is refused."""
    seen: dict[str, int] = {}
    for i, h in enumerate(header):
        if h and h in seen:
            raise ArmcalError(f"{path}: column {h!r} appears twice (columns {seen[h] + 1} and "
                              f"{i + 1}): which one is meant is ambiguous")
        seen[h] = i
    missing = [c for c in required if c not in seen]
    if missing:
        raise ArmcalError(
            f"{path}: missing column(s) {', '.join(missing)}; expected header with "
            f"{','.join(required)} (got {','.join(header)[:200]})"
        )
    return {c: seen[c] for c in required}


#: largest magnitude of a value in a CSV column, by unit suffix (1 km, 10^4 rad): beyond
#: any arm, and far from where float arithmetic overflows
MAX_ABS = {"_mm": 1e6, "_rad": 1e4, "_um": 1e9}


def _cell_number(path: str, line_no: int, column: str, cell: str) -> float:
    cell = cell.strip()
    try:
        v = float(cell)
    except ValueError:
        raise ArmcalError(f"{path}: row {line_no}, field {column}: expected a number, "
                          f"got {cell[:40]!r}") from None
    if not math.isfinite(v):
        raise ArmcalError(f"{path}: row {line_no}, field {column}: expected a finite number, "
                          f"got {cell[:40]!r}")
    limit = next((m for suffix, m in MAX_ABS.items() if column.endswith(suffix)), 1e12)
    if abs(v) > limit:
        raise ArmcalError(f"{path}: row {line_no}, field {column}: {cell[:40]} is beyond any "
                          f"arm (|value| <= {limit:g} expected)")
    return v
