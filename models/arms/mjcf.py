"""An MJCF as an arm: the body chain from the world to a site (``--tool-link`` names it).

The file and every file it names are read and checked by :mod:`armcal.models.arms.xmlsafe`
(size, regular files, no entities), then compiled by MuJoCo from those bytes, whose compiled
values are read: every body on the path from the
world to the site's body (``pos``, ``quat``), its hinge and slide joints (anchor ``pos``,
``axis``, ``range`` -- ``[-pi, pi]`` for an unlimited hinge --, ``ref``), the site's pose, and
the bodies' masses and centres of mass (MuJoCo's: an ``<inertial>``, or inferred from the
geoms). Bodies without joints are folded in. Refused: no such site (the sites are listed),
several sites and no ``--tool-link``, a ball or free joint on the chain.
"""

from __future__ import annotations

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.kinematics.arm import (
    ArmDescription,
    JointSpec,
    axis_rotation,
    xyz_rpy,
)

from .xmlsafe import load_mjcf


def _quat_matrix(q) -> np.ndarray:
    w, x, y, z = (float(v) for v in np.asarray(q) / np.linalg.norm(q))
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _pose(pos, quat) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = _quat_matrix(quat)
    T[:3, 3] = pos
    return T


def _translation(v) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = v
    return T


def _site(m, tool_link: str | None, path: str) -> int:
    import mujoco

    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, i) or f"#{i}"
             for i in range(m.nsite)]
    if tool_link is None:
        if len(names) != 1:
            raise ArmcalError(f"{path}: {len(names)} sites ({', '.join(names) or 'none'}): "
                              "give --tool-link SITE")
        return 0
    if tool_link not in names:
        raise ArmcalError(f"{path}: no site named {tool_link!r} (--tool-link); sites: "
                          f"{', '.join(names) or 'none'}")
    return names.index(tool_link)


def _joint_spec(m, jid: int, origin: np.ndarray, path: str) -> JointSpec:
    import mujoco

    name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, jid) or f"joint{jid}"
    kind = {int(mujoco.mjtJoint.mjJNT_HINGE): "revolute",
            int(mujoco.mjtJoint.mjJNT_SLIDE): "prismatic"}.get(int(m.jnt_type[jid]))
    if kind is None:
        raise ArmcalError(f"{path}: joint {name!r} on the chain is a ball or free joint; "
                          "expected hinge or slide joints")
    lo, hi = m.jnt_range[jid] if m.jnt_limited[jid] else (-np.pi, np.pi)
    if kind == "prismatic" and not m.jnt_limited[jid]:
        raise ArmcalError(f"{path}: slide joint {name!r} has no range")
    return JointSpec(name, kind, *xyz_rpy(origin), np.array(m.jnt_axis[jid]), float(lo),
                     float(hi))


def read_mjcf_arm(path, tool_link: str | None = None) -> ArmDescription:
    """The chain of the MJCF ``path`` from the world to site ``tool_link``."""
    import mujoco

    m, xml = load_mjcf(path)  # the file and every file it names, read defensively
    site = _site(m, tool_link, str(path))
    bodies, b = [], int(m.site_bodyid[site])
    while b != 0:
        bodies.append(b)
        b = int(m.body_parentid[b])
    pending, specs, owner = np.eye(4), [], {}
    for b in reversed(bodies):
        pending = pending @ _pose(m.body_pos[b], m.body_quat[b])
        for jid in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
            anchor, ref = m.jnt_pos[jid], float(m.qpos0[m.jnt_qposadr[jid]])
            origin = pending @ _translation(anchor)
            axis = np.array(m.jnt_axis[jid])
            if ref != 0.0:  # the body's pose is that at qpos = ref
                undo = np.eye(4)
                if m.jnt_type[jid] == mujoco.mjtJoint.mjJNT_HINGE:
                    undo[:3, :3] = axis_rotation(axis, np.array([-ref]))[0]
                else:
                    undo[:3, 3] = -ref * axis
                origin = origin @ undo
            specs.append(_joint_spec(m, jid, origin, str(path)))
            pending = _translation(-anchor)
        owner[b] = len(specs) - 1
    pending = pending @ _pose(m.site_pos[site], m.site_quat[site])
    arm = ArmDescription(xml.root.get("model") or "mjcf",
                         tuple(specs), *xyz_rpy(pending), source=str(path), sha256=xml.sha256,
                         tool_link=mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, site) or "",
                         gravity=np.array(m.opt.gravity))
    return _with_masses(arm, m, owner)


def _with_masses(arm: ArmDescription, m, owner: dict) -> ArmDescription:
    """The arm with each link's mass and centre of mass: every body goes to the last chain
    joint that moves it (MuJoCo's compiled masses, at qpos0 = 0)."""
    import mujoco

    if not arm.joints:
        return arm
    d = mujoco.MjData(m)
    d.qpos[:] = 0.0
    mujoco.mj_kinematics(m, d)
    link = np.full(m.nbody, -1)
    for b in range(1, m.nbody):
        link[b] = owner.get(b, link[m.body_parentid[b]])
    R, o, _ = arm.joint_frames(np.zeros((1, arm.n_joints)))
    specs = []
    for j, js in enumerate(arm.joints):
        sel = np.flatnonzero(link == j)
        mass = float(m.body_mass[sel].sum())
        com = (m.body_mass[sel] @ d.xipos[sel]) / mass if mass > 0 else o[j, 0]
        specs.append(JointSpec(js.name, js.kind, js.xyz, js.rpy, js.axis, js.lower, js.upper,
                               mass, R[j, 0].T @ (com - o[j, 0])))
    return ArmDescription(arm.name, tuple(specs), arm.tool_xyz, arm.tool_rpy, arm.source,
                          arm.sha256, arm.tool_link, arm.gravity, arm.notes)
