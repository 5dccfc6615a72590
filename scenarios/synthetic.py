"""Kinematic-only synthetic touches (no MuJoCo): for tests, benchmarks and the bundled example.

The true arm is a calib model with known parameters; touches are solved by damped
Newton IK of that model onto points of ideal spheres, with encoder noise added to the
readings. The physical simulator (``sim``) replaces this for everything but unit tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib import get_model
from calib.io import ProbeData

ARCSEC = np.pi / (180 * 3600)
DEFAULT_CENTRES = np.array([
    [0.30, -0.20, 0.10],
    [0.10, 0.35, 0.20],
    [-0.30, 0.10, 0.15],
    [0.35, 0.25, 0.00],
])


@dataclass(frozen=True)
class SyntheticSet:
    data: ProbeData  # measured joints
    true_joints: np.ndarray  # (N, 4)
    true_params: np.ndarray
    centres: np.ndarray  # (S, 3) [m]
    radius: float  # probe-centre radius [m]
    model_name: str


def perturb(model_name: str, nominal: np.ndarray, rng: np.random.Generator,
            angle_sigma: float = np.radians(0.05), length_sigma: float = 0.05e-3,
            ratio_sigma: float = 0.0) -> np.ndarray:
    """Nominal parameters plus normal errors of the given sizes (SI)."""
    m = get_model(model_name)
    sig = np.array([{"angle": angle_sigma, "length": length_sigma, "ratio": ratio_sigma}[p.kind]
                    for p in m.parameters])
    return np.asarray(nominal, dtype=float) + sig * rng.normal(size=m.n_params)


def solve_ik(model_name: str, params: np.ndarray, target: np.ndarray, q0: np.ndarray,
             joint_ranges: np.ndarray, iterations: int = 60, tol: float = 1e-13):
    """Revolute joints solving tip(q) = target with d0 held at q0[0]; None if not reached."""
    m = get_model(model_name)
    q = np.array(q0, dtype=float)
    for _ in range(iterations):
        P, Jq = m.jacobian_joints(params, q[None])
        e = target - P[0]
        if np.linalg.norm(e) < tol:
            break
        J = Jq[0][:, 1:]
        q[1:] += np.linalg.solve(J.T @ J + 1e-12 * np.eye(3), J.T @ e)
    else:
        return None
    if np.any(q < joint_ranges[:, 0]) or np.any(q > joint_ranges[:, 1]):
        return None
    return q


def sphere_touches(model_name: str, true_params: np.ndarray, centres: np.ndarray,
                   radius: float, per_sphere: int, rng: np.random.Generator,
                   joint_ranges: np.ndarray, angle_noise: float = 1.0 * ARCSEC,
                   d0_noise: float = 1e-6, min_normal_z: float = -0.2,
                   labels: list[str] | None = None) -> SyntheticSet:
    """``per_sphere`` touches on each sphere (probe-centre radius ``radius``)."""
    labels = labels or [f"S{k}" for k in range(len(centres))]
    out_labels, qs = [], []
    for k, c in enumerate(np.asarray(centres)):
        n, tries = 0, 0
        while n < per_sphere:
            tries += 1
            if tries > 200 * per_sphere:
                raise RuntimeError(f"sphere {labels[k]} at {c} is not reachable")
            v = rng.normal(size=3)
            v /= np.linalg.norm(v)
            if v[2] < min_normal_z:
                continue
            q0 = rng.uniform(joint_ranges[:, 0], joint_ranges[:, 1])
            q = solve_ik(model_name, true_params, c + radius * v, q0, joint_ranges)
            if q is None:
                continue
            qs.append(q)
            out_labels.append(labels[k])
            n += 1
    q_true = np.array(qs)
    noise = np.array([d0_noise, angle_noise, angle_noise, angle_noise])
    q_meas = q_true + noise * rng.normal(size=q_true.shape)
    data = ProbeData(np.array(out_labels, dtype=object), q_meas, "<synthetic>")
    return SyntheticSet(data, q_true, np.asarray(true_params), np.asarray(centres), radius,
                        model_name)
