"""Express one model's geometry in another model: fit the target model to exact tips."""

from __future__ import annotations

import numpy as np

from ..linalg.subspace import RCOND
from .models import MODELS, KinematicModel


def fit_to_tips(model: KinematicModel, start: np.ndarray, joints: np.ndarray,
                tips: np.ndarray, iterations: int = 50, free: np.ndarray | None = None):
    """Parameters of ``model`` whose probe positions best match ``tips`` (N, 3) at ``joints``.

    Gauss-Newton in column-scaled units with minimum-norm steps (unidentifiable directions
    stay at ``start``). Returns (params, rms residual [m]).
    """
    x = np.asarray(start, dtype=float).copy()
    free = np.ones(model.n_params, bool) if free is None else np.asarray(free, bool)
    s = model.column_scales[free]
    rms_prev = np.inf
    for _ in range(iterations):
        P, J = model.jacobian_params(x, joints)
        r = (P - tips).reshape(-1)
        Js = J[..., free].reshape(-1, free.sum()) * s
        rms = float(np.sqrt(np.mean(r**2)))
        if rms < 1e-15 or rms > rms_prev * (1 - 1e-9):
            break
        rms_prev = rms
        dz = np.linalg.lstsq(Js, -r, rcond=RCOND)[0]
        x[free] += s * dz
    P = model.tips(x, joints)
    return x, float(np.sqrt(np.mean(np.sum((P - tips) ** 2, axis=-1))))


def convert(source: KinematicModel, source_params: np.ndarray, target: KinematicModel,
            target_start: np.ndarray, joint_ranges: np.ndarray, n: int = 400, seed: int = 0):
    """Target-model parameters reproducing the source model's probe positions over the joint
    ranges (n random configurations). Returns (params, rms [m])."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(joint_ranges[:, 0], joint_ranges[:, 1], size=(n, len(joint_ranges)))
    return fit_to_tips(target, target_start, q, source.tips(source_params, q))


def rpy_plus_from_rpy(rpy: np.ndarray, tilt_x: float = 0.0, tilt_y: float = 0.0,
                      scale: float = 0.0) -> np.ndarray:
    """The rpy+ parameters (27,) of an RPY arm (24,) whose column travels along
    ``Rx(tilt_x) Ry(tilt_y) e_z`` of frame 0 with scale error ``scale`` (exact: rpy+ is RPY
    with joint 0's travel tilt and scale added)."""
    rpy_m, plus = MODELS["rpy"], MODELS["rpy+"]
    x = np.zeros(plus.n_params)
    x[[plus.index(n) for n in rpy_m.names]] = np.asarray(rpy, dtype=float)
    x[[plus.index("tilt_x_0"), plus.index("tilt_y_0"), plus.index("scale_0")]] = (
        tilt_x, tilt_y, scale)
    return x
