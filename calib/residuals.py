"""The calibration problem: residuals of touches against artifacts, and their Jacobian.

Unknowns ``u`` (SI), in this order:
  free model parameters | sphere centres (3 per sphere label) | fixed points (3 per point
  label) | shared sphere radius (if fitted)

Residuals [m] (before optional weighting), in this order:
  sphere touches ``|P_j - C_label| - R_label`` | lengths ``|C_a - C_b| - L`` |
  point touches ``P_j - X_label`` (3 each)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .artifacts import ArtifactSet
from .errors import ArmcalError, RankDeficientError
from .geometry import fit_sphere
from .io import ProbeData
from .models import KinematicModel

#: minimum touches per label: a sphere centre needs more than 3 to leave anything over
MIN_SPHERE_TOUCHES = 4
MIN_POINT_TOUCHES = 2


@dataclass(frozen=True)
class Unknown:
    name: str
    kind: str  # angle | length | ratio
    scale: float  # SI per column unit


class Problem:
    """Residuals and Jacobian of one calibration problem.

    model: the kinematic model; data: the touches; artifacts: what was touched;
    nominal: (P,) starting/fixed parameter values (SI); free: (P,) bool mask of fitted
    parameters (default all); joint_sigma: optional (4,) encoder noise (SI) to weight each
    residual by the inverse of its propagated standard deviation; length_sigma: [m].
    """

    def __init__(self, model: KinematicModel, data: ProbeData, artifacts: ArtifactSet,
                 nominal: np.ndarray, free: np.ndarray | None = None,
                 joint_sigma: np.ndarray | None = None, length_sigma: float = 1e-6):
        self.model = model
        self.data = data
        self.artifacts = artifacts
        self.nominal = np.asarray(nominal, dtype=float).copy()
        if self.nominal.shape != (model.n_params,):
            raise ArmcalError(f"nominal: expected {model.n_params} {model.name} parameters")
        self.free = (np.ones(model.n_params, bool) if free is None
                     else np.asarray(free, dtype=bool).copy())
        if not self.free.any():
            raise ArmcalError("no free parameters: every parameter is fixed")
        labels = data.labels
        names = data.label_names()
        unknown = [lab for lab in names if lab not in artifacts.labels]
        if unknown:
            raise ArmcalError(
                f"{data.source}: artifact label(s) {unknown} not described in "
                f"{artifacts.source}; described: {sorted(artifacts.labels)}"
            )
        self.sphere_labels = [lab for lab in artifacts.spheres if np.any(labels == lab)]
        self.point_labels = [lab for lab in artifacts.points if np.any(labels == lab)]
        for a, b, _ in artifacts.lengths:
            for lab in (a, b):
                if lab not in self.sphere_labels:
                    raise ArmcalError(
                        f"{artifacts.source}: length {a}-{b}: no touches on {lab!r} in "
                        f"{data.source}"
                    )
        for labs, least, what in ((self.sphere_labels, MIN_SPHERE_TOUCHES, "a sphere"),
                                  (self.point_labels, MIN_POINT_TOUCHES, "a fixed point")):
            for lab in labs:
                n = int(np.sum(labels == lab))
                if n < least:
                    raise RankDeficientError(f"{data.source}: label {lab!r} has {n} touches; "
                                             f"{what} needs at least {least}")
        self._check_spread(labels)
        self.sphere_rows = np.flatnonzero(np.isin(labels, self.sphere_labels))
        self.point_rows = np.flatnonzero(np.isin(labels, self.point_labels))
        sidx = {lab: i for i, lab in enumerate(self.sphere_labels)}
        pidx = {lab: i for i, lab in enumerate(self.point_labels)}
        self.sphere_of_row = np.array([sidx[lab] for lab in labels[self.sphere_rows]], dtype=int)
        self.point_of_row = np.array([pidx[lab] for lab in labels[self.point_rows]], dtype=int)
        self.radii = np.array([artifacts.spheres[lab] for lab in self.sphere_labels])
        self.fit_radius = bool(artifacts.fit_radius and self.sphere_labels)
        self.length_pairs = np.array(
            [(sidx[a], sidx[b]) for a, b, _ in artifacts.lengths], dtype=int
        ).reshape(-1, 2)
        self.length_values = np.array([L for _, _, L in artifacts.lengths])
        # unknown layout
        self.n_free = int(self.free.sum())
        self.n_centres = 3 * len(self.sphere_labels)
        self.n_points = 3 * len(self.point_labels)
        self.n_unknowns = self.n_free + self.n_centres + self.n_points + int(self.fit_radius)
        self.n_residuals = len(self.sphere_rows) + len(self.length_values) + 3 * len(
            self.point_rows)
        if self.n_residuals < self.n_unknowns:
            raise RankDeficientError(
                f"{data.source}: {self.n_residuals} residuals for {self.n_unknowns} unknowns; "
                "probe more touches or fix parameters"
            )
        self.weights = np.ones(self.n_residuals)
        if joint_sigma is not None:
            self.weights = 1.0 / self.residual_sigma(np.asarray(joint_sigma, float),
                                                      length_sigma)

    def _check_spread(self, labels) -> None:
        """Reject sphere labels whose touches (at the nominal) barely differ: no sphere fits."""
        tips = self.model.tips(self.nominal, self.data.joints)
        for lab in self.sphere_labels:
            pts = tips[labels == lab]
            spread = np.linalg.svd(pts - pts.mean(0), compute_uv=False)[:2] / np.sqrt(len(pts))
            r = self.artifacts.spheres[lab]
            if spread[1] < 0.02 * r:
                raise RankDeficientError(
                    f"{self.data.source}: the touches on label {lab!r} span only "
                    f"{spread[1] * 1e6:.2f} um across (sphere radius {r * 1e3:.4g} mm): they "
                    "are (nearly) the same point or on one line; probe the sphere around its cap"
                )

    # ------------------------------------------------------------------ unknowns
    @property
    def unknowns(self) -> list[Unknown]:
        out = [Unknown(p.name, p.kind, p.column_scale)
               for p, f in zip(self.model.parameters, self.free, strict=True) if f]
        for lab in self.sphere_labels:
            out += [Unknown(f"center_{ax}[{lab}]", "length", 1e-3) for ax in "xyz"]
        for lab in self.point_labels:
            out += [Unknown(f"point_{ax}[{lab}]", "length", 1e-3) for ax in "xyz"]
        if self.fit_radius:
            out.append(Unknown("radius", "length", 1e-3))
        return out

    @property
    def column_scales(self) -> np.ndarray:
        return np.array([u.scale for u in self.unknowns])

    def split(self, u: np.ndarray):
        """u -> (full params (P,), centres (S, 3), points (Q, 3), radii (S,))."""
        u = np.asarray(u, dtype=float)
        params = self.nominal.copy()
        params[self.free] = u[: self.n_free]
        i = self.n_free
        centres = u[i: i + self.n_centres].reshape(-1, 3)
        i += self.n_centres
        points = u[i: i + self.n_points].reshape(-1, 3)
        i += self.n_points
        radii = np.full(len(self.sphere_labels), u[i]) if self.fit_radius else self.radii
        return params, centres, points, radii

    def pack(self, params, centres, points, radius=None) -> np.ndarray:
        parts = [np.asarray(params)[self.free], np.ravel(centres), np.ravel(points)]
        if self.fit_radius:
            parts.append([self.radii.mean() if radius is None else radius])
        return np.concatenate([np.asarray(p, dtype=float) for p in parts])

    def initial(self, params: np.ndarray | None = None) -> np.ndarray:
        """Start vector: ``params`` (default nominal) with centres/points fitted to its tips."""
        params = self.nominal if params is None else np.asarray(params, dtype=float)
        tips = self.model.tips(params, self.data.joints)
        centres = np.zeros((len(self.sphere_labels), 3))
        for k in range(len(self.sphere_labels)):
            pts = tips[self.sphere_rows[self.sphere_of_row == k]]
            centres[k] = fit_sphere(pts, None if self.fit_radius else self.radii[k])[0]
        points = np.array([tips[self.point_rows[self.point_of_row == k]].mean(0)
                           for k in range(len(self.point_labels))]).reshape(-1, 3)
        return self.pack(params, centres, points)

    # ----------------------------------------------------------------- residuals
    def _raw(self, u, jac: bool):
        params, centres, points, radii = self.split(u)
        joints = self.data.joints
        if jac:
            tips, Jp = self.model.jacobian_params(params, joints)
            Jp = Jp[..., self.free]
        else:
            tips = self.model.tips(params, joints)
        ns, nl, npt = len(self.sphere_rows), len(self.length_values), len(self.point_rows)
        r = np.empty(self.n_residuals)
        d = tips[self.sphere_rows] - centres[self.sphere_of_row]
        dist = np.linalg.norm(d, axis=1)
        r[:ns] = dist - radii[self.sphere_of_row]
        cd = centres[self.length_pairs[:, 0]] - centres[self.length_pairs[:, 1]]
        cl = np.linalg.norm(cd, axis=1)
        r[ns: ns + nl] = cl - self.length_values
        pd = tips[self.point_rows] - points[self.point_of_row]
        r[ns + nl:] = pd.ravel()
        if not jac:
            return r, None
        J = np.zeros((self.n_residuals, self.n_unknowns))
        n = d / np.maximum(dist, 1e-300)[:, None]
        J[:ns, : self.n_free] = np.einsum("ni,nij->nj", n, Jp[self.sphere_rows])
        c0 = self.n_free
        rows = np.arange(ns)
        for ax in range(3):
            J[rows, c0 + 3 * self.sphere_of_row + ax] = -n[:, ax]
        if self.fit_radius:
            J[:ns, -1] = -1.0
        nn = cd / np.maximum(cl, 1e-300)[:, None]
        for k, (a, b) in enumerate(self.length_pairs):
            J[ns + k, c0 + 3 * a: c0 + 3 * a + 3] = nn[k]
            J[ns + k, c0 + 3 * b: c0 + 3 * b + 3] = -nn[k]
        if npt:
            p0 = c0 + self.n_centres
            J[ns + nl:, : self.n_free] = Jp[self.point_rows].reshape(3 * npt, -1)
            prow = ns + nl + np.arange(3 * npt)
            pcol = p0 + 3 * np.repeat(self.point_of_row, 3) + np.tile(np.arange(3), npt)
            J[prow, pcol] = -1.0
        return r, J

    def raw_residuals(self, u) -> np.ndarray:
        """Unweighted residuals (m,) [m], in the order of the module docstring."""
        return self._raw(u, False)[0]

    def residuals(self, u) -> np.ndarray:
        """Weighted residuals (m,)."""
        return self._raw(u, False)[0] * self.weights

    def jacobian(self, u):
        """Weighted (residuals (m,), Jacobian (m, n))."""
        r, J = self._raw(u, True)
        return r * self.weights, J * self.weights[:, None]

    def sphere_rms(self, u) -> float:
        """The paper's f: RMS of |P_j - C| - r over all sphere touches [m] (unweighted)."""
        ns = len(self.sphere_rows)
        if ns == 0:
            return float("nan")
        r = self.raw_residuals(u)[:ns]
        return float(np.sqrt(np.mean(r**2)))

    def residual_sigma(self, joint_sigma, length_sigma) -> np.ndarray:
        """Standard deviation of each residual from encoder noise (through dP/dq)."""
        u = self.initial()
        params, centres, points, _ = self.split(u)
        tips, Jq = self.model.jacobian_joints(params, self.data.joints)
        cov = np.einsum("nij,j,nkj->nik", Jq, joint_sigma**2, Jq)
        d = tips[self.sphere_rows] - centres[self.sphere_of_row]
        n = d / np.linalg.norm(d, axis=1)[:, None]
        s_sph = np.sqrt(np.einsum("ni,nij,nj->n", n, cov[self.sphere_rows], n))
        s_len = np.full(len(self.length_values), length_sigma)
        s_pt = np.sqrt(np.einsum("nii->ni", cov[self.point_rows])).ravel()
        s = np.concatenate([s_sph, s_len, s_pt])
        return np.maximum(s, 1e-12)
