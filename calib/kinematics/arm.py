"""A serial arm as plain data: the chain description every general model is built from.

An arm is a chain of ``n`` joints from its base (root) frame to a tool point. Joint ``j`` is,
in the URDF convention::

    T_parent_child(q_j) = Trans(xyz_j) R(rpy_j) Motion_j(q_j),
    R(roll, pitch, yaw) = Rz(yaw) Ry(pitch) Rx(roll)

with ``Motion_j`` a rotation by ``q_j`` [rad] about (revolute) or a translation by ``q_j`` [m]
along (prismatic) the unit ``axis_j``, expressed in joint ``j``'s own (child) frame. Fixed
joints are folded into the next joint's origin (or, after the last joint, into the tool
offset) by the readers. The tool point (e.g. a probe ball's centre) is the origin of the
tool frame ``Trans(tool_xyz) R(tool_rpy)`` in the last joint's frame.

Link ``j`` is the rigid body joint ``j`` moves (with everything fixed to it); its optional
mass [kg] and centre of mass (in joint ``j``'s frame) [m] feed the joint-elasticity and
compliance terms. Readers (URDF, MJCF, TOML) live outside ``calib`` (``armcal.models.arms``)
and hand a :class:`ArmDescription` to it. SI throughout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ArmcalError

JOINT_KINDS = ("revolute", "prismatic")
#: file unit suffix of a joint column per joint kind (probe/joints CSV)
COLUMN_SUFFIX = {"revolute": "_rad", "prismatic": "_mm"}
#: file units per SI unit per joint kind
FILE_PER_SI = {"revolute": 1.0, "prismatic": 1e3}
STANDARD_GRAVITY = 9.81


# --------------------------------------------------------------------------- rotations
def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def matrix_from_rpy(rpy) -> np.ndarray:
    """R (3, 3) = Rz(yaw) Ry(pitch) Rx(roll) for rpy = (roll, pitch, yaw) [rad]."""
    r, p, y = (float(v) for v in rpy)
    return rot_z(y) @ rot_y(p) @ rot_x(r)


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll) (atan2 extraction, exact to
    ~1e-16 even at pitch = +-90 deg, where roll and yaw share one angle)."""
    R = np.asarray(R, dtype=float)
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: put the shared angle in yaw
        return np.array([0.0, pitch, math.atan2(-R[0, 1], R[1, 1])])
    return np.array([math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])])


def transform(xyz, rpy) -> np.ndarray:
    """Homogeneous (4, 4) of Trans(xyz) R(rpy)."""
    T = np.eye(4)
    T[:3, :3] = matrix_from_rpy(rpy)
    T[:3, 3] = np.asarray(xyz, dtype=float)
    return T


def xyz_rpy(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(xyz (3,), rpy (3,)) of a homogeneous transform (4, 4)."""
    return np.array(T[:3, 3], dtype=float), rpy_from_matrix(T[:3, :3])


def rotation_taking(a, b) -> np.ndarray:
    """The smallest rotation R (3, 3) with R a = b for unit vectors a, b (a rotation by pi
    about an axis normal to a when b = -a)."""
    a = np.asarray(a, dtype=float) / np.linalg.norm(a)
    b = np.asarray(b, dtype=float) / np.linalg.norm(b)
    v, c = np.cross(a, b), float(a @ b)
    s = float(np.linalg.norm(v))
    if s < 1e-15:
        if c > 0:
            return np.eye(3)
        n = np.cross(a, np.eye(3)[int(np.argmin(np.abs(a)))])
        n /= np.linalg.norm(n)
        return 2.0 * np.outer(n, n) - np.eye(3)
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K * ((1.0 - c) / s**2)


def axis_rotation(axis: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotations (N, 3, 3) by angles q (N,) about the unit ``axis`` (Rodrigues)."""
    w = np.asarray(axis, dtype=float)
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    s, c = np.sin(q)[:, None, None], np.cos(q)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


# ------------------------------------------------------------------------------ joints
@dataclass(frozen=True, eq=False)
class JointSpec:
    """One moving joint (see the module docstring). xyz [m], rpy [rad], axis unit (3,) in
    the joint's frame, lower/upper: its range [rad or m]; mass [kg] / com (3,) [m, joint
    frame] of the link it moves, None when the arm file gives none."""

    name: str
    kind: str
    xyz: np.ndarray
    rpy: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float
    mass: float | None = None
    com: np.ndarray | None = field(default=None, compare=False)

    def __post_init__(self):
        if self.kind not in JOINT_KINDS:
            raise ArmcalError(f"joint {self.name!r}: unknown joint type {self.kind!r}; "
                              f"expected one of {', '.join(JOINT_KINDS)}")
        if not self.name or any(c in self.name for c in ",*?[] "):
            raise ArmcalError(f"joint name {self.name!r}: expected a non-empty name without "
                              "spaces, commas or glob characters")
        axis = np.array(self.axis, dtype=float).reshape(-1)
        n = float(np.linalg.norm(axis)) if axis.shape == (3,) else 0.0
        if not (np.isfinite(n) and n > 1e-9):
            raise ArmcalError(f"joint {self.name!r}: axis {self.axis!r}: expected a non-zero "
                              "3-vector")
        for key in ("xyz", "rpy"):
            v = np.array(getattr(self, key), dtype=float).reshape(-1)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ArmcalError(f"joint {self.name!r}: {key}: expected 3 finite numbers")
            v.setflags(write=False)
            object.__setattr__(self, key, v)
        if not (math.isfinite(self.lower) and math.isfinite(self.upper)
                and self.lower < self.upper):
            raise ArmcalError(f"joint {self.name!r}: range [{self.lower}, {self.upper}]: "
                              "expected finite lower < upper")
        axis = axis / n
        axis.setflags(write=False)
        object.__setattr__(self, "axis", axis)
        if self.mass is not None:
            if not (math.isfinite(self.mass) and self.mass >= 0):
                raise ArmcalError(f"joint {self.name!r}: mass {self.mass!r}: expected >= 0 kg")
            com = np.zeros(3) if self.com is None else np.array(self.com, float).reshape(-1)
            if com.shape != (3,) or not np.all(np.isfinite(com)):
                raise ArmcalError(f"joint {self.name!r}: centre of mass: expected 3 numbers")
            com.setflags(write=False)
            object.__setattr__(self, "com", com)

    @property
    def origin(self) -> np.ndarray:
        """(4, 4) Trans(xyz) R(rpy)."""
        return transform(self.xyz, self.rpy)

    @property
    def column(self) -> str:
        """Its column in probe/joints CSV files: ``<name>_rad`` or ``<name>_mm``."""
        return self.name + COLUMN_SUFFIX[self.kind]


@dataclass(frozen=True, eq=False)
class ArmDescription:
    """A serial arm: joints in chain order, the tool offset, where it was read from.

    name: the arm's name; joints: (JointSpec, ...); tool_xyz (3,) [m] / tool_rpy (3,) [rad]:
    the tool frame in the last joint's frame; source: the file it was read from; sha256: of
    that file's bytes; tool_link: the link / site named as the tool; gravity (3,) [m/s^2] in
    the base frame; notes: what the reader wants the user to know (e.g. no masses).
    """

    name: str
    joints: tuple[JointSpec, ...]
    tool_xyz: np.ndarray
    tool_rpy: np.ndarray = field(default_factory=lambda: np.zeros(3))
    source: str = "<memory>"
    sha256: str = ""
    tool_link: str = "tool"
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -STANDARD_GRAVITY]))
    notes: tuple[str, ...] = ()

    def __post_init__(self):
        if not self.joints:
            raise ArmcalError(f"{self.source}: the chain to {self.tool_link!r} has no moving "
                              "joint")
        names = [j.name for j in self.joints]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup or "tool" in names:
            raise ArmcalError(f"{self.source}: joint names must be unique and not 'tool', got "
                              f"{dup or ['tool']}")
        for key in ("tool_xyz", "tool_rpy", "gravity"):
            v = np.array(getattr(self, key), dtype=float).reshape(-1)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ArmcalError(f"{self.source}: {key}: expected 3 finite numbers")
            v.setflags(write=False)
            object.__setattr__(self, key, v)

    # names and shapes
    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def joint_kinds(self) -> tuple[str, ...]:
        return tuple(j.kind for j in self.joints)

    @property
    def columns(self) -> tuple[str, ...]:
        """The joint columns of its CSV files, in chain order."""
        return tuple(j.column for j in self.joints)

    @property
    def ranges(self) -> np.ndarray:
        """(n, 2) joint ranges [rad or m]."""
        return np.array([[j.lower, j.upper] for j in self.joints])

    @property
    def has_masses(self) -> bool:
        """True when every link has a mass."""
        return all(j.mass is not None for j in self.joints)

    @property
    def file_per_si(self) -> np.ndarray:
        """(n,) file units per SI unit of each joint column (1000 for a prismatic one)."""
        return np.array([FILE_PER_SI[k] for k in self.joint_kinds])

    def identity(self) -> dict:
        """What a calibration file records of its arm."""
        return {"name": self.name, "source": self.source, "sha256": self.sha256,
                "tool_link": self.tool_link}

    # nominal kinematics (the reference the readers and the tests check models against)
    def joint_frames(self, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nominal world poses of every joint frame at ``joints`` (N, n), after its motion:
        rotations (n, N, 3, 3), origins (n, N, 3), and the tool points (N, 3) [m]."""
        q = np.asarray(joints, dtype=float)
        N = q.shape[0]
        R = np.broadcast_to(np.eye(3), (N, 3, 3)).copy()
        o = np.zeros((N, 3))
        Rs, os_ = np.empty((self.n_joints, N, 3, 3)), np.empty((self.n_joints, N, 3))
        for j, js in enumerate(self.joints):
            o = o + R @ js.xyz
            R = R @ matrix_from_rpy(js.rpy)
            if js.kind == "revolute":
                R = R @ axis_rotation(js.axis, q[:, j])
            else:
                o = o + (R @ js.axis) * q[:, j, None]
            Rs[j], os_[j] = R, o
        return Rs, os_, o + R @ self.tool_xyz

    def tips(self, joints: np.ndarray) -> np.ndarray:
        """Nominal tool points (N, 3) [m] at ``joints`` (N, n)."""
        return self.joint_frames(joints)[2]

