"""Probe CSV: one row per touch, ``artifact`` and the joint columns in chain order.

The 1P3R arm's columns are ``d0_mm,theta1_rad,theta2_rad,theta3_rad``; a general arm's are
``<joint>_rad`` (revolute) / ``<joint>_mm`` (prismatic) (:attr:`calib.kinematics.arm.
ArmDescription.columns`). Optional columns: ``sigma_um`` (every row: the standard deviation
of that touch's residuals, its weight 1 / sigma) and ``meas_x_mm,meas_y_mm,meas_z_mm`` (the
probe position an external instrument measured, in its own frame, on the rows of external
labels; empty elsewhere) and ``time_s`` (every row: the touch's time stamp in seconds, finite
and >= 0, any epoch; the drift diagnostics use it instead of the row order). Other columns
are ignored; a file without the optional columns reads exactly as before.
"""

from __future__ import annotations

import csv
import io
import os

import numpy as np

from ..errors import ArmcalError
from ..units import joints_from_file, joints_to_file
from .atomic import atomic_write_text
from .data import ProbeData
from .joints import joint_layout
from .table import fmt, read_table

SIGMA_COLUMNS = ("sigma_um",)
MEASURED_COLUMNS = ("meas_x_mm", "meas_y_mm", "meas_z_mm")
TIME_COLUMNS = ("time_s",)


def read_probe_csv(path: str | os.PathLike, arm=None) -> ProbeData:
    """Probe CSV of ``arm`` (an ArmDescription; None: the 1P3R arm) -> ProbeData (SI)."""
    columns, factors = joint_layout(arm)
    rows, vals, (has_sigma, has_meas, has_time) = read_table(
        path, ("artifact", *columns), columns,
        optional=(SIGMA_COLUMNS, MEASURED_COLUMNS, TIME_COLUMNS), blank_ok=MEASURED_COLUMNS)
    labels = []
    for i, r in enumerate(rows):
        if not r[0]:
            raise ArmcalError(f"{path}: data row {i + 1}, field artifact: empty label")
        labels.append(r[0])
    n = len(columns)
    sigma = vals[:, n] * 1e-6 if has_sigma else None
    if sigma is not None and not np.all(sigma > 0):
        i = int(np.flatnonzero(~(sigma > 0))[0])
        raise ArmcalError(f"{path}: data row {i + 1}, field sigma_um: expected > 0")
    at = n + has_sigma
    measured = vals[:, at:at + 3] * 1e-3 if has_meas else None
    time_s = vals[:, -1] if has_time else None
    if time_s is not None and not np.all(time_s >= 0):
        i = int(np.flatnonzero(~(time_s >= 0))[0])
        raise ArmcalError(f"{path}: data row {i + 1}, field time_s: expected a time stamp "
                          f">= 0 [s], got {float(time_s[i]):g}")
    return ProbeData(np.array(labels, dtype=object), joints_from_file(vals[:, :n], factors),
                     str(path), sigma, measured, time_s)


def probe_csv_text(data: ProbeData, extra_columns: dict[str, np.ndarray] | None = None,
                   arm=None) -> str:
    """Probe CSV text (17 significant digits); ``extra_columns`` are appended as-is; the
    touches' sigma, time stamps and external measurements, when they have them, too."""
    columns, factors = joint_layout(arm)
    extra_columns = dict(extra_columns or {})
    if data.sigma is not None:
        extra_columns["sigma_um"] = data.sigma * 1e6
    if data.time_s is not None:
        extra_columns["time_s"] = data.time_s
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    meas = [] if data.measured is None else list(MEASURED_COLUMNS)
    w.writerow(["artifact", *columns, *extra_columns, *meas])
    jf = joints_to_file(data.joints, factors)
    for i in range(len(data)):
        m = [] if data.measured is None else [
            "" if not np.isfinite(v) else fmt(v * 1e3) for v in data.measured[i]]
        w.writerow([data.labels[i], *(fmt(v) for v in jf[i]),
                    *(fmt(extra_columns[c][i]) for c in extra_columns), *m])
    return out.getvalue()


def write_probe_csv(path, data: ProbeData, extra_columns=None, arm=None) -> None:
    atomic_write_text(path, probe_csv_text(data, extra_columns, arm))
