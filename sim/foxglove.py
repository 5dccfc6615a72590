"""Foxglove visualisation channels: link poses (/tf) and a scene of artifacts and touches.

Written as protobuf (foxglove-schemas-protobuf) into the same MCAP as the JSON ``/probe``
records; metres, as Foxglove expects. Every touch is one frame of the animation.
"""

from __future__ import annotations

import mujoco
import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp
from mcap_protobuf.schema import register_schema

from armcal.models.meshes import rotation_z_to

TOPIC_TF, TOPIC_SCENE = "/tf", "/scene"


def _ts(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _pose(pos, quat_wxyz=(1.0, 0.0, 0.0, 0.0)) -> Pose:
    w, x, y, z = (float(v) for v in quat_wxyz)
    return Pose(
        position=Vector3(x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
        orientation=Quaternion(x=x, y=y, z=z, w=w),
    )


def _color(r, g, b, a=1.0) -> Color:
    return Color(r=r, g=g, b=b, a=a)


class FoxgloveChannels:
    def __init__(self, writer, world):
        self.writer = writer
        self.world = world
        self.m = world.spec().compile()
        self.d = mujoco.MjData(self.m)
        self.tf = writer.register_channel(
            TOPIC_TF, "protobuf", register_schema(writer, FrameTransforms)
        )
        self.scene = writer.register_channel(
            TOPIC_SCENE, "protobuf", register_schema(writer, SceneUpdate)
        )
        self.seq = 0

    def _write(self, channel, msg, t):
        self.writer.add_message(channel, t, msg.SerializeToString(), t, self.seq)
        self.seq += 1

    def artifacts(self, t: int) -> None:
        ents = []
        for name, kind, *p in self.world.layout.parts:
            e = SceneEntity(timestamp=_ts(t), frame_id="world", id=f"artifact/{name}")
            if kind == "sphere":
                c, r = p
                e.spheres.append(
                    SpherePrimitive(
                        pose=_pose(c),
                        size=Vector3(x=2 * r, y=2 * r, z=2 * r),
                        color=_color(0.85, 0.85, 0.3),
                    )
                )
            elif kind in ("rod", "cone"):
                if kind == "rod":
                    a, b, r = p
                else:
                    c, axis, _, ball_r, size = p
                    a, b, r = c - 0.6 * ball_r * axis, c - (0.6 * ball_r + size) * axis, size
                a, b = np.asarray(a), np.asarray(b)
                rot = rotation_z_to(b - a)
                q = np.zeros(4)
                mujoco.mju_mat2Quat(q, rot.ravel())
                h = float(np.linalg.norm(b - a))
                e.cylinders.append(
                    CylinderPrimitive(
                        pose=_pose((a + b) / 2, q),
                        size=Vector3(x=2 * r, y=2 * r, z=h),
                        bottom_scale=1.0,
                        top_scale=1.0,
                        color=_color(0.4, 0.4, 0.45),
                    )
                )
            else:
                continue
            ents.append(e)
        self._write(self.scene, SceneUpdate(entities=ents), t)

    def _encoder_pose(self, rec):
        """(encoder joint names, their qpos) of a touch, and the bodies the arm's line joins:
        the 1P3R arm's column travel and angles, or an arm file's joints (true travel)."""
        chain = getattr(self.world, "chain", None)
        if chain is None:
            return (("d0", "theta1", "theta2", "theta3"), (rec.travel, *rec.joints_true[1:]),
                    ("carriage", "link2", "link3"))
        names = chain.arm.joint_names
        return names, rec.joints_true * self.world.travel_scales, names

    def touch(self, t: int, rec) -> None:
        m, d = self.m, self.d
        d.qpos[:] = 0
        names, values, bodies = self._encoder_pose(rec)
        for n, v in zip(names, values, strict=True):
            d.qpos[m.joint(n).qposadr[0]] = v
        comp = [j for j in range(m.njnt) if m.jnt_stiffness[j] > 0]
        for j, v in zip(comp, rec.compliance, strict=True):
            d.qpos[m.jnt_qposadr[j]] = v
        mujoco.mj_kinematics(m, d)
        tfs = [
            FrameTransform(
                timestamp=_ts(t),
                parent_frame_id="world",
                child_frame_id=m.body(b).name,
                translation=Vector3(
                    x=float(d.xpos[b][0]), y=float(d.xpos[b][1]), z=float(d.xpos[b][2])
                ),
                rotation=_pose((0, 0, 0), d.xquat[b]).orientation,
            )
            for b in range(1, m.nbody)
        ]
        self._write(self.tf, FrameTransforms(transforms=tfs), t)
        chain = [d.xpos[m.body(n).id] for n in bodies]
        pts = [*chain, d.site_xpos[m.site("probe").id]]
        arm = SceneEntity(timestamp=_ts(t), frame_id="world", id="arm")
        arm.lines.append(
            LinePrimitive(
                type=LinePrimitive.Type.LINE_STRIP,
                thickness=0.02,
                points=[Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in pts],
                color=_color(0.2, 0.4, 0.9),
            )
        )
        r = self.world.probe.ball_radius
        dot = SceneEntity(timestamp=_ts(t), frame_id="world", id=f"touch/{rec.index}")
        dot.spheres.append(
            SpherePrimitive(
                pose=_pose(rec.tip),
                size=Vector3(x=2 * r, y=2 * r, z=2 * r),
                color=_color(0.9, 0.1, 0.1),
            )
        )
        self._write(self.scene, SceneUpdate(entities=[arm, dot]), t)
