"""Arm files in, :class:`armcal.calib.kinematics.arm.ArmDescription` out: URDF, MJCF, TOML.

:func:`load_arm` picks the reader by the file's suffix (``.urdf``; ``.xml``/``.mjcf``;
``.toml``). docs/arms.md says what each reads and refuses.
"""

from __future__ import annotations

from pathlib import Path

from armcal.calib.errors import ArmcalError
from armcal.calib.kinematics.arm import ArmDescription

SUFFIXES = {".urdf": "urdf", ".xml": "mjcf", ".mjcf": "mjcf", ".toml": "toml"}


def load_arm(path, tool_link: str | None = None) -> ArmDescription:
    """The arm described by ``path`` (URDF, MJCF or armcal TOML), chain to ``tool_link``."""
    kind = SUFFIXES.get(Path(path).suffix.lower())
    if kind is None:
        raise ArmcalError(f"{path}: unknown arm file type; expected .urdf, .xml/.mjcf (MJCF) "
                          "or .toml")
    if not Path(path).exists():
        raise ArmcalError(f"{path}: no such file")
    if kind == "urdf":
        from .urdf import read_urdf_arm

        return read_urdf_arm(path, tool_link)
    if kind == "mjcf":
        from .mjcf import read_mjcf_arm

        return read_mjcf_arm(path, tool_link)
    from .toml import read_toml_arm

    return read_toml_arm(path, tool_link)
