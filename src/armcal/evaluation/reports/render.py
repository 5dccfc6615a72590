"""A picture of a MuJoCo model in a few postures, with marked points (e.g. the touches).

Two renderers draw the same ``mujoco.MjModel``:

* ``mujoco``: MuJoCo's offscreen renderer. It runs in a child process with ``MUJOCO_GL=egl``
  (unless the environment names another GL back end), because the GL back end is fixed when
  ``mujoco`` is imported and a GL failure must not take the caller down. The first posture is
  opaque, the others are overlaid translucent (``mjv_addGeoms``); points are red spheres.
* ``matplotlib``: a 3-D drawing of the same geoms (spheres, cylinders, capsules, boxes) from
  ``mj_kinematics`` alone: no GL needed.

``backend`` (argument, else the environment variable ``ARMCAL_RENDER``) is ``auto`` (MuJoCo,
falling back to matplotlib when no GL is available), ``mujoco`` or ``matplotlib``. The result
says which renderer drew the picture and, for a fallback, why.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from armcal.calib.io.atomic import atomic_write_bytes

BACKENDS = ("auto", "mujoco", "matplotlib")
GHOST_ALPHA = 0.35
POINT_RGBA = (0.9, 0.05, 0.05, 1.0)
CHILD_TIMEOUT_S = 180


class RenderUnavailable(RuntimeError):
    """MuJoCo's offscreen renderer could not run here (no GL)."""


@dataclass(frozen=True)
class Rendered:
    """backend: ``mujoco`` | ``matplotlib``; detail: one line for a caption."""

    backend: str
    detail: str


@dataclass(frozen=True)
class View:
    """A camera looking at ``lookat`` (3,) [m] from ``distance`` [m]; MuJoCo's azimuth and
    elevation [deg] (elevation < 0 looks down)."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float = 135.0
    elevation: float = -25.0


def stage(spec: mujoco.MjSpec, floor_z: float) -> mujoco.MjSpec:
    """Add a floor at ``floor_z`` [m], a sky gradient and light to ``spec`` (for pictures)."""
    spec.add_texture(name="armcal_sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.97, 0.97, 1.0],
                     rgb2=[0.72, 0.76, 0.85], width=256, height=256)
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.9, 0.9, 0.01],
                            pos=[0.0, 0.0, floor_z], rgba=[0.86, 0.86, 0.88, 1.0],
                            contype=0, conaffinity=0)
    spec.worldbody.add_light(pos=[0.3, -0.6, 1.6], dir=[-0.2, 0.4, -1.0],
                             diffuse=[0.55, 0.55, 0.55])
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    return spec


def fit_view(model: mujoco.MjModel, qposes: np.ndarray, points: np.ndarray) -> View:
    """A view that frames every body in every posture and every point."""
    d = mujoco.MjData(model)
    pts = [np.asarray(points, float).reshape(-1, 3)]
    for q in qposes:
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        keep = model.geom_type != int(mujoco.mjtGeom.mjGEOM_PLANE)
        pts += [d.xpos[1:], d.geom_xpos[keep]]
    p = np.vstack(pts)
    lo, hi = p.min(0), p.max(0)
    return View(tuple(float(v) for v in (lo + hi) / 2), float(1.7 * np.max(hi - lo)) + 0.1)


def qposes_for(model: mujoco.MjModel, postures: np.ndarray,
               names=("d0", "theta1", "theta2", "theta3")) -> np.ndarray:
    """(K, nq) qpos: ``postures`` (K, len(names)) in qpos units set by joint name, the rest
    at qpos0 (e.g. compliance dofs at rest)."""
    adr = [model.joint(n).qposadr[0] for n in names]
    out = np.tile(model.qpos0, (len(postures), 1))
    out[:, adr] = postures
    return out


# ---------------------------------------------------------------------------- MuJoCo path
def _child_env() -> dict:
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "egl")
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    return env


def render_mujoco(model, qposes, points, view: View, size=(800, 600)) -> np.ndarray:
    """(H, W, 3) uint8 image from MuJoCo's offscreen renderer (in a child process)."""
    with tempfile.TemporaryDirectory(prefix="armcal-render-") as tmp:
        t = Path(tmp)
        mujoco.mj_saveModel(model, str(t / "model.mjb"), None)
        np.save(t / "qpos.npy", np.asarray(qposes, float))
        np.save(t / "points.npy", np.asarray(points, float).reshape(-1, 3))
        (t / "args.json").write_text(json.dumps({"size": list(size), "view": view.__dict__,
                                                 "point_radius": view.distance / 250}))
        try:
            res = subprocess.run([sys.executable, "-c", CHILD_CODE, str(t)], env=_child_env(),
                                 capture_output=True, text=True, timeout=CHILD_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise RenderUnavailable(f"renderer timed out after {CHILD_TIMEOUT_S} s") from None
        if res.returncode != 0 or not (t / "image.npy").exists():
            lines = [x for x in (res.stderr or "").strip().splitlines() if x.strip()]
            raise RenderUnavailable(lines[-1] if lines else f"exit status {res.returncode}")
        return np.load(t / "image.npy")


#: what the child process runs (a function call, not a command line: no module of the package
#: is a program of its own)
CHILD_CODE = ("import sys; from armcal.evaluation.reports.render import render_child; "
              "render_child(sys.argv[1])")


def render_child(tmp: str) -> None:
    """The child process of :func:`render_mujoco`: render the files in ``tmp`` into
    ``tmp/image.npy``."""
    t = Path(tmp)
    args = json.loads((t / "args.json").read_text())
    m = mujoco.MjModel.from_binary_path(str(t / "model.mjb"))
    w, h = args["size"]
    m.vis.global_.offwidth, m.vis.global_.offheight = max(w, 640), max(h, 480)
    renderer = mujoco.Renderer(m, h, w)
    cam = mujoco.MjvCamera()
    v = args["view"]
    cam.lookat[:], cam.distance = v["lookat"], v["distance"]
    cam.azimuth, cam.elevation = v["azimuth"], v["elevation"]
    opt, pert = mujoco.MjvOption(), mujoco.MjvPerturb()
    datas = []
    for q in np.load(t / "qpos.npy"):
        d = mujoco.MjData(m)
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        datas.append(d)
    renderer.update_scene(datas[0], camera=cam, scene_option=opt)
    scn = renderer.scene
    for d in datas[1:]:
        start = scn.ngeom
        mujoco.mjv_addGeoms(m, d, opt, pert, mujoco.mjtCatBit.mjCAT_DYNAMIC, scn)
        for i in range(start, scn.ngeom):
            scn.geoms[i].rgba[3] = GHOST_ALPHA
    r = args["point_radius"]
    for p in np.load(t / "points.npy"):
        if scn.ngeom >= scn.maxgeom:
            break
        mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, [r, 0, 0], p,
                            np.eye(3).ravel(), np.array(POINT_RGBA, dtype=np.float32))
        scn.ngeom += 1
    np.save(t / "image.npy", renderer.render())
    renderer.close()


# ------------------------------------------------------------------------ matplotlib path
def _surface(ax, x, y, z, rgba, alpha):
    ax.plot_surface(x, y, z, color=rgba[:3], alpha=alpha * rgba[3], linewidth=0, shade=True)


def _draw_geom(ax, m, d, g, alpha):
    kind, size = int(m.geom_type[g]), m.geom_size[g]
    pos, mat, rgba = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_rgba[g]
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(0, np.pi, 9))
    if kind == int(mujoco.mjtGeom.mjGEOM_SPHERE):
        r = size[0]
        local = np.stack([r * np.cos(u) * np.sin(v), r * np.sin(u) * np.sin(v), r * np.cos(v)])
    elif kind in (int(mujoco.mjtGeom.mjGEOM_CYLINDER), int(mujoco.mjtGeom.mjGEOM_CAPSULE)):
        a, zz = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(-size[1], size[1], 2))
        local = np.stack([size[0] * np.cos(a), size[0] * np.sin(a), zz])
    elif kind == int(mujoco.mjtGeom.mjGEOM_BOX):
        from mpl_toolkits.mplot3d.art3d import Poly3DCollection

        c = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size
        c = c @ mat.T + pos
        faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4],
                 [1, 3, 7, 5]]
        ax.add_collection3d(Poly3DCollection([c[f] for f in faces], color=rgba[:3],
                                             alpha=alpha * rgba[3]))
        return
    else:
        return
    world = np.einsum("ij,j...->i...", mat, local) + pos[:, None, None]
    _surface(ax, *world, rgba, alpha)


def draw_matplotlib(ax, model, qposes, points, view: View) -> None:
    """Draw the model's visible geoms (groups 0-2) in every posture, and the points, on a 3-D
    matplotlib axis; the first posture opaque, the others translucent."""
    d = mujoco.MjData(model)
    for k, q in enumerate(qposes):
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        for g in range(model.ngeom):
            static = model.geom_bodyid[g] == 0
            if (static and k > 0) or model.geom_group[g] > 2 or model.geom_rgba[g][3] == 0:
                continue
            _draw_geom(ax, model, d, g, 1.0 if (k == 0 or static) else GHOST_ALPHA)
    p = np.asarray(points, float).reshape(-1, 3)
    if len(p):
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=6, color=POINT_RGBA[:3], depthshade=False)
    c, r = np.array(view.lookat), view.distance / 3.4
    ax.set(xlim=(c[0] - r, c[0] + r), ylim=(c[1] - r, c[1] + r), zlim=(c[2] - r, c[2] + r),
           xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=-view.elevation, azim=view.azimuth + 180)


# ------------------------------------------------------------------------------ the picture
def _choose(backend: str | None) -> str:
    b = (backend or os.environ.get("ARMCAL_RENDER") or "auto").strip().lower()
    if b not in BACKENDS:
        raise ValueError(f"renderer {b!r}: expected one of {', '.join(BACKENDS)}")
    return b


def render_png(model, qposes, points, out, title: str = "", backend: str | None = None,
               size=(800, 600)) -> Rendered:
    """Write a PNG of ``model`` in ``qposes`` (K, nq) with ``points`` (N, 3) [m] marked.

    Returns which renderer drew it (see the module docstring for ``backend``); with
    ``backend='mujoco'`` a missing GL raises :class:`RenderUnavailable`.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    choice = _choose(backend)
    view = fit_view(model, qposes, points)
    image, reason = None, "forced (ARMCAL_RENDER / backend argument)"
    if choice in ("auto", "mujoco"):
        try:
            image = render_mujoco(model, qposes, points, view, size)
        except RenderUnavailable as e:
            if choice == "mujoco":
                raise
            reason = f"MuJoCo rendering unavailable: {e}"
    dpi = 100
    fig = plt.figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    if image is not None:
        ax = fig.add_axes((0, 0, 1, 0.9))
        ax.imshow(image)
        ax.set_axis_off()
        gl = _child_env()["MUJOCO_GL"]
        done = Rendered("mujoco", f"MuJoCo offscreen renderer (MUJOCO_GL={gl})")
    else:
        ax = fig.add_subplot(projection="3d")
        draw_matplotlib(ax, model, qposes, points, view)
        done = Rendered("matplotlib", f"matplotlib 3-D drawing ({reason})")
    fig.suptitle(f"{title}\n{done.detail}" if title else done.detail, fontsize=9)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    atomic_write_bytes(out, buf.getvalue())
    return done
