"""The exported arm as URDF (numbers with 17 significant digits).

Links ``base_link`` -> ``carriage`` (prismatic ``d0``) -> ``link1..3`` (revolute
``theta1..3``) -> ``probe`` (fixed joint ``probe_mount``); each link frame is the MJCF body
frame of the same name. URDF writes rotations as roll-pitch-yaw (R = Rz(yaw) Ry(pitch)
Rx(roll)); the atan2 extraction of :func:`rpy_of` reproduces the matrix to ~1e-15 even at pitch
= +-90 deg (the DH chain of this arm is exactly there), far below what the tests require.

Every visual shape is also a ``<collision>`` shape (the same primitive), and every joint has
non-zero effort and velocity limits (:func:`joint_limits`: nominal values for a hand-moved
arm). The carried terms (joint map, scale, verbatim terms/loads) are in a comment
``<!-- armcal-carried {JSON} -->`` inside ``<robot>`` and, for tools that drop comments, in a
sidecar JSON ``ARM.urdf.armcal.json`` with the same content.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from armcal.models.meshes import rotation_z_to

from .chain import JOINT_MAP_RULE, JOINTS, ArmExport, Visual, carried_json

LINKS = ("base_link", "carriage", "link1", "link2", "link3", "probe")
CARRIED_TAG = "armcal-carried"
#: joint limits URDF requires (a zero limit reads as "cannot move" in planners). An AACMM is
#: moved by hand: nominal values, not measured ones (docs/export-model.md): [N] and [m/s] for
#: the prismatic column, [N m] and [rad/s] for the revolute joints
EFFORT_PRISMATIC_N, VELOCITY_PRISMATIC_M_S = 100.0, 0.5
EFFORT_REVOLUTE_NM, VELOCITY_REVOLUTE_RAD_S = 20.0, 3.0


def joint_limits(kind: str) -> tuple[float, float]:
    """(effort, velocity) written for a ``prismatic`` or ``revolute`` joint."""
    if kind == "prismatic":
        return EFFORT_PRISMATIC_N, VELOCITY_PRISMATIC_M_S
    return EFFORT_REVOLUTE_NM, VELOCITY_REVOLUTE_RAD_S


def sidecar_path(urdf_path: str) -> str:
    return f"{urdf_path}.armcal.json"


def rpy_of(r: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) with r = Rz(yaw) Ry(pitch) Rx(roll)."""
    return np.array([np.arctan2(r[2, 1], r[2, 2]), np.arctan2(-r[2, 0], np.hypot(r[0, 0], r[1, 0])),
                     np.arctan2(r[1, 0], r[0, 0])])


def _f(values) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


def _origin(parent, xyz, rpy) -> None:
    ET.SubElement(parent, "origin", xyz=_f(xyz), rpy=_f(rpy))


def _visual(link, v: Visual, k: int) -> None:
    """The shape as a ``<visual>`` (with its colour) and the same shape as a ``<collision>``."""
    _shape(link, "visual", v)
    el = link.findall("visual")[-1]
    mat = ET.SubElement(el, "material", name=f"{link.get('name')}_{k}")
    ET.SubElement(mat, "color", rgba=_f(v.rgba))
    _shape(link, "collision", v)


def _shape(link, tag: str, v: Visual) -> None:
    el = ET.SubElement(link, tag)
    geo = ET.Element("geometry")
    if v.kind == "sphere":
        _origin(el, v.a, (0, 0, 0))
        ET.SubElement(geo, "sphere", radius=_f([v.radius]))
    else:
        a, b = v.a, v.b
        _origin(el, (a + b) / 2, rpy_of(rotation_z_to(b - a)))
        ET.SubElement(geo, "cylinder", radius=_f([v.radius]), length=_f([np.linalg.norm(b - a)]))
    el.append(geo)


def _inertial(link, mp) -> None:
    el = ET.SubElement(link, "inertial")
    _origin(el, mp.com, (0, 0, 0))
    ET.SubElement(el, "mass", value=_f([mp.mass]))
    i = mp.inertia
    ET.SubElement(el, "inertia", ixx=_f([i[0, 0]]), ixy=_f([i[0, 1]]), ixz=_f([i[0, 2]]),
                  iyy=_f([i[1, 1]]), iyz=_f([i[1, 2]]), izz=_f([i[2, 2]]))


def _joint(robot, j: int, origin: np.ndarray, axis: np.ndarray, ex: ArmExport) -> None:
    name = JOINTS[j] if j < 4 else "probe_mount"
    kind = ("prismatic" if j == 0 else "revolute") if j < 4 else "fixed"
    el = ET.SubElement(robot, "joint", name=name, type=kind)
    ET.SubElement(el, "parent", link=LINKS[j])
    ET.SubElement(el, "child", link=LINKS[j + 1])
    _origin(el, origin[:3, 3], rpy_of(origin[:3, :3]))
    if j < 4:
        ET.SubElement(el, "axis", xyz=_f(axis))
        lo, hi = ex.gain[j] * ex.ranges[j]
        effort, velocity = joint_limits(kind)
        ET.SubElement(el, "limit", lower=_f([lo]), upper=_f([hi]), effort=_f([effort]),
                      velocity=_f([velocity]))


def urdf_text(ex: ArmExport) -> str:
    """The URDF document of ``ex``."""
    robot = ET.Element("robot", name=ex.name)
    robot.append(ET.Comment(f" armcal export ({ex.carried['format']}): joints d0 (prismatic, "
                            f"m), theta1..3 (revolute, rad); probe centre = origin of link "
                            f"'probe'. Joint map: {JOINT_MAP_RULE}; gain = "
                            f"{_f(ex.gain)}. "))
    robot.append(ET.Comment(f" {CARRIED_TAG} {carried_json(ex.carried)} "))
    base = ET.SubElement(robot, "link", name=LINKS[0])
    for k, v in enumerate(ex.visuals[0]):
        _visual(base, v, k)
    for j in range(5):
        axis = np.eye(3)[ex.axes[j]] if j < 4 else None
        _joint(robot, j, ex.frames[j], axis, ex)
        link = ET.SubElement(robot, "link", name=LINKS[j + 1])
        if j < 4:
            _inertial(link, ex.masses[j])
            for k, v in enumerate(ex.visuals[j + 1]):
                _visual(link, v, k)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
