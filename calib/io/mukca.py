"""MUKCa ball-in-socket data (platonics-delft/kinematics_calibration) as armcal files.

A unit's folder holds one folder per tool position (a placement of the socket tool on the
table), each with ``hole_0.csv`` and ``hole_1.csv``: headerless CSV, one row per recorded
posture, the arm's joint angles [rad] in chain order, with the ball on the flange resting
in socket 0 or 1 (every row of a file puts the ball centre at the same unknown point). Other
files (``hole_*_pose.csv``, ``comments.txt``) are not read.

Each (position, socket) becomes a fixed-point label ``<position>/hole_<k>``; each position's
two sockets a length of ``socket_distance`` (nominal 50 mm: a 3-D-printed tool, not a
traceable length).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import ArmcalError
from .data import ProbeData
from .inputs import read_text

SOCKETS = ("hole_0", "hole_1")


def _rows(path: Path, n_joints: int) -> np.ndarray:
    """(N, n_joints) of a headerless CSV of joint angles [rad]."""
    text = read_text(path, "CSV")
    out = []
    for i, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != n_joints:
            raise ArmcalError(f"{path}: line {i}: {len(cells)} values, expected {n_joints} "
                              "joint angles [rad] (the arm's joints)")
        try:
            row = [float(c) for c in cells]
        except ValueError:
            raise ArmcalError(f"{path}: line {i}: expected numbers") from None
        if not all(math.isfinite(v) and abs(v) <= 1e4 for v in row):
            raise ArmcalError(f"{path}: line {i}: expected finite angles [rad]")
        out.append(row)
    if not out:
        raise ArmcalError(f"{path}: no rows")
    return np.array(out)


def read_mukca_unit(unit_dir, n_joints: int, socket_distance: float = 0.05):
    """(ProbeData, artifacts dict (the artifacts JSON), positions) of a MUKCa unit folder;
    socket_distance [m]."""
    root = Path(unit_dir)
    if not root.is_dir():
        raise ArmcalError(f"{unit_dir}: not a folder of tool positions")
    positions = sorted(p.name for p in root.iterdir() if p.is_dir())
    positions = [p for p in positions if all((root / p / f"{s}.csv").is_file()
                                             for s in SOCKETS)]
    if not positions:
        raise ArmcalError(f"{unit_dir}: no tool position folder with hole_0.csv and "
                          "hole_1.csv")
    labels, joints = [], []
    for pos in positions:
        for s in SOCKETS:
            q = _rows(root / pos / f"{s}.csv", n_joints)
            joints.append(q)
            labels += [f"{pos}/{s}"] * len(q)
    points = [f"{pos}/{s}" for pos in positions for s in SOCKETS]
    arts = {"points": points,
            "lengths": [{"a": f"{pos}/{SOCKETS[0]}", "b": f"{pos}/{SOCKETS[1]}",
                         "length_mm": socket_distance * 1e3} for pos in positions]}
    data = ProbeData(np.array(labels, dtype=object), np.vstack(joints), str(unit_dir))
    return data, arts, positions


def write_mukca_unit(unit_dir, data: ProbeData, sockets: dict) -> list[str]:
    """Write touches as a MUKCa unit folder (the layout :func:`read_mukca_unit` reads):
    ``sockets`` maps a position name to its two labels (socket 0, socket 1); each label's
    rows of ``data`` (joint angles [rad], chain order) go to ``<position>/hole_<k>.csv``,
    headerless, 17 significant digits. ``unit_dir`` must not exist yet (nothing is
    overwritten). Returns the files written."""
    from .atomic import atomic_write_text

    root = Path(unit_dir)
    if root.exists():
        raise ArmcalError(f"{unit_dir}: exists; the MUKCa unit folder is written afresh")
    written = []
    for pos, labels in sockets.items():
        (root / pos).mkdir(parents=True)
        for s, label in zip(SOCKETS, labels, strict=True):
            q = data.joints[data.labels == label]
            text = "".join(",".join(f"{v:.17g}" for v in row) + "\n" for row in q)
            atomic_write_text(root / pos / f"{s}.csv", text)
            written.append(str(root / pos / f"{s}.csv"))
    return written
