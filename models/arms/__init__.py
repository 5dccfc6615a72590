"""Arm files in, :class:`armcal.calib.kinematics.arm.ArmDescription` out: URDF, MJCF, TOML.

:func:`load_arm` picks the reader by the file's suffix (``.urdf``; ``.xml``/``.mjcf``;
``.toml``). docs/arms.md says what each reads and refuses.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from armcal.calib.errors import ArmcalError
from armcal.calib.kinematics.arm import ArmDescription

SUFFIXES = {".urdf": "urdf", ".xml": "mjcf", ".mjcf": "mjcf", ".toml": "toml"}
DATA = Path(__file__).resolve().parents[1] / "data"
#: the built-in arms (files in models/data): the paper's 1P3R and the general arms
BUILTIN_ARMS = ("paper_arm", "aacmm7", "aacmm6", "ur5e", "panda")


def builtin_arm_file(name: str) -> Path | None:
    """The file of the built-in arm ``name`` (None: not a built-in name)."""
    if name not in BUILTIN_ARMS:
        return None
    return next(DATA / f"{name}{s}" for s in SUFFIXES if (DATA / f"{name}{s}").is_file())


def load_arm(path, tool_link: str | None = None) -> ArmDescription:
    """The arm described by ``path`` (URDF, MJCF or armcal TOML, or a built-in arm's name),
    chain to ``tool_link``."""
    builtin = builtin_arm_file(str(path)) if not Path(path).suffix else None
    if builtin is not None and not Path(path).exists():
        return replace(load_arm(builtin, tool_link), source=str(path))
    kind = SUFFIXES.get(Path(path).suffix.lower())
    if kind is None:
        raise ArmcalError(f"{path}: unknown arm file type; expected .urdf, .xml/.mjcf (MJCF) "
                          f"or .toml, or a built-in arm: {', '.join(BUILTIN_ARMS)}")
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
