"""Named kinematic parameters mapped to one flat vector.

Internal values are SI: angles in [rad], lengths in [m], ratios dimensionless, compliances in
[rad/(N m)]. Files use the unit in the key name (``alpha_rad``, ``dx_mm``, ``scale_ppm``,
``a1_arcsec``, ``bend_a_urad_per_n_m``); :func:`to_file` / :func:`from_file` (the geometric
``parameters`` list of joint objects) and :func:`terms_to_file` / :func:`terms_from_file` (the
``terms`` object of non-geometric error terms) are the only conversions.
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass

import numpy as np

from ..errors import ArmcalError, finite_number
from ..units import ARCSEC

#: kind -> (file unit suffix, factor file/SI, column scale [SI per Jacobian column unit])
UNITS = {
    "angle": ("_rad", 1.0, 1e-3),  # columns per mrad
    "length": ("_mm", 1e3, 1e-3),  # columns per mm
    "ratio": ("_ppm", 1e6, 1e-3),  # columns per 1e-3 (0.3 mm over a 0.3 m column stroke)
    "fine_angle": ("_arcsec", 1.0 / ARCSEC, 1e-3),  # encoder harmonics; columns per mrad
    "compliance": ("_urad_per_n_m", 1e6, 1e-4),  # [rad/(N m)]; columns per 100 urad/(N m)
    "deflection": ("_urad", 1e6, 1e-4),  # small angles of error terms; columns per 100 urad
}


@dataclass(frozen=True)
class Parameter:
    """One scalar parameter of a kinematic model.

    name: unique name used on the command line, e.g. ``alpha_1``, ``dx_0`` or
    ``encoder.theta1.a1``.
    joint: index of the joint object (0..3) it is stored under in a calibration file's
    ``parameters`` (geometric parameters); -1 for a term parameter.
    key: key in that object, with the unit suffix (e.g. ``alpha_rad``, ``a1_arcsec``).
    kind: ``angle`` | ``length`` | ``ratio`` | ``fine_angle`` | ``compliance``.
    group: empty for a geometric parameter; for a term parameter the path of its object in
    the file's ``terms`` (e.g. ``("encoder", "theta1")``).
    """

    name: str
    joint: int
    key: str
    kind: str
    group: tuple[str, ...] = ()

    def __post_init__(self):
        if self.kind not in UNITS:
            raise ValueError(f"unknown parameter kind {self.kind!r}")
        if not self.key.endswith(UNITS[self.kind][0]):
            raise ValueError(f"key {self.key!r} must end with {UNITS[self.kind][0]}")

    @property
    def is_term(self) -> bool:
        return bool(self.group)

    @property
    def file_factor(self) -> float:
        return UNITS[self.kind][1]

    @property
    def column_scale(self) -> float:
        return UNITS[self.kind][2]


def select(parameters: tuple[Parameter, ...], patterns: str | list[str] | None) -> np.ndarray:
    """Boolean mask of parameters matching comma-separated names or glob patterns.

    ``"alpha_1,dz_*"`` selects ``alpha_1`` and every ``dz_i``. Raises ArmcalError naming an
    unknown name, listing the valid ones.
    """
    names = [p.name for p in parameters]
    mask = np.zeros(len(names), dtype=bool)
    if patterns is None:
        return mask
    if isinstance(patterns, str):
        patterns = [s for s in patterns.split(",")]
    for pat in (s.strip() for s in patterns):
        if not pat:
            continue
        hits = [i for i, n in enumerate(names) if fnmatch.fnmatchcase(n, pat)]
        if not hits:
            raise ArmcalError(
                f"unknown parameter name {pat!r}; expected one of: {', '.join(names)}"
            )
        mask[hits] = True
    return mask


def to_file(parameters: tuple[Parameter, ...], x: np.ndarray, n_joints: int = 4) -> list[dict]:
    """Flat SI vector -> list of joint objects with unit-suffixed keys (file units)."""
    x = np.asarray(x, dtype=float)
    out: list[dict] = [{} for _ in range(n_joints)]
    for p, v in zip(parameters, x, strict=True):
        out[p.joint][p.key] = float(v * p.file_factor)
    return out


def from_file(parameters: tuple[Parameter, ...], joints: object, source: str) -> np.ndarray:
    """List of joint objects (file units) -> flat SI vector; every key must be present."""
    n_joints = 1 + max(p.joint for p in parameters)
    if not isinstance(joints, list) or len(joints) != n_joints:
        raise ArmcalError(f"{source}: 'parameters' must be a list of {n_joints} joint objects")
    expected = [set() for _ in range(n_joints)]
    for p in parameters:
        expected[p.joint].add(p.key)
    for j, obj in enumerate(joints):
        if not isinstance(obj, dict):
            raise ArmcalError(f"{source}: parameters[{j}] must be an object")
        extra = set(obj) - expected[j]
        if extra:
            raise ArmcalError(
                f"{source}: parameters[{j}] has unknown key(s) {sorted(extra)}; "
                f"expected {sorted(expected[j])}"
            )
    x = np.empty(len(parameters))
    for i, p in enumerate(parameters):
        obj = joints[p.joint]
        if p.key not in obj:
            raise ArmcalError(f"{source}: parameters[{p.joint}] lacks {p.key!r}")
        v = finite_number(obj[p.key], f"{source}: parameters[{p.joint}].{p.key}")
        x[i] = v / p.file_factor
    return x


def to_file_named(parameters: tuple[Parameter, ...], x: np.ndarray, groups) -> dict:
    """Flat SI vector -> {group name: {key: value}} (file units): a general arm's
    parameters, one object per joint (by name) and ``tool``."""
    out: dict = {g: {} for g in groups}
    for p, v in zip(parameters, np.asarray(x, dtype=float), strict=True):
        out[groups[p.joint]][p.key] = float(v * p.file_factor)
    return out


def from_file_named(parameters: tuple[Parameter, ...], obj: object, groups,
                    source: str) -> np.ndarray:
    """{group name: {key: value}} (file units) -> flat SI vector; every group and key must be
    present and no other."""
    if not isinstance(obj, dict):
        raise ArmcalError(f"{source}: 'parameters' must be an object with one object per "
                          f"joint: {', '.join(groups)}")
    extra = sorted(set(obj) - set(groups))
    missing = [g for g in groups if g not in obj]
    if extra or missing:
        raise ArmcalError(f"{source}: parameters: expected the objects {', '.join(groups)}"
                          + (f"; unknown {extra}" if extra else "")
                          + (f"; missing {missing}" if missing else ""))
    expected: dict = {g: set() for g in groups}
    for p in parameters:
        expected[groups[p.joint]].add(p.key)
    x = np.empty(len(parameters))
    for g in groups:
        if not isinstance(obj[g], dict) or set(obj[g]) != expected[g]:
            got = sorted(obj[g]) if isinstance(obj[g], dict) else obj[g]
            raise ArmcalError(f"{source}: parameters.{g}: expected the keys "
                              f"{sorted(expected[g])}, got {got}")
    for i, p in enumerate(parameters):
        g = groups[p.joint]
        x[i] = finite_number(obj[g][p.key], f"{source}: parameters.{g}.{p.key}") / p.file_factor
    return x


def terms_to_file(parameters: tuple[Parameter, ...], x: np.ndarray) -> dict:
    """Term parameters and their SI values -> nested ``terms`` object (file units)."""
    out: dict = {}
    for p, v in zip(parameters, np.asarray(x, dtype=float), strict=True):
        node = out
        for g in p.group:
            node = node.setdefault(g, {})
        node[p.key] = float(v * p.file_factor)
    return out


def terms_from_file(parameters: tuple[Parameter, ...], terms: object, source: str) -> np.ndarray:
    """``terms`` object (file units) -> SI values of ``parameters``; every key must be present
    and no unknown key may be."""
    if not isinstance(terms, dict):
        raise ArmcalError(f"{source}: 'terms' must be an object")
    expected: dict = {}
    for p in parameters:
        expected.setdefault(p.group, set()).add(p.key)
    x = np.empty(len(parameters))
    for i, p in enumerate(parameters):
        node, where = terms, "terms"
        for g in p.group:
            node = node.get(g) if isinstance(node, dict) else None
            where += f".{g}"
            if not isinstance(node, dict):
                raise ArmcalError(f"{source}: {where} must be an object with "
                                  f"{sorted(expected[p.group])}")
        extra = {k for k, v in node.items() if not isinstance(v, dict)} - expected[p.group]
        if extra:
            raise ArmcalError(f"{source}: {where} has unknown key(s) {sorted(extra)}; "
                              f"expected {sorted(expected[p.group])}")
        v = node.get(p.key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise ArmcalError(f"{source}: {where}.{p.key} must be a finite number, got {v!r}")
        x[i] = float(v) / p.file_factor
    return x
