"""armcal's TOML arm file: a URDF-convention or DH table, joint types, ranges, masses.

Format (docs/arms.md)::

    name = "my-arm"
    [arm]
    convention = "urdf"            # or "dh"
    tool_link = "probe"            # the tool's name (optional)
    gravity_m_s2 = [0, 0, -9.81]   # base frame (optional)
    [[arm.joints]]                 # in chain order
    name = "j1"
    type = "revolute"              # or "prismatic"
    xyz_mm = [0, 0, 333]           # urdf: the joint's origin (as a URDF <origin>)
    rpy_rad = [0, 0, 0]
    axis = [0, 0, 1]
    # dh instead: theta_rad, d_mm, a_mm, alpha_rad (the row Rz(theta) Tz(d) Tx(a) Rx(alpha),
    # the joint moving theta or d); optional [arm.base] xyz_mm / rpy_rad before row 1
    range_deg = [-166, 166]        # range_mm for a prismatic joint
    mass_kg = 2.7                  # optional: the link this joint moves
    com_mm = [0, -30, 0]           # its centre of mass in the joint's frame
    [arm.tool]
    xyz_mm = [0, 0, 107]           # the tool point in the last joint's frame
    rpy_rad = [0, 0, 0]

A file without ``[arm]`` but with the paper arm's ``[[nominal.rpy]]`` table and
``[joint_ranges]`` (``models/data/paper_arm.toml``) is read as that 1P3R arm.
"""

from __future__ import annotations

import hashlib
import math
import tomllib

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.io.inputs import decode_text, read_bytes
from armcal.calib.kinematics.arm import (
    ArmDescription,
    JointSpec,
    rot_x,
    rot_y,
    rot_z,
    transform,
    xyz_rpy,
)

_URDF_KEYS = {"name", "type", "xyz_mm", "rpy_rad", "axis", "range_deg", "range_mm", "mass_kg",
              "com_mm"}
_DH_KEYS = {"name", "type", "theta_rad", "d_mm", "a_mm", "alpha_rad", "range_deg", "range_mm",
            "mass_kg", "com_mm"}


def _vec(d: dict, key: str, n: int, where: str, default=None) -> np.ndarray:
    v = d.get(key, default)
    ok = isinstance(v, list) and len(v) == n and all(
        isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in v)
    if not ok:
        raise ArmcalError(f"{where}.{key}: expected {n} finite numbers, got {v!r}")
    return np.array(v, dtype=float)


def _num(d: dict, key: str, where: str, default=None) -> float:
    v = d.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ArmcalError(f"{where}.{key}: expected a finite number, got {v!r}")
    return float(v)


def _range(d: dict, kind: str, where: str) -> tuple[float, float]:
    key = "range_mm" if kind == "prismatic" else "range_deg"
    r = _vec(d, key, 2, where)
    return tuple(r * 1e-3) if kind == "prismatic" else tuple(np.radians(r))


def _joint(d: object, i: int, convention: str, where: str):
    """(name, kind, range, mass, com, row dict) of one [[arm.joints]] table."""
    where = f"{where}: arm.joints[{i}]"
    if not isinstance(d, dict):
        raise ArmcalError(f"{where}: expected a table")
    extra = set(d) - (_URDF_KEYS if convention == "urdf" else _DH_KEYS)
    if extra:
        raise ArmcalError(f"{where}: unknown key(s) {sorted(extra)} for convention "
                          f"{convention!r}")
    name, kind = d.get("name"), d.get("type")
    if not isinstance(name, str):
        raise ArmcalError(f"{where}.name: expected a string")
    if kind not in ("revolute", "prismatic"):
        raise ArmcalError(f"{where}.type: unknown joint type {kind!r}; expected revolute or "
                          "prismatic")
    mass = _num(d, "mass_kg", where) if "mass_kg" in d else None
    com = _vec(d, "com_mm", 3, where, [0, 0, 0]) * 1e-3 if mass is not None else None
    return name, kind, _range(d, kind, where), mass, com


def _urdf_joints(rows: list, where: str):
    specs = []
    for i, d in enumerate(rows):
        name, kind, (lo, hi), mass, com = _joint(d, i, "urdf", where)
        w = f"{where}: arm.joints[{i}]"
        if "axis" not in d:
            raise ArmcalError(f"{w}: joint {name!r} has no axis")
        specs.append(JointSpec(name, kind, _vec(d, "xyz_mm", 3, w, [0, 0, 0]) * 1e-3,
                               _vec(d, "rpy_rad", 3, w, [0, 0, 0]), _vec(d, "axis", 3, w),
                               lo, hi, mass, com))
    return specs, np.eye(4)


def _dh_joints(rows: list, base: np.ndarray, where: str):
    """URDF-convention joints of a DH table: the joint's origin is the previous row's rest
    (Tz(d) Tx(a) Rx(alpha); for a prismatic row Tx(a) Rx(alpha)) times Rz(theta) (and Tz(d))."""
    specs, rest = [], base
    for i, d in enumerate(rows):
        name, kind, (lo, hi), mass, com = _joint(d, i, "dh", where)
        w = f"{where}: arm.joints[{i}]"
        th, dd, a, al = (_num(d, k, w, 0.0) for k in ("theta_rad", "d_mm", "a_mm", "alpha_rad"))
        dd, a = dd * 1e-3, a * 1e-3
        Tz, Tx = np.eye(4), np.eye(4)
        Tz[:3, :3] = rot_z(th)
        Tx[:3, :3] = rot_x(al)
        Tx[0, 3] = a
        if kind == "prismatic":
            Tz[2, 3] = dd
        origin = rest @ Tz
        if kind == "revolute":
            Tx[:3, 3] = np.array([a, 0.0, dd])
        rest = Tx
        specs.append(JointSpec(name, kind, *xyz_rpy(origin), np.array([0.0, 0.0, 1.0]), lo,
                               hi, mass, com))
    return specs, rest


def _paper_1p3r(data: dict, source: str, sha: str) -> ArmDescription:
    """The paper arm's file: its 1P3R RPY table (Rz(alpha [+ theta]) Ry(beta) Rx(gamma)
    Trans(dx, dy, dz [+ d0])) as URDF-convention joints."""
    rows = data["nominal"]["rpy"]
    r = data["joint_ranges"]
    ranges = [np.array(r["d0_mm"]) / 1e3] + [np.radians(r[f"theta{i}_deg"]) for i in (1, 2, 3)]
    get = [(x["alpha_rad"], x["beta_rad"], x["gamma_rad"],
            np.array([x["dx_mm"], x["dy_mm"], x["dz_mm"]]) / 1e3) for x in rows]
    a0, b0, g0, d0 = get[0]
    first = np.eye(4)
    first[:3, :3] = rot_z(a0) @ rot_y(b0) @ rot_x(g0)
    first[:3, 3] = first[:3, :3] @ d0
    origins, prev = [first], np.eye(4)
    for a, b, g, d in get[1:]:
        origins.append(prev @ transform([0, 0, 0], [0, 0, a]))
        prev = np.eye(4)
        prev[:3, :3] = rot_y(b) @ rot_x(g)
        prev[:3, 3] = prev[:3, :3] @ d
    names = ("d0", "theta1", "theta2", "theta3")
    specs = tuple(JointSpec(n, "prismatic" if i == 0 else "revolute", *xyz_rpy(T),
                            np.array([0.0, 0.0, 1.0]), *ranges[i])
                  for i, (n, T) in enumerate(zip(names, origins, strict=True)))
    return ArmDescription(data.get("name", "paper-arm"), specs, *xyz_rpy(prev), source=source,
                          sha256=sha, tool_link="probe",
                          notes=(f"{source}: no link masses in the arm table",))


def read_toml_arm(path, tool_link: str | None = None) -> ArmDescription:
    """The arm of armcal's TOML file ``path`` (see the module docstring)."""
    data_bytes = read_bytes(path, "TOML")
    sha = hashlib.sha256(data_bytes).hexdigest()
    try:
        data = tomllib.loads(decode_text(data_bytes, str(path), "TOML"))
    except tomllib.TOMLDecodeError as e:
        raise ArmcalError(f"{path}: not valid TOML ({e})") from None
    if "arm" not in data:
        if "nominal" in data and "rpy" in data.get("nominal", {}) and "joint_ranges" in data:
            return _paper_1p3r(data, str(path), sha)
        raise ArmcalError(f"{path}: no [arm] table (docs/arms.md)")
    arm = data["arm"]
    where = str(path)
    conv = arm.get("convention", "urdf")
    if conv not in ("urdf", "dh"):
        raise ArmcalError(f"{where}: arm.convention {conv!r}: expected 'urdf' or 'dh'")
    rows = arm.get("joints")
    if not isinstance(rows, list) or not rows:
        raise ArmcalError(f"{where}: expected [[arm.joints]] tables")
    base = transform(_vec(arm.get("base", {}), "xyz_mm", 3, f"{where}: arm.base", [0, 0, 0])
                     * 1e-3, _vec(arm.get("base", {}), "rpy_rad", 3, f"{where}: arm.base",
                                  [0, 0, 0]))
    specs, rest = _urdf_joints(rows, where) if conv == "urdf" else _dh_joints(rows, base, where)
    tool = arm.get("tool", {})
    T = rest @ transform(_vec(tool, "xyz_mm", 3, f"{where}: arm.tool", [0, 0, 0]) * 1e-3,
                         _vec(tool, "rpy_rad", 3, f"{where}: arm.tool", [0, 0, 0]))
    g = _vec(arm, "gravity_m_s2", 3, f"{where}: arm", [0, 0, -9.81])
    masses = all(s.mass is not None for s in specs)
    notes = () if masses else (f"{path}: not every joint has mass_kg: link masses unknown",)
    return ArmDescription(data.get("name", "arm"), tuple(specs), *xyz_rpy(T), source=where,
                          sha256=sha, tool_link=tool_link or arm.get("tool_link", "tool"),
                          gravity=g, notes=notes)
