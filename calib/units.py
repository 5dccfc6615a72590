"""Units at the boundary: files and the CLI carry the unit in the name, the code is SI.

The joint vector q = (d0, theta1, theta2, theta3): d0 the column travel, thetas the revolute
joints. In files: ``d0_mm`` and ``theta*_rad``; inside: [m] and [rad].
"""

from __future__ import annotations

import numpy as np

#: one arcsecond [rad]
ARCSEC = np.pi / (180 * 3600)

#: file units per SI unit, per joint (d0: 1000 mm per m; thetas: rad per rad). Both
#: conversions use this exact factor (x * 1000 and x / 1000 are correctly rounded), so a
#: round trip differs from the input by at most the last bit.
JOINT_FILE_PER_SI = np.array([1e3, 1.0, 1.0, 1.0])
JOINT_FILE_PER_SI.setflags(write=False)


def joints_from_file(values, factors=JOINT_FILE_PER_SI) -> np.ndarray:
    """Joints (..., n) in file units (mm, rad) -> SI (m, rad); ``factors`` (n,): file units
    per SI unit of each column (default the 1P3R arm's)."""
    return np.asarray(values, dtype=float) / factors


def joints_to_file(joints, factors=JOINT_FILE_PER_SI) -> np.ndarray:
    """Joints (..., n) in SI (m, rad) -> file units (mm, rad)."""
    return np.asarray(joints, dtype=float) * factors
