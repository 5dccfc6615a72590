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


#: the keys of an arm file's ``[tolerances]`` (one standard deviation each)
TOLERANCE_KEYS = ("frame_angle_deg", "frame_length_mm", "joint_zero_deg", "column_zero_mm",
                  "column_tilt_deg", "column_scale_ppm", "encoder_eccentricity_arcsec",
                  "encoder_graduation_arcsec", "compliance_urad_per_n_m")


def _arm_data_path(arm: Path | str) -> Path:
    return Path(arm) if str(arm).endswith(".toml") else DATA / f"{arm}.toml"


def has_tolerances(arm: Path | str = PAPER_ARM) -> bool:
    """Whether the arm data file (or built-in arm name) has a ``[tolerances]`` table (a URDF
    or MJCF arm has none)."""
    path = _arm_data_path(arm)
    return path.suffix == ".toml" and path.is_file() and "tolerances" in _load(str(path))


def tolerances(arm: Path | str = PAPER_ARM) -> dict:
    """The arm's ``[tolerances]`` {key: value in the key's unit} (one standard deviation:
    how far an arm of this design departs from its nominal before calibration); ``arm``: an
    arm data file or the name of one in ``models/data`` (a scenario's ``arm``)."""
    from armcal.calib.errors import ArmcalError

    path = _arm_data_path(arm)
    t = _load(str(path)).get("tolerances")
    if not isinstance(t, dict):
        raise ArmcalError(f"{path}: no [tolerances] table (keys: {', '.join(TOLERANCE_KEYS)})")
    out = {}
    for k in TOLERANCE_KEYS:
        v = t.get(k)
        if isinstance(v, bool) or not isinstance(v, int | float) or not v > 0:
            raise ArmcalError(f"{path}: tolerances.{k}: expected a positive number, got {v!r}")
        out[k] = float(v)
    unknown = sorted(set(t) - set(TOLERANCE_KEYS))
    if unknown:
        raise ArmcalError(f"{path}: tolerances: unknown key(s) {unknown}; expected "
                          f"{', '.join(TOLERANCE_KEYS)}")
    return out
