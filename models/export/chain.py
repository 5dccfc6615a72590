"""The exported arm as data: a calibration's kinematic chain, visuals and carried terms.

Any geometric model (rpy, rpy+, dh, mdh, poe) is collapsed
(:func:`calib.kinematics.fk.collapse`)
into constant rigid transforms between its joints::

    P = K_0 M_0(g_0 q_0) K_1 M_1(g_1 q_1) K_2 M_2(g_2 q_2) K_3 M_3(g_3 q_3) K_4 [0 0 0 1]^T

``M_j`` is a translation along (joint 0) or a rotation about (joints 1-3) one local axis, and
``g_j`` the joint's gain: ``1 + scale_0`` for the column of rpy+ and POE, 1 otherwise. Each
``K_j`` becomes the pose of a body (MJCF) / the origin of a joint (URDF); the joints are named
``d0`` (slide [m]) and ``theta1..3`` (hinge [rad]); the probe centre is the site (MJCF) / link
(URDF) ``probe``. What neither format can say is *carried*: the joint map (qpos = gain x
reading), the column scale, and the calibration's non-geometric ``terms`` / ``loads`` (and a
truth file's ``physical`` description) verbatim, as MJCF ``<custom>`` data and a URDF comment
plus a sidecar JSON. The writers are :mod:`armcal.models.export.mjcf` and
:mod:`armcal.models.export.urdf`, :func:`armcal.models.export.writer.export_model` writes the
files and :mod:`armcal.models.export.reader` reads both formats back.

The visual geometry (link tubes, housings, column, probe ball and stylus) and the mass
properties come from the arm data in ``models/`` (the paper arm unless told otherwise).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from armcal.calib import get_model
from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import file_sha256
from armcal.calib.io.calibration import Calibration
from armcal.calib.kinematics.fk import collapse
from armcal.calib.kinematics.models import KinematicModel
from armcal.calib.kinematics.parameters import from_file
from armcal.models.arm import ArmData, load_arm
from armcal.models.meshes import MassProperties, point_mass, tube_mass
from armcal.models.nominal import joint_ranges

FORMAT = "armcal.export/2"  # /2: the carried object holds its own sha256
JOINTS = ("d0", "theta1", "theta2", "theta3")
BODIES = ("carriage", "link1", "link2", "link3")
#: calibration-file objects with no MJCF/URDF counterpart, carried verbatim when present
VERBATIM = ("terms", "loads", "physical")
DEFAULT_PROBE_RADIUS = 2e-3  # [m] (the scenario default, 4 mm ball)
STYLUS_LENGTH, STYLUS_RADIUS = 30e-3, 1.25e-3  # [m]
#: no articulated arm has a segment (joint to joint, or last joint to probe) longer [m]
MAX_SEGMENT_M = 100.0
#: nor a column scale (joint gain - 1) this far from 1
MAX_GAIN_ERROR = 0.5
JOINT_MAP_RULE = ("qpos_j = gain_j * q_j for q = (d0 [m], theta1, theta2, theta3 [rad]) as "
                  "read by the arm; joint d0 is the column's true travel")


@dataclass(frozen=True)
class Visual:
    """One visual shape in a body frame: ``sphere`` (a = centre), ``cylinder``/``capsule``
    (from a to b) [m]; ``radius`` [m]; ``rgba``; ``group`` (MuJoCo visual group)."""

    kind: str
    a: np.ndarray
    b: np.ndarray | None
    radius: float
    rgba: tuple[float, float, float, float]
    group: int = 1


@dataclass(frozen=True)
class ArmExport:
    """What both writers need, in SI.

    frames (5, 4, 4): K_0..K_4 as homogeneous transforms; axes (4,): local axis (0 x, 1 y,
    2 z) of each joint's motion; gain (4,); ranges (4, 2): reading limits [m, rad];
    visuals: 5 lists (world, then the 4 bodies); masses: 4 MassProperties in body frames;
    probe_radius [m]; carried: the JSON-able dict every file carries; notes: one line per
    carried term (for the warning).
    """

    name: str
    frames: np.ndarray
    axes: tuple[int, ...]
    gain: np.ndarray
    ranges: np.ndarray
    visuals: tuple[tuple[Visual, ...], ...]
    masses: tuple[MassProperties, ...]
    probe_radius: float
    carried: dict
    notes: tuple[str, ...]
    floor_z: float = 0.0  # [m] the column's foot: where the floor goes
    reach: float = 1.0  # [m] the arm's extent from the column axis (the floor's size)


# ------------------------------------------------------------------------------- the chain
def geometric_model(cal: Calibration, source: str) -> tuple[KinematicModel, np.ndarray]:
    """The model and parameters to export: a truth file's exact rpy+ set when it has one
    (``rpy_plus``: column tilt or scale), the geometric base of a model with error terms (the
    terms are carried), else the file's own model."""
    rp = cal.extra.get("rpy_plus")
    if "rpy_exact" in cal.extra and rp is not None:
        if not isinstance(rp, dict):
            raise ArmcalError(f"{source}: rpy_plus: expected an object")
        model = get_model("rpy+")
        return model, from_file(model.parameters, rp.get("parameters"), f"{source}: rpy_plus")
    if cal.model.terms:
        return cal.model.base, np.asarray(cal.params[: cal.model.n_base], dtype=float)
    return cal.model, np.asarray(cal.params, dtype=float)


def segments(model: KinematicModel, params: np.ndarray):
    """(frames (5, 4, 4), axes (4,), gain (4,)) of the collapsed chain; ops as in the docstring."""
    Ks, kinds, axes, gains = collapse(model.chain, np.asarray(params, float)[None])
    if list(kinds) != [1, 0, 0, 0]:  # TRANS, then three ROT
        raise ValueError(f"{model.name}: expected a slide then three hinges, got {list(kinds)}")
    frames = np.tile(np.eye(4), (len(Ks[0]), 1, 1))
    frames[:, :3, :] = Ks[0]
    return frames, tuple(int(a) for a in axes), np.array(gains[0], dtype=float)


def check_arm(frames: np.ndarray, gain: np.ndarray, source: str) -> None:
    """Refuse a chain no arm can have (ArmcalError naming ``source``): a segment longer than
    :data:`MAX_SEGMENT_M`, a non-finite frame, a joint gain beyond 1 ± MAX_GAIN_ERROR."""
    pairs = zip(JOINTS[:-1], JOINTS[1:], strict=True)
    names = ("the base to d0", *(f"{a} to {b}" for a, b in pairs), f"{JOINTS[-1]} to the probe")
    for j, K in enumerate(frames):
        length = float(np.linalg.norm(K[:3, 3]))
        if not np.all(np.isfinite(K)) or not length <= MAX_SEGMENT_M:
            raise ArmcalError(f"{source}: its parameters make the segment from {names[j]} "
                              f"{length:.6g} m long; an arm's segments are at most "
                              f"{MAX_SEGMENT_M:g} m: not a calibration of an arm (damaged or "
                              "edited?)")
    bad = [j for j, g in enumerate(gain) if not abs(g - 1.0) <= MAX_GAIN_ERROR]
    if bad:
        raise ArmcalError(f"{source}: joint {JOINTS[bad[0]]} gain {gain[bad[0]]:.6g}: expected "
                          f"1 ± {MAX_GAIN_ERROR:g} (a column scale within ±50 %)")


# --------------------------------------------------------------------------- carried terms
def carried_terms(cal: Calibration, model: KinematicModel, params, gain, source: str,
                  raw: dict | None = None):
    """(carried dict, notes): joint map, column scale, verbatim objects (from the file's JSON
    ``raw`` when given, else as ``cal`` writes them), provenance."""
    carried = {"format": FORMAT, "model": cal.model.name,
               "joint_map": {"gain": [float(g) for g in gain], "rule": JOINT_MAP_RULE}}
    notes = []
    if "scale_0" in model.names:
        s = float(params[model.index("scale_0")])
        carried["scale_0_ppm"] = s * 1e6
        if s != 0.0:
            notes.append(f"scale_0 = {s * 1e6:.6g} ppm (joint map: d0 slide qpos = "
                         "(1 + scale_0) * d0 reading)")
    d = raw if raw is not None else {**cal.extra, **cal.to_dict()}
    for key in VERBATIM:
        if key in d:
            carried[key] = d[key]
            inner = d[key]
            names = ", ".join(sorted(inner)) if isinstance(inner, dict) and inner else ""
            notes.append(f"{key}{f' ({names})' if names else ''}: carried verbatim, not "
                         "modelled by the file's kinematics")
    if cal.model.terms:  # what armcal needs to apply the terms: the calibration itself
        carried["calibration"] = {k: d[k] for k in ("schema_version", "model", "parameters",
                                                    "terms", "loads") if k in d}
    carried["source"] = {"file": Path(source).name, "sha256": file_sha256(source)
                         if Path(source).is_file() else None, "model": model.name,
                         "fit": {k: cal.fit.get(k) for k in ("method", "rms_um") if k in cal.fit}}
    try:
        carried["sha256"] = carried_digest(carried)
    except ValueError:
        raise ArmcalError(f"{source}: terms/loads hold a non-finite number; expected finite "
                          "numbers") from None
    return carried, tuple(notes)


def carried_digest(carried: dict) -> str:
    """SHA-256 of the canonical JSON (sorted keys, separators ``,`` ``:``, ASCII) of the
    carried object without its ``sha256`` key: what the reader checks, so that an edited
    term is refused like edited geometry."""
    body = {k: v for k, v in carried.items() if k != "sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def carried_json(carried: dict) -> str:
    """Compact JSON safe inside an XML comment or CDATA (\\u-escapes for '--' and '>')."""
    text = json.dumps(carried, sort_keys=True, ensure_ascii=True, allow_nan=False)
    return text.replace("--", "-\\u002d").replace(">", "\\u003e")


# ------------------------------------------------------------------------ visuals and mass
def _body_parts(arm: ArmData, frames, probe_radius):
    """Visuals and mass properties of the 4 bodies, in body frames (builder's data)."""
    hd, hm = arm.housing_diameters, arm.housing_masses
    visuals = [[Visual("sphere", np.zeros(3), None, hd[0] / 2, (0.7, 0.7, 0.72, 1.0))]]
    masses = [MassProperties.combine([point_mass(hm[0], hd[0], np.zeros(3))])]
    for j in (1, 2, 3):
        link = arm.links[j - 1]
        end = frames[j + 1][:3, 3]
        vis, parts = [], [point_mass(hm[j - 1], hd[j - 1], np.zeros(3))] if j > 1 else []
        tube_end = _tube_end(end, probe_radius) if j == 3 else end
        if np.linalg.norm(tube_end) > 1e-4:  # no tube for a sub-0.1 mm link
            vis.append(Visual("cylinder", np.zeros(3), tube_end, link.outer_diameter / 2,
                              tuple(link.material.rgba)))
        if np.linalg.norm(end) > 1e-4:  # its mass: the whole link, stylus included
            parts.append(tube_mass(link.outer_diameter / 2, link.inner_diameter / 2,
                                   np.zeros(3), end, link.material.density))
        if j == 3:
            u = end / max(np.linalg.norm(end), 1e-12)
            vis.append(Visual("sphere", end, None, probe_radius, (0.9, 0.1, 0.1, 1.0), 0))
            vis.append(Visual("capsule", tube_end, end - 0.5 * probe_radius * u,
                              STYLUS_RADIUS, (0.6, 0.6, 0.65, 1.0)))
            parts.append(point_mass(hm[3], hd[3], end))
        visuals.append(vis)
        masses.append(MassProperties.combine(parts))
    return visuals, masses


def _tube_end(end: np.ndarray, probe_radius: float) -> np.ndarray:
    """Where link 3's tube stops [m, link-3 frame]: STYLUS_LENGTH short of the probe centre
    ``end`` (the stylus spans the gap, the ball sits wholly outside the tube), or at the
    joint for a link shorter than that."""
    n = float(np.linalg.norm(end))
    keep = max(n - max(STYLUS_LENGTH, 2 * probe_radius), 0.0)
    return end * (keep / n) if n > 0 else end


def _world_visuals(arm: ArmData):
    z0, z1 = arm.column_z
    return [Visual("cylinder", np.array([0.0, 0.0, z0]), np.array([0.0, 0.0, z1]),
                   arm.column_diameter / 2, (0.8, 0.8, 0.82, 1.0), 2)]


def probe_radius_of(raw: dict) -> float:
    """The probe-ball radius a truth file records (``artifacts.*.probe_radius_mm``) [m]."""
    for a in (raw.get("artifacts") or {}).values():
        r = a.get("probe_radius_mm") if isinstance(a, dict) else None
        if isinstance(r, int | float) and math.isfinite(r) and r > 0:
            return float(r) * 1e-3
    return DEFAULT_PROBE_RADIUS


# ------------------------------------------------------------------------------- assembly
def arm_export(cal: Calibration, source: str, probe_radius: float = DEFAULT_PROBE_RADIUS,
               arm: ArmData | None = None, raw: dict | None = None) -> ArmExport:
    """Everything the MJCF and URDF writers need for calibration ``cal`` read from ``source``
    (``raw``: the file's JSON object, whose terms and loads are carried verbatim)."""
    arm = arm or load_arm()
    model, params = geometric_model(cal, source)
    frames, axes, gain = segments(model, params)
    check_arm(frames, gain, source)
    carried, notes = carried_terms(cal, model, params, gain, source, raw)
    visuals, masses = _body_parts(arm, frames, probe_radius)
    truth = "rpy_exact" in cal.extra
    name = f"armcal_{'true' if truth else 'calibrated'}_{model.name.replace('+', '_plus')}"
    return ArmExport(name, frames, axes, gain, joint_ranges(), (tuple(_world_visuals(arm)),
                     *(tuple(v) for v in visuals)), tuple(masses), probe_radius, carried,
                     notes, floor_z=float(arm.column_z[0]), reach=_reach(frames))


def _reach(frames: np.ndarray) -> float:
    """Sum of the segment lengths [m]: no point of the arm is farther from its base."""
    return float(sum(np.linalg.norm(K[:3, 3]) for K in frames))
