"""The nominal arm as data: paper Table 1 and the derived nominal of every model."""

from __future__ import annotations

import tomllib
from functools import cache
from pathlib import Path

import numpy as np

from armcal.calib import get_model
from armcal.calib.errors import ArmcalError
from armcal.calib.io.inputs import read_text
from armcal.calib.kinematics.parameters import from_file

DATA = Path(__file__).with_name("data")
PAPER_ARM = DATA / "paper_arm.toml"


@cache
def _load(path: str) -> dict:
    """An arm data TOML file, read defensively (``calib.io.inputs``: a regular file of at
    most 4 MiB, UTF-8); ArmcalError naming it when it is not valid TOML."""
    text = read_text(path, "TOML")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ArmcalError(f"{path}: not valid TOML ({e})") from None
    except RecursionError:
        raise ArmcalError(f"{path}: not valid TOML for arm data (nested too deeply)") from None


def nominal_parameters(model: str, path: Path | str = PAPER_ARM) -> np.ndarray:
    """Nominal parameter vector (SI) of ``model`` for the arm described in ``path``."""
    data = _load(str(path))
    m = get_model(model)
    return from_file(m.parameters, data["nominal"][m.name], f"{path}: nominal.{m.name}")


def joint_ranges(path: Path | str = PAPER_ARM) -> np.ndarray:
    """Joint ranges (4, 2) in SI: d0 [m], theta1..3 [rad]."""
    r = _load(str(path))["joint_ranges"]
    return np.array([
        np.array(r["d0_mm"]) / 1e3,
        np.radians(r["theta1_deg"]),
        np.radians(r["theta2_deg"]),
        np.radians(r["theta3_deg"]),
    ])
