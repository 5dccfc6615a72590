"""The calibration file (JSON): a model spec, its parameters, artifacts, fit and provenance."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import ArmcalError, finite_number
from ..kinematics.models import KinematicModel
from ..kinematics.parameters import (
    from_file,
    from_file_named,
    terms_from_file,
    terms_to_file,
    to_file,
    to_file_named,
)
from ..spec import get_model
from ..terms.loads import Loads, loads_from_json
from .atomic import atomic_write_text
from .jsonfile import dumps, read_json

SCHEMA_VERSION = 1


@dataclass(frozen=True)
class Calibration:
    """The content of a calibration file, in SI.

    params: (P,) model parameters; centres: {label: (3,) [m]}; radii: {label: [m]};
    points: {label: (3,) [m]} (fixed-point artifacts). model: a geometric model or one with
    error terms (:mod:`calib.terms.model`; its term parameters follow the geometric ones in
    ``params``); loads: the mass model, gravity and probe force (needed by a compliance term,
    kept when given for any model). A model of a general arm (``model.arm``) writes
    ``"arm": {name, source, sha256, tool_link}`` and its parameters as one object per joint
    name (and ``tool``); registrations: {instrument label: (R (3, 3), t (3,) [m])} of external
    measurements.
    """

    model: KinematicModel
    params: np.ndarray
    centres: dict = field(default_factory=dict)
    radii: dict = field(default_factory=dict)
    points: dict = field(default_factory=dict)
    fit: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    covariance: np.ndarray | None = None
    extra: dict = field(default_factory=dict)
    loads: Loads | None = None
    registrations: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        arts = {}
        for lab, c in self.centres.items():
            arts[lab] = {"center_mm": [float(v) for v in np.asarray(c) * 1e3],
                         "radius_mm": float(self.radii[lab] * 1e3)}
        for lab, p in self.points.items():
            arts[lab] = {"point_mm": [float(v) for v in np.asarray(p) * 1e3]}
        for lab, (R, t) in self.registrations.items():
            arts[lab] = {"registration": {"rotation": [[float(v) for v in row] for row in R],
                                          "translation_mm": [float(v * 1e3) for v in t]}}
        n = self.model.n_base
        base = self.model.base
        d = {"schema_version": SCHEMA_VERSION, "model": self.model.name}
        if base.arm is not None:
            d["arm"] = base.arm.identity()
            d["parameters"] = to_file_named(base.parameters, self.params[:n], base.groups)
        else:
            d["parameters"] = to_file(base.parameters, self.params[:n])
        if self.model.terms:
            d["terms"] = terms_to_file(self.model.parameters[n:], self.params[n:])
        loads = self.loads if self.loads is not None else self.model.loads
        if loads is not None:
            d["loads"] = loads.to_json()
        d.update({"artifacts": arts, "fit": self.fit, "provenance": self.provenance})
        if self.covariance is not None:
            d["covariance"] = {
                "parameters": self.model.names,
                "units": "SI (rad, m, 1): matrix in the order of 'parameters'",
                "matrix": [[float(v) for v in row] for row in self.covariance],
            }
        d.update(self.extra)
        return d


def write_calibration(path, cal: Calibration) -> None:
    atomic_write_text(path, dumps(cal.to_dict()))


def calibration_from_dict(d: object, source: str, arm=None) -> Calibration:
    """Parse a calibration (or TRUTH) JSON object; raises ArmcalError naming the field.

    arm: the :class:`calib.kinematics.arm.ArmDescription` a file with an ``"arm"`` object
    was made for (its sha256 and tool link must match); None for a 1P3R file."""
    if not isinstance(d, dict):
        raise ArmcalError(f"{source}: expected a JSON object")
    sv = d.get("schema_version")
    if sv != SCHEMA_VERSION:
        raise ArmcalError(f"{source}: schema_version must be {SCHEMA_VERSION}, got {sv!r}")
    check_arm(d, source, arm)
    model, params, loads = _model_and_parameters(d, source, arm)
    centres, radii, points, regs = _artifacts_of(d, source)
    known = {"schema_version", "model", "parameters", "artifacts", "fit", "provenance",
             "covariance", "terms", "loads", "arm"}
    extra = {k: v for k, v in d.items() if k not in known}
    return Calibration(model, params, centres, radii, points, d.get("fit", {}) or {},
                       d.get("provenance", {}) or {}, _covariance_of(d, model.n_params),
                       extra, loads, regs)


def recorded_arm(d: object, source: str) -> dict | None:
    """The ``arm`` object a calibration file records (name, source, sha256, tool_link), or
    None (a 1P3R file)."""
    if not isinstance(d, dict) or "arm" not in d:
        return None
    a = d["arm"]
    if not isinstance(a, dict) or not all(isinstance(a.get(k), str)
                                          for k in ("name", "source", "sha256")):
        raise ArmcalError(f"{source}: arm: expected an object with name, source, sha256")
    return a


def check_arm(d: dict, source: str, arm) -> None:
    """A file's recorded arm and the given one must be the same file and tool link."""
    rec = recorded_arm(d, source)
    if rec is None and arm is not None:
        raise ArmcalError(f"{source}: is a calibration of the built-in 1P3R arm (it records "
                          f"no arm), not of {arm.source}: leave --arm out")
    if rec is not None and arm is None:
        raise ArmcalError(f"{source}: is a calibration of arm {rec['name']!r} "
                          f"({rec['source']}): give --arm with that file")
    if rec is not None:
        tool = rec.get("tool_link", arm.tool_link)
        if rec["sha256"] != arm.sha256 or tool != arm.tool_link:
            raise ArmcalError(f"{source}: records arm {rec['name']!r} ({rec['source']}, sha256 "
                              f"{rec['sha256'][:12]}..., tool {tool!r}), but --arm is "
                              f"{arm.source} (sha256 {arm.sha256[:12]}..., tool "
                              f"{arm.tool_link!r}): a different arm file or tool link")


def _model_and_parameters(d: dict, source: str, arm=None):
    """(model with its loads, parameters (P,) SI, loads) of a calibration object: the
    geometric ``parameters``, then the ``terms`` of a spec with error terms."""
    if "model" not in d:
        raise ArmcalError(f"{source}: missing 'model'")
    if not isinstance(d["model"], str):
        raise ArmcalError(f"{source}: 'model' must be a string")
    try:
        model = get_model(d["model"], arm)
    except ArmcalError as e:
        raise ArmcalError(f"{source}: model: {e}") from None
    n = model.n_base
    if arm is not None:
        params = from_file_named(model.base.parameters, d.get("parameters"), model.groups,
                                 source)
    else:
        params = from_file(model.base.parameters, d.get("parameters"), source)
    if model.terms:
        if "terms" not in d:
            raise ArmcalError(f"{source}: model {model.name} has error terms but the file has "
                              "no 'terms' object")
        params = np.concatenate([params, terms_from_file(model.parameters[n:], d["terms"],
                                                         source)])
        extra_groups = set(d["terms"]) - {p.group[0] for p in model.parameters[n:]}
        if extra_groups:
            raise ArmcalError(f"{source}: terms has {sorted(extra_groups)}, which model "
                              f"{model.name} does not have")
    elif d.get("terms"):
        raise ArmcalError(f"{source}: 'terms' given, but model {model.name} has none "
                          "(a spec such as rpy+:compliance,encoder4 names them)")
    n_links = 4 if arm is None else arm.n_joints
    loads = loads_from_json(d["loads"], source, n_links) if "loads" in d else None
    if model.compliance and loads is None:
        raise ArmcalError(f"{source}: model {model.name} has a compliance term but the file "
                          "has no 'loads' (mass_kg, com_mm, gravity_m_s2, probe_force_n)")
    return model.with_loads(loads), params, loads


def _artifacts_of(d: dict, source: str):
    """(centres, radii, points) [m] of the ``artifacts`` object: sphere labels with
    ``center_mm`` and ``radius_mm``, fixed points with ``point_mm``."""
    centres, radii, points, regs = {}, {}, {}, {}
    arts = d.get("artifacts", {}) or {}
    if not isinstance(arts, dict):
        raise ArmcalError(f"{source}: 'artifacts' must be an object")
    for lab, a in arts.items():
        where = f"{source}: artifacts.{lab}"
        if not isinstance(a, dict):
            raise ArmcalError(f"{where}: expected an object")
        if "center_mm" in a:
            centres[lab] = _point_mm(a["center_mm"], f"{where}.center_mm")
            if "radius_mm" not in a:
                raise ArmcalError(f"{where}: missing radius_mm")
            radii[lab] = finite_number(a["radius_mm"], f"{where}.radius_mm") / 1e3
        elif "point_mm" in a:
            points[lab] = _point_mm(a["point_mm"], f"{where}.point_mm")
        elif "registration" in a:
            regs[lab] = _registration(a["registration"], f"{where}.registration")
    return centres, radii, points, regs


def _registration(r, where: str):
    """(R (3, 3), t (3,) [m]) of a stored registration."""
    if not isinstance(r, dict) or "rotation" not in r or "translation_mm" not in r:
        raise ArmcalError(f"{where}: expected rotation and translation_mm")
    rot = r["rotation"]
    if not isinstance(rot, list) or len(rot) != 3:
        raise ArmcalError(f"{where}.rotation: expected a 3x3 matrix")
    R = np.array([_point_mm(row, f"{where}.rotation") * 1e3 for row in rot])
    return R, _point_mm(r["translation_mm"], f"{where}.translation_mm")


def _point_mm(c, where: str) -> np.ndarray:
    """[x, y, z] in mm -> (3,) [m]."""
    if not isinstance(c, list) or len(c) != 3:
        raise ArmcalError(f"{where}: expected [x, y, z]")
    return np.array([finite_number(v, where) for v in c]) / 1e3


def _covariance_of(d: dict, n: int) -> np.ndarray | None:
    """The stored (n, n) covariance, or None when absent or unusable (ragged, non-numeric,
    non-finite, of another size)."""
    if not isinstance(d.get("covariance"), dict):
        return None
    try:
        m = np.array(d["covariance"].get("matrix", []), dtype=float)
    except (ValueError, TypeError):
        return None
    return m if m.shape == (n, n) and np.all(np.isfinite(m)) else None


def read_calibration(path: str | os.PathLike, arm=None) -> Calibration:
    return calibration_from_dict(read_json(path), str(path), arm)
