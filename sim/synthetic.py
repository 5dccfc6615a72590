"""Kinematic-only synthetic touches (no MuJoCo): for tests, benchmarks and the bundled example.

The true arm is a calib model with known parameters; touches are solved by damped
Newton IK of that model onto points of ideal spheres, with encoder noise added to the
readings. The physical simulator (``sim``) replaces this for everything but unit tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armcal.calib import get_model
from armcal.calib.io.data import ProbeData
from armcal.calib.problem.artifacts import ArtifactSet
from armcal.calib.problem.residuals import Problem
from armcal.calib.units import ARCSEC
from armcal.models import joint_ranges as arm_joint_ranges
from armcal.models import nominal_parameters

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


def solve_ik(model_name: str, params: np.ndarray, targets: np.ndarray, q0: np.ndarray,
             joint_ranges: np.ndarray, iterations: int = 40, tol: float = 1e-13):
    """Batched IK: revolute joints solving tip(q) = target, d0 held at q0[:, 0].

    targets (N, 3), q0 (N, 4). Returns (q (N, 4), ok (N,) bool: converged and within range).
    """
    m = get_model(model_name)
    q = np.array(q0, dtype=float)
    for _ in range(iterations):
        P, Jq = m.jacobian_joints(params, q)
        e = targets - P
        J = Jq[:, :, 1:]
        JtJ = np.einsum("nki,nkj->nij", J, J) + 1e-12 * np.eye(3)
        q[:, 1:] += np.linalg.solve(JtJ, np.einsum("nki,nk->ni", J, e)[..., None])[..., 0]
    err = np.linalg.norm(targets - m.tips(params, q), axis=1)
    ok = (err < tol * 10) & np.all((q >= joint_ranges[:, 0]) & (q <= joint_ranges[:, 1]), 1)
    return q, ok


def sphere_touches(model_name: str, true_params: np.ndarray, centres: np.ndarray,
                   radius: float, per_sphere: int, rng: np.random.Generator,
                   joint_ranges: np.ndarray, angle_noise: float = 1.0 * ARCSEC,
                   d0_noise: float = 1e-6, min_normal_z: float = -0.2,
                   labels: list[str] | None = None) -> SyntheticSet:
    """``per_sphere`` touches on each sphere (probe-centre radius ``radius``)."""
    labels = labels or [f"S{k}" for k in range(len(centres))]
    out_labels, qs = [], []
    for k, c in enumerate(np.asarray(centres)):
        got: list[np.ndarray] = []
        for _ in range(20):
            n = 4 * per_sphere
            v = rng.normal(size=(n, 3))
            v /= np.linalg.norm(v, axis=1)[:, None]
            v = v[v[:, 2] >= min_normal_z]
            q0 = rng.uniform(joint_ranges[:, 0], joint_ranges[:, 1], size=(len(v), 4))
            q, ok = solve_ik(model_name, true_params, c + radius * v, q0, joint_ranges)
            got += list(q[ok])
            if len(got) >= per_sphere:
                break
        if len(got) < per_sphere:
            raise RuntimeError(f"sphere {labels[k]} at {c} is not reachable")
        qs += got[:per_sphere]
        out_labels += [labels[k]] * per_sphere
    q_true = np.array(qs)
    noise = np.array([d0_noise, angle_noise, angle_noise, angle_noise])
    q_meas = q_true + noise * rng.normal(size=q_true.shape)
    data = ProbeData(np.array(out_labels, dtype=object), q_meas, "<synthetic>")
    return SyntheticSet(data, q_true, np.asarray(true_params), np.asarray(centres), radius,
                        model_name)


def paper_problem(seed: int = 0) -> Problem:
    """The paper's calibration problem: RPY from its nominal, one sphere (probe-centre radius
    15.5 mm), 40 noisy touches of a true arm with Table 3-sized errors drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    nominal = nominal_parameters("rpy")
    true = perturb("rpy", nominal, rng)
    s = sphere_touches("rpy", true, DEFAULT_CENTRES[:1], 0.0155, 40, rng, arm_joint_ranges())
    art = ArtifactSet.uniform_spheres(s.data.label_names(), 15.5)
    return Problem(get_model("rpy"), s.data, art, nominal)


# ------------------------------------------------------------------- any serial chain
def perturb_model(model, nominal: np.ndarray, rng: np.random.Generator,
                  angle_sigma: float = np.radians(0.05), length_sigma: float = 0.2e-3,
                  ratio_sigma: float = 0.0) -> np.ndarray:
    """``nominal`` (P,) plus normal errors of the given sizes per parameter kind (SI), for any
    model (its parameters' kinds; term parameters left at nominal)."""
    sig = np.array([{"angle": angle_sigma, "length": length_sigma, "ratio": ratio_sigma}
                    .get(p.kind, 0.0) for p in model.parameters])
    return np.asarray(nominal, dtype=float) + sig * rng.normal(size=model.n_params)


def solve_ik_chain(model, params: np.ndarray, targets: np.ndarray, q0: np.ndarray,
                   ranges: np.ndarray, iterations: int = 60, tol: float = 1e-12):
    """Batched IK of any chain: all joints move (damped Gauss-Newton, minimum-norm steps, so
    a redundant arm stays near its start). targets (N, 3) [m], q0 (N, n); returns (q (N, n),
    ok (N,): converged within ``tol`` [m] and inside ``ranges`` (n, 2))."""
    q = np.array(q0, dtype=float)
    n = q.shape[1]
    for _ in range(iterations):
        P, Jq = model.jacobian_joints(params, q)
        e = targets - P
        JJt = np.einsum("nki,nli->nkl", Jq, Jq) + 1e-10 * np.eye(3)
        q += np.einsum("nki,nk->ni", Jq, np.linalg.solve(JJt, e[..., None])[..., 0])
    err = np.linalg.norm(targets - model.tips(params, q), axis=1)
    ok = (err < tol) & np.all((q >= ranges[:n, 0]) & (q <= ranges[:n, 1]), 1)
    return q, ok


@dataclass(frozen=True)
class PointSet:
    """Touches of fixed points (ball-in-socket): measured joints, true joints, the points."""

    data: ProbeData
    true_joints: np.ndarray  # (N, n)
    points: np.ndarray  # (Q, 3) [m]
    labels: tuple


def point_touches(model, true_params: np.ndarray, points: np.ndarray, per_point: int,
                  rng: np.random.Generator, ranges: np.ndarray, angle_noise: float = 0.0,
                  labels=None, spread: float = 0.6) -> PointSet:
    """``per_point`` postures of a (redundant) arm holding its tool point at each of
    ``points`` (Q, 3) [m]: IK from random starts around the middle of the ranges (``spread``:
    the fraction of each range drawn from), readings with normal noise ``angle_noise`` [rad]
    (prismatic joints: the same number in [m])."""
    labels = tuple(labels or [f"P{k}" for k in range(len(points))])
    mid, half = ranges.mean(1), 0.5 * spread * (ranges[:, 1] - ranges[:, 0])
    out_labels, qs = [], []
    for k, x in enumerate(np.asarray(points, dtype=float)):
        got: list = []
        for _ in range(30):
            q0 = rng.uniform(mid - half, mid + half, size=(4 * per_point, len(mid)))
            q, ok = solve_ik_chain(model, true_params, np.broadcast_to(x, (len(q0), 3)), q0,
                                   ranges)
            got += list(q[ok])
            if len(got) >= per_point:
                break
        if len(got) < per_point:
            raise RuntimeError(f"point {labels[k]} at {x} is not reachable")
        qs += got[:per_point]
        out_labels += [labels[k]] * per_point
    q_true = np.array(qs)
    q_meas = q_true + angle_noise * rng.normal(size=q_true.shape)
    return PointSet(ProbeData(np.array(out_labels, dtype=object), q_meas, "<synthetic>"),
                    q_true, np.asarray(points, dtype=float), labels)
