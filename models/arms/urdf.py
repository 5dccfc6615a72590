"""A URDF as an arm: the chain from the root link to the tool link.

Read (docs/arms.md): every ``<joint>`` on the path from the root link (the one link that is
no joint's child) to ``--tool-link`` -- its type, ``<origin xyz rpy>`` (zeros when absent),
``<axis xyz>``, ``<limit lower upper>`` -- and every link's ``<inertial>`` (mass and origin).
Fixed joints are folded into the next moving joint's origin, or after the last one into the
tool offset. ``continuous`` joints are revolute with the range [-pi, pi].

Refused, in one line: a file that is not URDF, no path to the tool link, several leaves when
``--tool-link`` is not given (they are listed), a moving joint on the chain without
``<axis>`` (URDF's implicit (1 0 0) is not guessed) or ``<limit>``, a ``<mimic>`` joint on the
chain, a joint type other than revolute, continuous, prismatic and fixed on the chain, an
unknown joint type anywhere. Joints off the chain (e.g. a gripper's finger and its mimic) are
ignored, except that the links they carry count towards the masses.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.kinematics.arm import ArmDescription, JointSpec, transform, xyz_rpy

from .xmlsafe import read_xml

URDF_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
CHAIN_TYPES = ("revolute", "continuous", "prismatic", "fixed")


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str
    parent: str
    child: str
    origin: np.ndarray  # (4, 4)
    element: ET.Element


@dataclass(frozen=True)
class UrdfChain:
    """An arm read from a URDF and where its parts sit in the file (for the export).

    prefixes: per moving joint, the fixed joints folded into its origin (names) and their
    product (4, 4); tool_fixed: the fixed joints from the last moving joint to the tool link.
    """

    arm: ArmDescription
    root: ET.Element
    joints: dict
    path: tuple
    prefixes: tuple
    tool_fixed: tuple


def _floats(el, attr: str, n: int, default, where: str) -> np.ndarray:
    text = el.get(attr) if el is not None else None
    if text is None:
        return np.array(default, dtype=float)
    try:
        v = np.array([float(t) for t in text.split()])
    except ValueError:
        v = np.zeros(0)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ArmcalError(f"{where}: {attr}={text!r}: expected {n} finite numbers")
    return v


def _joints(root: ET.Element, path: str) -> dict[str, UrdfJoint]:
    out = {}
    for el in root.findall("joint"):
        name = el.get("name") or ""
        kind = el.get("type") or ""
        where = f"{path}: joint {name!r}"
        if kind not in URDF_TYPES:
            raise ArmcalError(f"{where}: unknown joint type {kind!r}; expected one of "
                              f"{', '.join(URDF_TYPES)}")
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None or not parent.get("link") or not child.get("link"):
            raise ArmcalError(f"{where}: expected <parent link=...> and <child link=...>")
        o = el.find("origin")
        T = transform(_floats(o, "xyz", 3, [0, 0, 0], where), _floats(o, "rpy", 3, [0, 0, 0],
                                                                       where))
        if name in out:
            raise ArmcalError(f"{where}: two joints have this name")
        out[name] = UrdfJoint(name, kind, parent.get("link"), child.get("link"), T, el)
    return out


def _chain_path(links: list[str], joints: dict, tool_link: str | None, path: str):
    """(root link, tool link, joints from the root to the tool in order)."""
    by_child = {}
    for j in joints.values():
        if j.child in by_child:
            raise ArmcalError(f"{path}: link {j.child!r} is the child of two joints: not a tree")
        by_child[j.child] = j
    roots = [lk for lk in links if lk not in by_child]
    if not roots:
        raise ArmcalError(f"{path}: no root link (every link is a joint's child)")
    if len(roots) > 1 and tool_link is not None and tool_link in links:
        raise ArmcalError(f"{path}: no path from the root link {roots[0]!r} to {tool_link!r}: "
                          f"the links form several unconnected trees (roots "
                          f"{', '.join(roots)})")
    if len(roots) > 1:
        raise ArmcalError(f"{path}: expected one root link (no joint's child), got {roots}")
    if tool_link is None:
        parents = {j.parent for j in joints.values()}
        leaves = [lk for lk in links if lk not in parents]
        if len(leaves) != 1:
            raise ArmcalError(f"{path}: several leaf links ({', '.join(leaves)}): give "
                              "--tool-link NAME")
        tool_link = leaves[0]
    if tool_link not in links:
        raise ArmcalError(f"{path}: no link named {tool_link!r} (--tool-link); links: "
                          f"{', '.join(links)}")
    chain, link = [], tool_link
    while link in by_child:
        j = by_child[link]
        chain.append(j)
        link = j.parent
        if len(chain) > len(joints):
            raise ArmcalError(f"{path}: the joints form a loop")
    if link != roots[0]:
        raise ArmcalError(f"{path}: no path from the root link {roots[0]!r} to {tool_link!r}")
    return roots[0], tool_link, chain[::-1]


def _moving_joint(j: UrdfJoint, origin: np.ndarray, path: str) -> JointSpec:
    where = f"{path}: joint {j.name!r} ({j.kind}, on the chain)"
    if j.kind not in CHAIN_TYPES:
        raise ArmcalError(f"{where}: a {j.kind} joint cannot be calibrated as one axis; "
                          f"expected {', '.join(CHAIN_TYPES)}")
    if j.element.find("mimic") is not None:
        raise ArmcalError(f"{where}: is a <mimic> joint: its motion follows another joint, "
                          "which a serial chain of independent joints cannot represent")
    axis = j.element.find("axis")
    if axis is None or axis.get("xyz") is None:
        raise ArmcalError(f"{where}: has no <axis xyz=...>; write the axis out (URDF's "
                          "implicit default 1 0 0 is not guessed)")
    w = _floats(axis, "xyz", 3, None, where)
    if j.kind == "continuous":
        lo, hi = -math.pi, math.pi
    else:
        lim = j.element.find("limit")
        if lim is None or lim.get("lower") is None or lim.get("upper") is None:
            raise ArmcalError(f"{where}: expected <limit lower=... upper=...>")
        lo, hi = (float(_floats(lim, k, 1, None, where)[0]) for k in ("lower", "upper"))
    kind = "prismatic" if j.kind == "prismatic" else "revolute"
    try:
        return JointSpec(j.name, kind, *xyz_rpy(origin), w, lo, hi)
    except ArmcalError as e:
        raise ArmcalError(f"{path}: {e}") from None


def _inertials(root: ET.Element, path: str) -> dict[str, tuple[float, np.ndarray]]:
    """link -> (mass [kg], centre of mass (3,) in the link frame [m])."""
    out = {}
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        where = f"{path}: link {link.get('name')!r} <inertial>"
        mass = inertial.find("mass")
        m = float(_floats(mass, "value", 1, [0.0], where)[0]) if mass is not None else 0.0
        o = inertial.find("origin")
        out[link.get("name")] = (m, _floats(o, "xyz", 3, [0, 0, 0], where))
    return out


def _link_masses(joints: dict, chain: list, moving: list[int], inertials: dict):
    """Per moving joint, (mass, com in its frame) of everything it moves up to the next
    moving joint (its fixed descendants and the subtrees of joints off the chain, at their
    zero), or (None, None) when none of those links has an <inertial>."""
    children: dict[str, list[UrdfJoint]] = {}
    for j in joints.values():
        children.setdefault(j.parent, []).append(j)
    on_chain = {j.name for j in chain}
    out = []
    for k, idx in enumerate(moving):
        stop = chain[moving[k + 1]].name if k + 1 < len(moving) else None
        total, moment, known = 0.0, np.zeros(3), False
        stack = [(chain[idx].child, np.eye(4))]
        while stack:
            link, T = stack.pop()
            if link in inertials:
                m, c = inertials[link]
                total, moment, known = total + m, moment + m * (T[:3, :3] @ c + T[:3, 3]), True
            for j in children.get(link, []):
                if j.name == stop or (j.name in on_chain and j.kind != "fixed"):
                    continue
                stack.append((j.child, T @ j.origin))
        out.append((total, moment / total if total > 0 else np.zeros(3)) if known
                   else (None, None))
    return out


def read_urdf_chain(path, tool_link: str | None = None) -> UrdfChain:
    """The chain of the URDF ``path`` to ``tool_link`` (see the module docstring)."""
    xml = read_xml(path)
    root = xml.root
    if root.tag != "robot":
        raise ArmcalError(f"{path}: not a URDF (root element <{root.tag}>, expected <robot>)")
    links = [lk.get("name") for lk in root.findall("link")]
    joints = _joints(root, str(path))
    _, tool, chain = _chain_path(links, joints, tool_link, str(path))
    pending, names, specs, prefixes, moving = np.eye(4), [], [], [], []
    for i, j in enumerate(chain):
        if j.kind == "fixed":
            pending, names = pending @ j.origin, names + [j.name]
            continue
        specs.append(_moving_joint(j, pending @ j.origin, str(path)))
        prefixes.append((tuple(names), pending))
        moving.append(i)
        pending, names = np.eye(4), []
    inertials = _inertials(root, str(path))
    masses = _link_masses(joints, chain, moving, inertials)
    specs = [JointSpec(s.name, s.kind, s.xyz, s.rpy, s.axis, s.lower, s.upper, m, c)
             for s, (m, c) in zip(specs, masses, strict=True)]
    notes = ()
    if not inertials:
        notes = (f"{path}: no <inertial> in the file: link masses unknown (the elastic term "
                 "uses lumped coefficients; compliance needs masses)",)
    elif not all(s.mass is not None for s in specs):
        notes = (f"{path}: some links on the chain have no <inertial>: their masses are "
                 "unknown (the elastic term uses lumped coefficients)",)
    arm = ArmDescription(root.get("name") or "robot", tuple(specs), *xyz_rpy(pending),
                         source=str(path), sha256=xml.sha256, tool_link=tool, notes=notes)
    return UrdfChain(arm, root, joints, tuple(j.name for j in chain), tuple(prefixes),
                     tuple(names))


def read_urdf_arm(path, tool_link: str | None = None) -> ArmDescription:
    return read_urdf_chain(path, tool_link).arm
