"""What an exported MJCF needs to be seen when opened: a directional light from above and a
floor plane under the arm (visual only: no contact, no mass), so that MuJoCo's viewer or an
offscreen render shows the arm lit on a floor instead of a black picture."""

from __future__ import annotations

import mujoco

#: the floor's colour and its half-size beyond the arm's reach [m]
FLOOR_RGBA = (0.55, 0.57, 0.6, 1.0)
FLOOR_MARGIN_M = 1.0
LIGHT_DIFFUSE = (0.8, 0.8, 0.8)
LIGHT_AMBIENT = (0.3, 0.3, 0.3)


def add_stage(spec: mujoco.MjSpec, floor_z: float, reach: float) -> None:
    """A floor plane at height ``floor_z`` [m] (half-size ``reach`` + FLOOR_MARGIN_M) and a
    directional light shining down from above the arm."""
    half = float(reach) + FLOOR_MARGIN_M
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                            pos=[0.0, 0.0, float(floor_z)], size=[half, half, 0.05],
                            rgba=list(FLOOR_RGBA), contype=0, conaffinity=0, group=2)
    spec.worldbody.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                             pos=[0.0, 0.0, float(floor_z) + 2.0 * half], dir=[0.3, 0.2, -1.0],
                             diffuse=list(LIGHT_DIFFUSE), ambient=list(LIGHT_AMBIENT),
                             castshadow=False)
