"""Joints CSV (predict's input, held-out sets) and tips CSV (predict's output)."""

from __future__ import annotations

import csv
import io
import os

import numpy as np

from ..units import JOINT_FILE_PER_SI, joints_from_file, joints_to_file
from .atomic import atomic_write_text
from .table import fmt, read_table

JOINT_COLUMNS = ("d0_mm", "theta1_rad", "theta2_rad", "theta3_rad")
TRUE_TIP_COLUMNS = ("true_x_mm", "true_y_mm", "true_z_mm")
#: optional load on the probe (base frame) [N]: the probing force a reading was taken under
FORCE_COLUMNS = ("fx_n", "fy_n", "fz_n")


def joint_layout(arm=None) -> tuple[tuple[str, ...], np.ndarray]:
    """(joint columns, file units per SI unit) of ``arm`` (an ArmDescription; None: the 1P3R
    arm, ``d0_mm,theta1_rad,theta2_rad,theta3_rad``)."""
    if arm is None:
        return JOINT_COLUMNS, JOINT_FILE_PER_SI
    return tuple(arm.columns), arm.file_per_si


def read_joints_csv(path: str | os.PathLike, true_tips: bool = False, forces: bool = False,
                    arm=None):
    """Joints CSV (the joint columns of ``arm``, default the 1P3R arm's
    ``d0_mm,theta1_rad,theta2_rad,theta3_rad``) -> (N, n_joints) SI.

    With ``true_tips``, the file must also have ``true_x_mm,true_y_mm,true_z_mm`` (a held-out
    set with known probe centres) and (joints, tips (N, 3) [m]) is returned. With ``forces``
    the force on the probe ``fx_n,fy_n,fz_n`` (base frame [N]) is appended to the returned
    tuple: (N, 3), zeros when the file has no force columns (a reading without load).
    """
    columns, factors = joint_layout(arm)
    n = len(columns)
    cols = (*columns, *(TRUE_TIP_COLUMNS if true_tips else ()))
    _, vals, has_force = read_table(path, cols, cols, optional=FORCE_COLUMNS)
    out = [joints_from_file(vals[:, :n], factors)]
    if true_tips:
        out.append(vals[:, n:n + 3] * 1e-3)
    if forces:
        out.append(vals[:, -3:] if has_force else np.zeros((len(vals), 3)))
    return out[0] if len(out) == 1 else tuple(out)


def write_joints_csv(path, joints: np.ndarray, true_tips: np.ndarray | None = None,
                     forces: np.ndarray | None = None, arm=None) -> None:
    """Joints CSV (17 significant digits); ``true_tips`` (N, 3) [m] adds true_*_mm columns,
    ``forces`` (N, 3) [N] (on the probe, base frame) adds fx_n,fy_n,fz_n."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    columns, factors = joint_layout(arm)
    w.writerow(columns + (TRUE_TIP_COLUMNS if true_tips is not None else ())
               + (FORCE_COLUMNS if forces is not None else ()))
    for i, row in enumerate(joints_to_file(joints, factors)):
        extra = [] if true_tips is None else [fmt(v * 1e3) for v in true_tips[i]]
        extra += [] if forces is None else [fmt(v) for v in forces[i]]
        w.writerow([fmt(v) for v in row] + extra)
    atomic_write_text(path, out.getvalue())


def write_tips_csv(path, tips: np.ndarray, sigma: np.ndarray | None = None) -> None:
    """Tips CSV ``x_mm,y_mm,z_mm`` (+ ``sx_um,sy_um,sz_um``); inputs in SI."""
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    cols = ["x_mm", "y_mm", "z_mm"] + (["sx_um", "sy_um", "sz_um"] if sigma is not None else [])
    w.writerow(cols)
    for i, p in enumerate(np.asarray(tips) * 1e3):
        row = [fmt(v) for v in p]
        if sigma is not None:
            row += [fmt(v) for v in sigma[i] * 1e6]
        w.writerow(row)
    atomic_write_text(path, out.getvalue())
