"""The exported arm as MJCF, built with ``mujoco.MjSpec``.

A floor and a light (:mod:`armcal.models.export.stage`) make it render lit. Body
``carriage`` sits at K_0 with slide ``d0``; ``link1..3`` at K_1..K_3 (in the parent's
frame) with hinges ``theta1..3``; site ``probe`` at K_4 in ``link3``. ``<custom>`` holds
``armcal_joint_gain`` (numeric, 4: qpos = gain x reading) and ``armcal_carried`` (text: the
carried terms as JSON). ``spec.compiler.savecompiled = False`` makes ``to_xml`` write the
values as given, with 17 significant digits (the compiled form keeps only ~6); the text is
compiled again and compared with the in-memory model before it is written.
"""

from __future__ import annotations

import mujoco
import numpy as np

from armcal.models.builder import quat

from .chain import JOINTS, ArmExport, Visual, carried_json
from .stage import add_stage

GAIN_NUMERIC, CARRIED_TEXT = "armcal_joint_gain", "armcal_carried"
_GEOM = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
         "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE}


def _add_visual(body, v: Visual) -> None:
    kw = {"pos": v.a} if v.b is None else {"fromto": [*v.a, *v.b]}
    body.add_geom(type=_GEOM[v.kind], size=[v.radius, 0, 0], rgba=list(v.rgba), contype=0,
                  conaffinity=0, group=v.group, **kw)


def _set_inertial(body, mp) -> None:
    body.explicitinertial = True
    body.mass = mp.mass
    body.ipos = mp.com
    body.iquat = [1.0, 0.0, 0.0, 0.0]
    body.fullinertia = mp.fullinertia()


def build_spec(ex: ArmExport) -> mujoco.MjSpec:
    """The MjSpec of ``ex`` (rigid, contacts off, visual geoms only)."""
    spec = mujoco.MjSpec()
    spec.modelname = ex.name
    spec.compiler.degree = False
    spec.compiler.savecompiled = False
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    for v in ex.visuals[0]:
        _add_visual(spec.worldbody, v)
    parent = spec.worldbody
    for j, name in enumerate(JOINTS):
        K = ex.frames[j]
        body = parent.add_body(name=("carriage", "link1", "link2", "link3")[j], pos=K[:3, 3],
                               quat=quat(K[:3, :3]))
        axis = np.zeros(3)
        axis[ex.axes[j]] = 1.0
        body.add_joint(name=name, axis=axis, limited=True, range=ex.gain[j] * ex.ranges[j],
                       type=mujoco.mjtJoint.mjJNT_SLIDE if j == 0 else mujoco.mjtJoint.mjJNT_HINGE)
        _set_inertial(body, ex.masses[j])
        for v in ex.visuals[j + 1]:
            _add_visual(body, v)
        parent = body
    K = ex.frames[4]
    parent.add_site(name="probe", pos=K[:3, 3], quat=quat(K[:3, :3]),
                    size=[ex.probe_radius, 0, 0])
    add_stage(spec, ex.floor_z, ex.reach)
    spec.add_numeric(name=GAIN_NUMERIC, data=[float(g) for g in ex.gain], size=4)
    spec.add_text(name=CARRIED_TEXT, data=carried_json(ex.carried))
    return spec


def _same(m: mujoco.MjModel, n: mujoco.MjModel) -> bool:
    fields = ("body_pos", "body_quat", "jnt_axis", "jnt_range", "site_pos", "site_quat",
              "numeric_data")
    return all(np.array_equal(getattr(m, f), getattr(n, f)) for f in fields)


def mjcf_text(ex: ArmExport) -> str:
    """The MJCF text of ``ex``; raises RuntimeError if reading it back changes a number."""
    spec = build_spec(ex)
    model = spec.compile()
    text = spec.to_xml()
    if not _same(model, mujoco.MjModel.from_xml_string(text)):
        raise RuntimeError("MJCF text does not reproduce the compiled model bit for bit")
    return text
