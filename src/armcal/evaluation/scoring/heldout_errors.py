"""The per-point held-out errors of one suite case: ``DIR/heldout/<case_id>.csv``.

Written by the scoring of every case (:func:`armcal.evaluation.scoring.case.score_case`) and
read by the reports' workspace error maps (:mod:`armcal.evaluation.reports.pictures`);
columns in docs/pictures.md.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import atomic_write_text
from armcal.calib.io.joints import JOINT_COLUMNS
from armcal.calib.io.table import fmt, read_table
from armcal.calib.problem.geometry import rigid_align
from armcal.calib.units import joints_from_file, joints_to_file

TRUE_COLS = ("true_x_mm", "true_y_mm", "true_z_mm")
PRED_COLS = ("pred_x_mm", "pred_y_mm", "pred_z_mm")
ERR_COLS = ("err_x_um", "err_y_um", "err_z_um", "err_um")
HELDOUT_COLUMNS = JOINT_COLUMNS + TRUE_COLS + PRED_COLS + ERR_COLS


def heldout_path(directory, case_id: str) -> Path:
    """``DIR/heldout/<case_id>.csv``: where a suite keeps one case's held-out errors."""
    if not case_id or "/" in case_id or case_id.startswith("."):
        raise ArmcalError(f"case id {case_id!r}: not usable as a file name")
    return Path(directory) / "heldout" / f"{case_id}.csv"


def write_heldout_csv(path, joints, true_tips, predicted_tips) -> float:
    """Write one case's per-point held-out errors; returns their RMS [m].

    joints (N, 4) SI readings; true_tips, predicted_tips (N, 3) [m] (predicted: the model's
    tips in its own base frame). The predictions are written after the best rigid alignment
    onto the true tips (:func:`calib.problem.geometry.rigid_align`), the same alignment as
    ``heldout_rms_um``, so the RMS of ``err_um`` is that metric.
    """
    joints, true_tips = np.asarray(joints, float), np.asarray(true_tips, float)
    R, t = rigid_align(np.asarray(predicted_tips, float), true_tips)
    pred = np.asarray(predicted_tips, float) @ R.T + t
    err = pred - true_tips
    norm = np.linalg.norm(err, axis=1)
    rows = [",".join(HELDOUT_COLUMNS)]
    for i in range(len(joints)):
        vals = [*joints_to_file(joints[i]), *(true_tips[i] * 1e3), *(pred[i] * 1e3),
                *(err[i] * 1e6), norm[i] * 1e6]
        rows.append(",".join(fmt(v) for v in vals))
    atomic_write_text(path, "\n".join(rows) + "\n")
    return float(np.sqrt(np.mean(norm**2)))


def read_heldout_csv(path) -> dict:
    """{'joints' (N, 4) SI, 'true' (N, 3) [m], 'pred' (N, 3) [m], 'err' (N,) [m]}."""
    vals = read_table(path, HELDOUT_COLUMNS, HELDOUT_COLUMNS)[1]
    return {"joints": joints_from_file(vals[:, :4]), "true": vals[:, 4:7] * 1e-3,
            "pred": vals[:, 7:10] * 1e-3, "err": vals[:, 13] * 1e-6}
