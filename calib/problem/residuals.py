"""The calibration problem: residuals of touches against artifacts, and their Jacobian.

Unknowns ``u`` (SI), in this order:
  free model parameters | sphere centres (3 per sphere label) | fixed points (3 per point
  label) | registrations (6 per external instrument: angles a, b, c [rad], translation t
  [m]) | shared sphere radius (if fitted)

Residuals [m] (before optional weighting), in this order:
  sphere touches ``|P_j - C_label| - R_label`` | lengths ``|X_a - X_b| - L`` (X a sphere
  centre or a fixed point) | point touches ``P_j - X_label`` (3 each) | external touches
  ``R_f P_j + t_f - M_j`` (3 each; M_j the instrument's measurement, R_f = R0_f Rz(c) Ry(b)
  Rx(a) with R0_f the rotation of the best rigid fit at the nominal)

Weights: 1 by default; with per-touch sigmas (``data.sigma``) or a reading-noise model
(``joint_sigma``) each residual is divided by its standard deviation (both given: combined
in quadrature), a length by its ``sigma_um`` (else ``length_sigma``).

A model with error terms (:mod:`calib.terms.model`) evaluates every touch with per-row basis values
that the Problem computes once per *reference*: the encoder harmonics of the readings and, for
the compliance term, the loads -- gravity of the mass model and the probe's trigger force
along the touch's outward surface normal (sphere: from the fitted centre to the probe centre;
fixed point: the mean stylus direction of its touches, the seat's axis), with the lever arms
of the reference geometry. :meth:`Problem.set_reference` moves the reference (LM does so at
convergence, so the loads of the final result are those of its own geometry).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import ArmcalError, RankDeficientError
from ..io.data import ProbeData
from ..kinematics.models import KinematicModel
from .artifacts import ArtifactSet
from .geometry import fit_sphere, rigid_align

#: minimum touches per label: a sphere centre needs more than 3 to leave anything over
MIN_SPHERE_TOUCHES = 4
MIN_POINT_TOUCHES = 2
#: the reference is moved while that changes the residuals by more than this fraction of
#: their RMS (see :meth:`Problem.set_reference`)
REFERENCE_TOL = 1e-3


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
        self._check_labels()
        self._check_harmonics()
        self._index_rows()
        self._layout()
        self.weights = np.ones(self.n_residuals)
        self._start_registrations()
        self.forces = None  # (N, 3) [N] probe force per touch (models with compliance)
        self.reference = self.nominal.copy()
        self._basis = None
        self.gauge = None  # (n, g) scaled directions held fixed (models with terms)
        self.priors = None  # calib.terms.priors.TermPriors once estimated (models with terms)
        self._prior_w = np.zeros(0)  # weights of the prior rows [residual units per SI]
        self._prior_idx = np.zeros(0, dtype=int)  # their unknowns
        self.joint_sigma, self.length_sigma = joint_sigma, length_sigma
        if model.terms:
            self.set_reference(self.initial())
        if joint_sigma is not None or data.sigma is not None:
            js = None if joint_sigma is None else np.asarray(joint_sigma, float)
            self.weights = 1.0 / self.residual_sigma(js, length_sigma)
        if model.terms:
            self._geometry_gauge = self._geometric_nulls()
            self.gauge = self._geometry_gauge

    def _check_labels(self) -> None:
        """Every touched label described; lengths between touched spheres; enough touches per
        label, spread over the sphere. Sets ``sphere_labels`` and ``point_labels``."""
        data, artifacts, labels = self.data, self.artifacts, self.data.labels
        described = artifacts.labels
        unknown = [lab for lab in data.label_names() if lab not in described]
        if unknown:
            raise ArmcalError(
                f"{data.source}: artifact label(s) {unknown} not described in "
                f"{artifacts.source}; described: {sorted(artifacts.labels)}"
            )
        touched, counts = np.unique(labels.astype(str), return_counts=True)
        count = dict(zip(touched.tolist(), counts.tolist(), strict=True))
        self.sphere_labels = [lab for lab in artifacts.spheres if lab in count]
        self.point_labels = [lab for lab in artifacts.points if lab in count]
        self.external_labels = [lab for lab in artifacts.externals if lab in count]
        for a, b, _ in artifacts.lengths:
            for lab in (a, b):
                if lab not in self.sphere_labels and lab not in self.point_labels:
                    raise ArmcalError(
                        f"{artifacts.source}: length {a}-{b}: no touches on {lab!r} in "
                        f"{data.source}"
                    )
        self._check_measured(labels)
        for labs, least, what in ((self.sphere_labels, MIN_SPHERE_TOUCHES, "a sphere"),
                                  (self.point_labels, MIN_POINT_TOUCHES, "a fixed point")):
            for lab in labs:
                n = count[lab]
                if n < least:
                    raise RankDeficientError(f"{data.source}: label {lab!r} has {n} touches; "
                                             f"{what} needs at least {least}")

    def _check_harmonics(self) -> None:
        """An ``encoderK`` term needs 2K + 1 distinct readings of every revolute joint
        (:func:`calib.terms.model.harmonics_supported`)."""
        K = getattr(self.model, "harmonics", 0)
        if not K:
            return
        from ..terms.model import _revolute, harmonics_supported

        most = harmonics_supported(self.data.joints, _revolute(self.model.base))
        if K > most:
            raise ArmcalError(f"{self.data.source}: model {self.model.name}: {K} encoder "
                              f"harmonics need {2 * K + 1} distinct readings of every joint; "
                              f"these touches carry at most encoder{most}")

    def _check_measured(self, labels) -> None:
        """External touches need the instrument's measurement (finite meas_*_mm), and at
        least 3 of them per instrument (its registration has 6 unknowns)."""
        if not self.external_labels:
            return
        m = self.data.measured
        for lab in self.external_labels:
            rows = np.flatnonzero(labels == lab)
            if m is None or not np.all(np.isfinite(m[rows])):
                raise ArmcalError(f"{self.data.source}: external label {lab!r}: every touch "
                                  "needs its measured position (meas_x_mm, meas_y_mm, "
                                  "meas_z_mm)")
            if len(rows) < 3:
                raise RankDeficientError(f"{self.data.source}: external label {lab!r} has "
                                         f"{len(rows)} touches; a registration needs >= 3")

    def _index_rows(self) -> None:
        """Rows of the sphere and point touches, the artifact each belongs to, radii, and the
        calibrated lengths as pairs of sphere indices."""
        labels, artifacts = self.data.labels, self.artifacts
        spheres, points = set(self.sphere_labels), set(self.point_labels)
        self.sphere_rows = np.array([i for i, lab in enumerate(labels) if lab in spheres], int)
        self.point_rows = np.array([i for i, lab in enumerate(labels) if lab in points], int)
        externals = {lab: k for k, lab in enumerate(self.external_labels)}
        self.external_rows = np.array([i for i, lab in enumerate(labels) if lab in externals],
                                      int)
        self.external_of_row = np.array([externals[lab] for lab in labels[self.external_rows]],
                                        dtype=int)
        sidx = {lab: i for i, lab in enumerate(self.sphere_labels)}
        pidx = {lab: i for i, lab in enumerate(self.point_labels)}
        self.sphere_of_row = np.array([sidx[lab] for lab in labels[self.sphere_rows]], dtype=int)
        self.point_of_row = np.array([pidx[lab] for lab in labels[self.point_rows]], dtype=int)
        self.radii = np.array([artifacts.spheres[lab] for lab in self.sphere_labels])
        self.fit_radius = bool(artifacts.fit_radius and self.sphere_labels)
        # a length's ends index the artifact positions: sphere centres, then fixed points
        ends = {**sidx, **{lab: len(sidx) + q for lab, q in pidx.items()}}
        self.length_pairs = np.array(
            [(ends[a], ends[b]) for a, b, _ in artifacts.lengths], dtype=int
        ).reshape(-1, 2)
        self.point_lengths = bool(np.any(self.length_pairs >= len(sidx)))
        self.length_values = np.array([L for _, _, L in artifacts.lengths])
        self.sphere_groups = _groups(self.sphere_rows, self.sphere_of_row, len(self.sphere_labels))
        self.point_groups = _groups(self.point_rows, self.point_of_row, len(self.point_labels))
        self._check_spread()

    def _layout(self) -> None:
        """Counts of unknowns and residuals (module docstring order); too few residuals for
        the unknowns is refused."""
        self.n_free = int(self.free.sum())
        self.n_centres = 3 * len(self.sphere_labels)
        self.n_points = 3 * len(self.point_labels)
        self.n_registrations = 6 * len(self.external_labels)
        self.n_unknowns = (self.n_free + self.n_centres + self.n_points + self.n_registrations
                           + int(self.fit_radius))
        self.n_residuals = len(self.sphere_rows) + len(self.length_values) + 3 * len(
            self.point_rows) + 3 * len(self.external_rows)
        if self.n_residuals < self.n_unknowns:
            raise RankDeficientError(
                f"{self.data.source}: {self.n_residuals} residuals for {self.n_unknowns} "
                "unknowns; probe more touches or fix parameters"
            )

    # ------------------------------------------------------------- kinematics
    def _tips(self, params):
        if self._basis is None:
            return self.model.tips(params, self.data.joints)
        return self.model.tips(params, self.data.joints, basis=self._basis)

    def _jacobian_params(self, params):
        if self._basis is None:
            return self.model.jacobian_params(params, self.data.joints)
        return self.model.jacobian_params(params, self.data.joints, basis=self._basis)

    def _jacobian_joints(self, params):
        if self._basis is None:
            return self.model.jacobian_joints(params, self.data.joints)
        if self._basis[1] is None:  # the basis' joint derivative, computed when first needed
            self._basis = self.model.basis(self.data.joints, self.forces, self.reference,
                                           derivative=True)
        return self.model.jacobian_joints(params, self.data.joints, basis=self._basis)

    def touch_forces(self, params, centres) -> np.ndarray | None:
        """(N, 3) [N] probe force of every touch (reaction on the probe, base frame): the
        trigger force along the outward normal; None when the model has no compliance."""
        loads = self.model.loads
        if not self.model.compliance or loads is None:
            return None
        n = len(self.data)
        forces = np.zeros((n, 3))
        if loads.probe_force == 0:
            return forces
        tips = self.model.tips(params, self.data.joints)  # gravity only
        d = tips[self.sphere_rows] - centres[self.sphere_of_row]
        forces[self.sphere_rows] = d / np.linalg.norm(d, axis=1)[:, None]
        if len(self.point_rows):
            from ..terms.compliance import stylus_directions

            stylus = stylus_directions(self.model.base, params, self.data.joints)
            for k in range(len(self.point_labels)):
                rows = self.point_rows[self.point_of_row == k]
                axis = stylus[rows].mean(0)
                forces[rows] = axis / np.linalg.norm(axis)
        return loads.probe_force * forces

    def set_reference(self, u) -> float:
        """Evaluate the terms' loads at ``u``: lever arms of its geometry, probe-force
        directions from its centres. Returns the RMS change of the residuals it causes,
        relative to their RMS (0 for models whose basis does not depend on the reference)."""
        if not self.model.terms:
            return 0.0
        u = np.asarray(u, dtype=float)
        before = None if self._basis is None else self._raw(u, False)[0]
        params, centres, _, _ = self.split(u)
        self.reference = params.copy()
        self.forces = self.touch_forces(params, centres)
        self._basis = self.model.basis(self.data.joints, self.forces, params)
        if before is None or not self.model.compliance:
            return 0.0
        after = self._raw(u, False)[0]
        rms = max(float(np.sqrt(np.mean(after**2))), 1e-300)
        return float(np.sqrt(np.mean((after - before) ** 2))) / rms

    def copy(self) -> Problem:
        """A problem of its own on the same touches, artifacts and model: its reference,
        probe forces, basis, priors and gauge can be moved (:meth:`set_reference`,
        :meth:`set_priors`) without touching this one. (Every mutator rebinds those attributes
        rather than writing into their arrays, so a shallow copy is enough.)"""
        return copy.copy(self)

    def geometric(self) -> Problem:
        """The same touches and artifacts with the base geometric model only (the error
        terms' parameters dropped): where a fit with terms starts (see :meth:`lift`)."""
        n = self.model.n_base
        return Problem(self.model.base, self.data, self.artifacts, self.nominal[:n],
                       self.free[:n], self.joint_sigma, self.length_sigma)

    def restrict(self, sub: Problem, u) -> np.ndarray:
        """Unknowns of :meth:`geometric`'s problem ``sub`` from those of this one."""
        params, centres, points, radii = self.split(u)
        return sub.pack(params[: sub.model.n_params], centres, points,
                        radii[0] if self.fit_radius else None, self.registrations(u))

    def lift(self, sub: Problem, u_sub) -> np.ndarray:
        """Unknowns of this problem from those of :meth:`geometric`'s (terms at nominal)."""
        params, centres, points, radii = sub.split(u_sub)
        full = self.nominal.copy()
        full[: sub.model.n_params] = params
        return self.pack(full, centres, points, radii[0] if self.fit_radius else None,
                         sub.registrations(u_sub))

    def _check_spread(self) -> None:
        """Reject sphere labels whose touches (at the nominal) barely differ: no sphere fits."""
        tips = self.model.tips(self.nominal, self.data.joints)
        for lab, rows in zip(self.sphere_labels, self.sphere_groups, strict=True):
            pts = tips[rows]
            spread = np.linalg.svd(pts - pts.mean(0), compute_uv=False)[:2] / np.sqrt(len(pts))
            r = self.artifacts.spheres[lab]
            if spread[1] < 0.02 * r:
                raise RankDeficientError(
                    f"{self.data.source}: the touches on label {lab!r} span only "
                    f"{spread[1] * 1e6:.2f} um across (sphere radius {r * 1e3:.4g} mm): they "
                    "are (nearly) the same point or on one line; probe the sphere around its cap"
                )

    # ------------------------------------------------------------------ unknowns
    @cached_property
    def unknowns(self) -> list[Unknown]:
        out = [Unknown(p.name, p.kind, p.column_scale)
               for p, f in zip(self.model.parameters, self.free, strict=True) if f]
        for lab in self.sphere_labels:
            out += [Unknown(f"center_{ax}[{lab}]", "length", 1e-3) for ax in "xyz"]
        for lab in self.point_labels:
            out += [Unknown(f"point_{ax}[{lab}]", "length", 1e-3) for ax in "xyz"]
        for lab in self.external_labels:
            out += [Unknown(f"registration_{n}[{lab}]", "angle", 1e-3) for n in "abc"]
            out += [Unknown(f"registration_t{ax}[{lab}]", "length", 1e-3) for ax in "xyz"]
        if self.fit_radius:
            out.append(Unknown("radius", "length", 1e-3))
        return out

    @cached_property
    def column_scales(self) -> np.ndarray:
        s = np.array([u.scale for u in self.unknowns])
        s.setflags(write=False)
        return s

    def split(self, u: np.ndarray):
        """u -> (full params (P,), centres (S, 3), points (Q, 3), radii (S,))."""
        u = np.asarray(u, dtype=float)
        params = self.nominal.copy()
        params[self.free] = u[: self.n_free]
        i = self.n_free
        centres = u[i: i + self.n_centres].reshape(-1, 3)
        i += self.n_centres
        points = u[i: i + self.n_points].reshape(-1, 3)
        i += self.n_points + self.n_registrations
        radii = np.full(len(self.sphere_labels), u[i]) if self.fit_radius else self.radii
        return params, centres, points, radii

    def registrations(self, u: np.ndarray) -> np.ndarray:
        """(F, 6): per external instrument (a, b, c [rad], t (3,) [m]) of ``u``."""
        i = self.n_free + self.n_centres + self.n_points
        return np.asarray(u, dtype=float)[i: i + self.n_registrations].reshape(-1, 6)

    def registration_transforms(self, u: np.ndarray):
        """(R (F, 3, 3), t (F, 3)): the instruments' frames from the arm's base frame."""
        reg = self.registrations(u)
        R = np.array([R0 @ _rzyx(*x[:3]) for R0, x in zip(self.registration_start, reg,
                                                            strict=True)]).reshape(-1, 3, 3)
        return R, reg[:, 3:]

    def _start_registrations(self) -> None:
        """R0 (F, 3, 3) and t0 (F, 3) of each instrument: the best rigid map of the nominal
        tips onto its measurements (the rotation the registration angles start from)."""
        self.registration_start = np.zeros((len(self.external_labels), 3, 3))
        self._registration_t0 = np.zeros((len(self.external_labels), 3))
        if not self.external_labels:
            return
        tips = self.model.tips(self.nominal, self.data.joints) if not self.model.terms else \
            self.model.base.tips(self.nominal[: self.model.n_base], self.data.joints)
        for k in range(len(self.external_labels)):
            rows = self.external_rows[self.external_of_row == k]
            R, t = rigid_align(tips[rows], self.data.measured[rows])
            self.registration_start[k], self._registration_t0[k] = R, t

    def pack(self, params, centres, points, radius=None, registrations=None) -> np.ndarray:
        if registrations is None:
            registrations = np.concatenate([np.zeros((len(self.external_labels), 3)),
                                            self._registration_t0], axis=1)
        parts = [np.asarray(params)[self.free], np.ravel(centres), np.ravel(points),
                 np.ravel(registrations)]
        if self.fit_radius:
            parts.append([self.radii.mean() if radius is None else radius])
        return np.concatenate([np.asarray(p, dtype=float) for p in parts])

    def initial(self, params: np.ndarray | None = None) -> np.ndarray:
        """Start vector: ``params`` (default nominal) with centres/points fitted to its tips."""
        params = self.nominal if params is None else np.asarray(params, dtype=float)
        tips = self._tips(params)
        centres = np.zeros((len(self.sphere_labels), 3))
        for k, rows in enumerate(self.sphere_groups):
            centres[k] = fit_sphere(tips[rows], None if self.fit_radius else self.radii[k])[0]
        points = np.array([tips[rows].mean(0) for rows in self.point_groups]).reshape(-1, 3)
        return self.pack(params, centres, points)

    # ----------------------------------------------------------------- residuals
    def _raw(self, u, jac: bool):
        params, centres, points, radii = self.split(u)
        if jac:
            tips, Jp = self._jacobian_params(params)
            Jp = Jp[..., self.free]
        else:
            tips = self._tips(params)
        ns, nl, npt = len(self.sphere_rows), len(self.length_values), len(self.point_rows)
        ne = len(self.external_rows)
        r = np.empty(self.n_residuals)
        d = tips[self.sphere_rows] - centres[self.sphere_of_row]
        dist = np.linalg.norm(d, axis=1)
        r[:ns] = dist - radii[self.sphere_of_row]
        ends = np.concatenate([centres, points]) if self.point_lengths else centres
        cd = ends[self.length_pairs[:, 0]] - ends[self.length_pairs[:, 1]]
        cl = np.linalg.norm(cd, axis=1)
        r[ns: ns + nl] = cl - self.length_values
        pd = tips[self.point_rows] - points[self.point_of_row]
        r[ns + nl: ns + nl + 3 * npt] = pd.ravel()
        if ne:
            R, t = self.registration_transforms(u)
            k = self.external_of_row
            ext = (np.einsum("nij,nj->ni", R[k], tips[self.external_rows]) + t[k]
                   - self.data.measured[self.external_rows])
            r[ns + nl + 3 * npt:] = ext.ravel()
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
            J[ns + nl: ns + nl + 3 * npt, : self.n_free] = Jp[self.point_rows].reshape(3 * npt, -1)
            prow = ns + nl + np.arange(3 * npt)
            pcol = p0 + 3 * np.repeat(self.point_of_row, 3) + np.tile(np.arange(3), npt)
            J[prow, pcol] = -1.0
        if ne:
            self._external_jacobian(J, u, tips, Jp, ns + nl + 3 * npt)
        return r, J

    def _external_jacobian(self, J, u, tips, Jp, r0: int) -> None:
        """The external rows' columns of J (in place): R dP/dp, the registration angles and
        translation."""
        R, _ = self.registration_transforms(u)
        reg = self.registrations(u)
        k = self.external_of_row
        rows = r0 + 3 * np.arange(len(self.external_rows))
        P = tips[self.external_rows]
        Jr = np.einsum("nij,njk->nik", R[k], Jp[self.external_rows])  # (ne, 3, n_free)
        for ax in range(3):
            J[rows + ax, : self.n_free] = Jr[:, ax]
        c0 = self.n_free + self.n_centres + self.n_points
        for f in range(len(self.external_labels)):
            sel = np.flatnonzero(k == f)
            a, b, c = reg[f, :3]
            R0 = self.registration_start[f]
            Rz, Ry, Rx = _rot(2, c), _rot(1, b), _rot(0, a)
            gens = [R0 @ Rz @ Ry @ Rx @ _hat(0), R0 @ Rz @ Ry @ _hat(1) @ Rx,
                    R0 @ Rz @ _hat(2) @ Ry @ Rx]
            for g, G in enumerate(gens):
                d = P[sel] @ G.T
                for ax in range(3):
                    J[rows[sel] + ax, c0 + 6 * f + g] = d[:, ax]
            for ax in range(3):
                J[rows[sel] + ax, c0 + 6 * f + 3 + ax] = 1.0

    def raw_residuals(self, u) -> np.ndarray:
        """Unweighted residuals (m,) [m], in the order of the module docstring."""
        return self._raw(u, False)[0]

    def residuals(self, u) -> np.ndarray:
        """Weighted residuals (m,), followed by the terms' prior rows if any."""
        r = self._raw(u, False)[0] * self.weights
        if self._prior_idx.size:
            r = np.concatenate([r, self._prior_residuals(u)])
        return r

    def data_jacobian(self, u, projected: bool = True):
        """Weighted (residuals (m,), Jacobian (m, n)) of the touches and lengths only. For a
        model with terms, the directions held fixed (:attr:`gauge`: what the geometric model
        alone cannot determine, and held term groups) are projected out unless
        ``projected`` is False (how the data depend on every unknown)."""
        r, J = self._raw(u, True)
        J = J * self.weights[:, None]
        if projected and self.gauge is not None and self.gauge.size:
            s = self.column_scales
            Js = J * s
            J = (Js - (Js @ self.gauge) @ self.gauge.T) / s
        return r * self.weights, J

    def jacobian(self, u):
        """:meth:`data_jacobian` with the terms' prior rows (if any) appended."""
        r, J = self.data_jacobian(u)
        if not self._prior_idx.size:
            return r, J
        Jp = np.zeros((self._prior_idx.size, self.n_unknowns))
        Jp[np.arange(self._prior_idx.size), self._prior_idx] = self._prior_w
        return np.concatenate([r, self._prior_residuals(u)]), np.vstack([J, Jp])

    def _prior_residuals(self, u):
        start = self.pack(self.nominal, np.zeros((len(self.sphere_labels), 3)),
                          np.zeros((len(self.point_labels), 3)))
        return self._prior_w * (np.asarray(u, float)[self._prior_idx] - start[self._prior_idx])

    @property
    def geometry_gauge(self) -> np.ndarray:
        """(n, g) orthonormal column-scaled directions the geometric model alone cannot
        determine (models with terms, :meth:`_geometric_nulls`); (n, 0) otherwise."""
        return getattr(self, "_geometry_gauge", np.zeros((self.n_unknowns, 0)))

    def set_priors(self, priors) -> None:
        """Use :class:`calib.terms.priors.TermPriors`: one prior row per free term parameter of a
        group with tau > 0; the parameters of held groups (tau = 0) join the gauge."""
        from ..terms.priors import term_group

        self.priors = priors
        if priors is None:
            self._prior_w, self._prior_idx = np.zeros(0), np.zeros(0, dtype=int)
            self.gauge = self._geometry_gauge
            return
        idx, w, held = [], [], []
        for i, k in enumerate(self.unknowns[: self.n_free]):
            g = term_group(k.name)
            if g is None:
                continue
            if priors.tau[g] > 0:
                idx.append(i)
                w.append(priors.sigma / priors.tau[g])
            else:
                held.append(i)
        self._prior_idx, self._prior_w = np.array(idx, dtype=int), np.array(w, dtype=float)
        H = np.zeros((self.n_unknowns, len(held)))
        H[held, np.arange(len(held))] = 1.0
        M = np.concatenate([self._geometry_gauge, H], axis=1)
        Q, sv, _ = np.linalg.svd(M, full_matrices=False)
        self.gauge = Q[:, sv > 1e-6 * sv[0]] if sv.size else Q

    def _geometric_nulls(self) -> np.ndarray:
        """Orthonormal (n, g) basis, in column-scaled unknowns, of what the base geometric
        model cannot determine from these touches, with the terms' parameters at zero: the
        null directions of its Jacobian (rank rule of :mod:`calib.solvers.result`) and the rigid
        motions of the whole set-up (base frame and artifacts together) that its parameters
        can express. Error terms do not make these identifiable; they would only seem to,
        through effects of the size of the residuals (a fixed-point residual is a vector that
        turns with the set-up) or of the deflections."""
        from ..linalg.subspace import RCOND

        if not self.free[: self.model.n_base].any():
            return np.zeros((self.n_unknowns, 0))
        geo = self.geometric()
        u0 = geo.initial(self.reference[: self.model.n_base])
        _, J = geo.jacobian(u0)
        sg = geo.column_scales
        _, S, Vt = np.linalg.svd(J * sg, full_matrices=False)  # m >= n: Vt is (n, n)
        basis = [Vt[S <= RCOND * S[0]].T, self._rigid_motions(geo, u0)]
        M = np.concatenate(basis, axis=1)
        if not M.size:
            return np.zeros((self.n_unknowns, 0))
        Q, sv, _ = np.linalg.svd(M, full_matrices=False)
        null = Q[:, sv > 1e-6 * sv[0]]
        n_terms = self.n_free - geo.n_free
        full = np.zeros((self.n_unknowns, null.shape[1]))
        full[: geo.n_free] = null[: geo.n_free]
        full[geo.n_free + n_terms:] = null[geo.n_free:]
        return full

    @staticmethod
    def _rigid_motions(geo: Problem, u0) -> np.ndarray:
        """(n_geo, k) scaled unknowns of the small rigid motions (3 translations, 3
        rotations about the base origin) of the arm and its artifacts together that the free
        geometric parameters express exactly."""
        if geo.external_labels:  # the registrations absorb them: exact null directions
            return np.zeros((geo.n_unknowns, 0))
        params, centres, points, _ = geo.split(u0)
        tips, Jp = geo.model.jacobian_params(params, geo.data.joints)
        sg = geo.column_scales
        A = Jp[..., geo.free].reshape(-1, geo.n_free) * sg[: geo.n_free]
        out = []
        for k in range(6):
            e = np.eye(3)[k % 3]

            def move(x, e=e, k=k):
                return np.broadcast_to(e, x.shape) if k < 3 else np.cross(e, x)

            target = move(tips).ravel()
            dp, *_ = np.linalg.lstsq(A, target, rcond=None)
            if np.linalg.norm(A @ dp - target) > 1e-6 * np.linalg.norm(target):
                continue  # the model cannot move its base this way: not a gauge freedom
            v = np.concatenate([dp, move(centres).ravel() / 1e-3, move(points).ravel() / 1e-3,
                                np.zeros(int(geo.fit_radius))])
            out.append(v / np.linalg.norm(v))
        return np.array(out).T.reshape(geo.n_unknowns, -1)

    def sphere_rms(self, u) -> float:
        """The paper's f: RMS of |P_j - C| - r over all sphere touches [m] (unweighted)."""
        ns = len(self.sphere_rows)
        if ns == 0:
            return float("nan")
        r = self.raw_residuals(u)[:ns]
        return float(np.sqrt(np.mean(r**2)))

    def residual_sigma(self, joint_sigma, length_sigma) -> np.ndarray:
        """Standard deviation of each residual: from the reading noise ``joint_sigma``
        (n_joints,) through dP/dq (None: none) and the touches' own sigmas (``data.sigma``),
        in quadrature; a length's from its sigma_um or ``length_sigma`` [m]."""
        u = self.initial()
        params, centres, points, _ = self.split(u)
        if joint_sigma is not None:
            tips, Jq = self._jacobian_joints(params)
            var = np.einsum("nij,j,nkj->nik", Jq, joint_sigma**2, Jq)
        else:
            tips, var = self._tips(params), np.zeros((len(self.data), 3, 3))
        if self.data.sigma is not None:  # each residual of a touch has that sigma
            var = var + self.data.sigma[:, None, None] ** 2 * np.eye(3)
        d = tips[self.sphere_rows] - centres[self.sphere_of_row]
        n = d / np.linalg.norm(d, axis=1)[:, None]
        s_sph = np.sqrt(np.einsum("ni,nij,nj->n", n, var[self.sphere_rows], n))
        s_len = np.array([self.artifacts.length_sigma(k) or length_sigma
                          for k in range(len(self.length_values))])
        s_pt = np.sqrt(np.einsum("nii->ni", var[self.point_rows])).ravel()
        s_ext = np.sqrt(np.einsum("nii->ni", var[self.external_rows])).ravel()
        s = np.concatenate([s_sph, s_len, s_pt, s_ext])
        return np.maximum(s, 1e-12)


def _rot(axis: int, v: float) -> np.ndarray:
    c, s = np.cos(v), np.sin(v)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def _hat(axis: int) -> np.ndarray:
    """[e_axis]x: the generator of rotations about that axis."""
    K = np.zeros((3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    K[j, i], K[i, j] = 1.0, -1.0
    return K


def _rzyx(a: float, b: float, c: float) -> np.ndarray:
    """Rz(c) Ry(b) Rx(a)."""
    return _rot(2, c) @ _rot(1, b) @ _rot(0, a)


def _groups(rows: np.ndarray, group_of_row: np.ndarray, n: int) -> list[np.ndarray]:
    """The rows of each of ``n`` groups (in row order within a group), found in one sort."""
    order = np.argsort(group_of_row, kind="stable")
    bounds = np.searchsorted(group_of_row[order], np.arange(n + 1))
    return [rows[order[bounds[k]: bounds[k + 1]]] for k in range(n)]
