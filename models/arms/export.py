"""A calibrated general arm as URDF (each joint's ``<origin>`` updated) and as MJCF.

Any geometric model of a general arm (:mod:`armcal.calib.kinematics.general`) collapses
(:func:`armcal.calib.kinematics.fk.collapse`) into constant segments between its joints,
``K_0 M_0(q_0) K_1 ... M_{n-1}(q_{n-1}) K_n``, each motion about (along) one local axis.
Re-expressed so that every joint moves about the arm's own axis (``origin_j = A_{j-1} K_j
A_j^T`` with ``A_j e_axis = axis_j``), the segments are URDF joint origins; for the ``rpy``
model they are exactly its calibrated origins.

URDF: when the arm was read from a URDF, that file is rewritten with only the chain's
origins changed (everything else -- meshes, other joints, limits -- kept): a moving joint
that had fixed joints folded into it gets ``origin = (fixed prefix)^-1 origin_j``, the last
fixed joint before the tool link takes up the tool offset. Otherwise a URDF of the chain is
written (links ``base_link``, ``<joint>_link``, the tool link). MJCF: bodies ``<joint>_link``
nested in chain order, hinge/slide joints with the arm's axes and ranges, site ``<tool
link>``; masses from the arm, else a small placeholder inertia (the file is kinematic).
A joint gain (a POE column scale) and error terms have no counterpart: the gain is refused,
the terms are named in the returned notes.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import atomic_write_text
from armcal.calib.kinematics.arm import ArmDescription, rpy_from_matrix, transform
from armcal.calib.kinematics.fk import collapse
from armcal.calib.kinematics.general import motion_frames
from armcal.models.export.stage import add_stage
from armcal.models.export.urdf import joint_limits

PLACEHOLDER_MASS = 1e-3  # [kg]: MuJoCo needs a mass on every moving body


def calibrated_origins(model, params) -> tuple[list[np.ndarray], np.ndarray]:
    """(origins (n, 4, 4) per joint in the arm's URDF convention, tool (4, 4)) of a general
    geometric ``model`` at ``params`` (SI); the tool frame keeps the arm's tool rotation."""
    Ks, _, _, gains = collapse(model.chain, np.asarray(params, float)[None])
    if not np.allclose(gains[0], 1.0, rtol=0, atol=0):
        raise ArmcalError(f"{model.name}: a joint gain (scale) of {gains[0]} has no URDF/MJCF "
                          "counterpart")
    prev = np.eye(3)
    origins = []
    for j, (_, A) in enumerate(motion_frames(model)):
        T = np.eye(4)
        T[:3, :] = Ks[0, j]
        L, Rr = np.eye(4), np.eye(4)
        L[:3, :3], Rr[:3, :3] = prev, A.T
        origins.append(L @ T @ Rr)
        prev = A
    tool = transform(prev @ Ks[0, -1][:, 3], model.arm.tool_rpy)
    return origins, tool


def _set_origin(el: ET.Element, T: np.ndarray) -> None:
    o = el.find("origin")
    if o is None:
        o = ET.SubElement(el, "origin")
    o.set("xyz", " ".join(repr(float(v)) for v in T[:3, 3]))
    o.set("rpy", " ".join(repr(float(v)) for v in rpy_from_matrix(T[:3, :3])))


def _updated_urdf(arm: ArmDescription, origins, tool) -> str:
    """The arm's own URDF with the chain's origins updated."""
    from .urdf import read_urdf_chain

    chain = read_urdf_chain(arm.source, arm.tool_link)
    if chain.arm.sha256 != arm.sha256:
        raise ArmcalError(f"{arm.source}: changed since the calibration (sha256 differs)")
    for j, (_, prefix) in enumerate(chain.prefixes):
        _set_origin(chain.joints[arm.joints[j].name].element, np.linalg.inv(prefix) @ origins[j])
    if not chain.tool_fixed:
        if not np.allclose(tool[:3, 3], 0.0, atol=1e-15):
            raise ArmcalError(f"{arm.source}: the tool link {arm.tool_link!r} is the last "
                              "moving joint's child: no fixed joint to hold the calibrated "
                              "tool offset")
    else:
        before = np.eye(4)
        for name in chain.tool_fixed[:-1]:
            before = before @ chain.joints[name].origin
        _set_origin(chain.joints[chain.tool_fixed[-1]].element, np.linalg.inv(before) @ tool)
    ET.indent(chain.root)
    return '<?xml version="1.0"?>\n' + ET.tostring(chain.root, encoding="unicode") + "\n"


def _new_urdf(arm: ArmDescription, origins, tool, name: str) -> str:
    robot = ET.Element("robot", name=name)
    links = ["base_link"] + [f"{j.name}_link" for j in arm.joints] + [arm.tool_link]
    ET.SubElement(robot, "link", name=links[0])
    for j, js in enumerate(arm.joints):
        el = ET.SubElement(robot, "joint", name=js.name, type=js.kind)
        ET.SubElement(el, "parent", link=links[j])
        ET.SubElement(el, "child", link=links[j + 1])
        _set_origin(el, origins[j])
        ET.SubElement(el, "axis", xyz=" ".join(repr(float(v)) for v in js.axis))
        effort, velocity = joint_limits(js.kind)
        ET.SubElement(el, "limit", lower=repr(js.lower), upper=repr(js.upper),
                      effort=repr(effort), velocity=repr(velocity))
        link = ET.SubElement(robot, "link", name=links[j + 1])
        if js.mass is not None:
            inertial = ET.SubElement(link, "inertial")
            ET.SubElement(inertial, "origin", xyz=" ".join(repr(float(v)) for v in js.com),
                          rpy="0 0 0")
            ET.SubElement(inertial, "mass", value=repr(js.mass))
    el = ET.SubElement(robot, "joint", name=f"{arm.tool_link}_joint", type="fixed")
    ET.SubElement(el, "parent", link=links[-2])
    ET.SubElement(el, "child", link=links[-1])
    _set_origin(el, tool)
    ET.SubElement(robot, "link", name=links[-1])
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def urdf_text(model, params, name: str = "calibrated") -> str:
    """The calibrated arm's URDF (see the module docstring)."""
    arm = model.arm
    origins, tool = calibrated_origins(model, params)
    if str(arm.source).lower().endswith(".urdf"):
        return _updated_urdf(arm, origins, tool)
    return _new_urdf(arm, origins, tool, name)


def mjcf_text(model, params, name: str = "calibrated") -> str:
    """The calibrated arm as MJCF (MjSpec; values with 17 significant digits)."""
    import mujoco

    from armcal.models.builder import quat

    arm = model.arm
    origins, tool = calibrated_origins(model, params)
    spec = mujoco.MjSpec()
    spec.modelname = name
    spec.compiler.degree = False
    spec.compiler.savecompiled = False
    parent = spec.worldbody
    for j, js in enumerate(arm.joints):
        T = origins[j]
        body = parent.add_body(name=f"{js.name}_link", pos=T[:3, 3], quat=quat(T[:3, :3]))
        kind = mujoco.mjtJoint.mjJNT_SLIDE if js.kind == "prismatic" else \
            mujoco.mjtJoint.mjJNT_HINGE
        body.add_joint(name=js.name, type=kind, axis=js.axis, limited=True,
                       range=[js.lower, js.upper])
        body.explicitinertial = True
        body.mass = js.mass if js.mass else PLACEHOLDER_MASS
        body.ipos = js.com if js.com is not None else np.zeros(3)
        body.inertia = [1e-6, 1e-6, 1e-6]
        parent = body
    parent.add_site(name=arm.tool_link, pos=tool[:3, 3], quat=quat(tool[:3, :3]))
    reach = float(sum(np.linalg.norm(T[:3, 3]) for T in origins) + np.linalg.norm(tool[:3, 3]))
    add_stage(spec, min(0.0, float(origins[0][2, 3])), reach)  # the floor under the base
    spec.compile()
    return spec.to_xml()


def export_general(cal, mjcf: str | None = None, urdf: str | None = None) -> tuple[list, list]:
    """Write the calibrated arm of ``cal`` (a general-arm Calibration); returns (written
    paths, notes: what the files cannot hold)."""
    model = cal.model.base
    params = np.asarray(cal.params[: cal.model.n_base], dtype=float)
    notes = []
    if cal.model.terms:
        notes.append(f"error terms {', '.join(cal.model.terms)} are not in the files (the "
                     f"geometry of {model.name} is)")
    out = {}
    if urdf:
        out[urdf] = urdf_text(model, params)
    if mjcf:
        out[mjcf] = mjcf_text(model, params)
    for path, text in out.items():
        atomic_write_text(path, text)
    return list(out), notes
