"""Read an exported arm (MJCF or URDF) back: probe centres from its own kinematics.

Any MJCF with joints ``d0`` (slide) and ``theta1..3`` (hinge) and a site ``probe``, and any
URDF with those joints and a link ``probe``, is accepted. The carried terms of an armcal
export (``<custom>`` text ``armcal_carried`` / the ``armcal-carried`` comment) are read back;
the joint map ``qpos_j = gain_j * q_j`` is applied (gain 1 when a file carries none). MJCF forward
kinematics is MuJoCo's (``mj_kinematics``), URDF's is yourdfpy's (optional dependency:
``pip install armcal[urdf]``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.io.inputs import parse_json
from armcal.models.arms.xmlsafe import load_mjcf, load_urdf

from .chain import FORMAT, JOINTS, carried_digest

MJCF_SUFFIXES, URDF_SUFFIXES = (".xml", ".mjcf"), (".urdf",)
_CARRIED = re.compile(r"<!--\s*armcal-carried\s+(\{.*?\})\s*-->", re.DOTALL)


def is_exported(path: str) -> bool:
    """True when ``path`` names an MJCF or URDF file (by its suffix)."""
    return Path(path).suffix.lower() in MJCF_SUFFIXES + URDF_SUFFIXES


@dataclass
class ExportedArm:
    """An exported arm. ``tips(joints)``: probe centres (N, 3) [m] for readings (N, 4) SI."""

    path: str
    kind: str  # "mjcf" | "urdf"
    gain: np.ndarray
    carried: dict = field(default_factory=dict)
    _fk: object = None

    def tips(self, joints) -> np.ndarray:
        q = np.asarray(joints, dtype=float) * self.gain
        return self._fk(q)

    def carried_terms(self) -> dict:
        """The carried non-geometric objects (``terms``, ``loads``, ``physical``), verbatim."""
        return {k: self.carried[k] for k in ("terms", "loads", "physical") if k in self.carried}

    def calibration(self):
        """The carried calibration of a model with error terms (geometry, terms, loads) as a
        :class:`armcal.calib.io.Calibration`, or None when the file carries none."""
        from armcal.calib.io.calibration import calibration_from_dict

        d = self.carried.get("calibration")
        return None if d is None else calibration_from_dict(d, f"{self.path}: carried calibration")


def _gain(carried: dict, path: str) -> np.ndarray:
    g = carried.get("joint_map", {}).get("gain", [1.0] * 4)
    try:
        g = np.array(g, dtype=float)
    except (TypeError, ValueError):
        g = np.zeros(0)
    if g.shape != (4,) or not np.all(np.isfinite(g)):
        raise ArmcalError(f"{path}: armcal carried joint_map.gain: expected 4 finite numbers")
    return g


def _parse_carried(text: str, path: str) -> dict:
    """The carried object, strictly (duplicate keys, NaN refused) and checked against its
    own ``sha256`` (an edited term, load or joint gain is refused)."""
    d = parse_json(text, f"{path}: armcal carried terms")
    if not isinstance(d, dict):
        raise ArmcalError(f"{path}: armcal carried terms: expected a JSON object")
    if not isinstance(d.get("sha256"), str):
        raise ArmcalError(f"{path}: armcal carried terms have no sha256 (format "
                          f"{d.get('format')!r}; expected {FORMAT}): they cannot be checked; "
                          "export the calibration again")
    if carried_digest(d) != d["sha256"]:
        raise ArmcalError(f"{path}: armcal carried terms do not match their sha256: the file "
                          "was edited")
    return d


# ------------------------------------------------------------------------------------- MJCF
def read_mjcf(path: str) -> ExportedArm:
    import mujoco

    m, _ = load_mjcf(path)
    adr = []
    for j, name in enumerate(JOINTS):
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        want = mujoco.mjtJoint.mjJNT_SLIDE if j == 0 else mujoco.mjtJoint.mjJNT_HINGE
        if jid < 0 or m.jnt_type[jid] != want:
            raise ArmcalError(f"{path}: expected a {'slide' if j == 0 else 'hinge'} joint "
                              f"named {name!r}")
        adr.append(m.jnt_qposadr[jid])
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "probe")
    if site < 0:
        raise ArmcalError(f"{path}: expected a site named 'probe' (the probe centre)")
    tid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXT, "armcal_carried")
    carried = {}
    if tid >= 0:
        start, n = m.text_adr[tid], m.text_size[tid]
        carried = _parse_carried(bytes(m.text_data[start:start + n]).rstrip(b"\0").decode(
            "utf-8", "replace"), path)
    d = mujoco.MjData(m)

    def fk(q):
        out = np.empty((len(q), 3))
        for i, row in enumerate(q):
            d.qpos[:] = m.qpos0
            d.qpos[adr] = row
            mujoco.mj_kinematics(m, d)
            out[i] = d.site_xpos[site]
        return out

    return ExportedArm(str(path), "mjcf", _gain(carried, path), carried, fk)


# ------------------------------------------------------------------------------------- URDF
def read_urdf(path: str) -> ExportedArm:
    robot, xml = load_urdf(path)
    text = xml.text
    for j, name in enumerate(JOINTS):
        jt = robot.joint_map.get(name)
        want = "prismatic" if j == 0 else ("revolute", "continuous")
        if jt is None or jt.type not in (want if isinstance(want, tuple) else (want,)):
            raise ArmcalError(f"{path}: expected a {'prismatic' if j == 0 else 'revolute'} "
                              f"joint named {name!r}")
    if "probe" not in robot.link_map:
        raise ArmcalError(f"{path}: expected a link named 'probe' (the probe centre)")
    match = _CARRIED.search(text)
    carried = _parse_carried(match.group(1), path) if match else {}
    base = robot.base_link

    def fk(q):
        out = np.empty((len(q), 3))
        for i, row in enumerate(q):
            robot.update_cfg(dict(zip(JOINTS, (float(v) for v in row), strict=True)))
            out[i] = robot.get_transform("probe", base)[:3, 3]
        return out

    return ExportedArm(str(path), "urdf", _gain(carried, path), carried, fk)


def read_exported(path: str) -> ExportedArm:
    """An MJCF (.xml, .mjcf) or URDF (.urdf) arm; ArmcalError (one line) when it is not one.
    Files are read defensively (:mod:`armcal.models.arms.xmlsafe`)."""
    if Path(path).suffix.lower() in URDF_SUFFIXES:
        return read_urdf(path)
    return read_mjcf(path)

