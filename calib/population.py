"""What the population methods (GAs, CMA-ES, DE) share: the search space and a batched f.

The population methods search only the *free model parameters*. The remaining unknowns of a
:class:`calib.residuals.Problem` -- sphere centres, fixed points, a shared radius -- are
solved for each individual (its best sphere fit), as the paper's f implies: f of a parameter
set is the RMS residual of its tips against their own best-fitting sphere(s).

:class:`SearchSpace` maps normalised coordinates ``z`` in [-1, 1] (or genes ``s = (z + 1) / 2``
in [0, 1], the paper's normalisation) to free parameters: ``x = centre + z * half_width``.

:class:`PopulationObjective` evaluates f for a whole population at once: one batched
``model.tips`` call (parameter sets (B, P)) plus a compiled per-individual sphere fit.
"""

from __future__ import annotations

import time

import numba as nb
import numpy as np

from .errors import ArmcalError
from .residuals import Problem

#: default half-width of the search range around the start, per parameter kind [SI]
DEFAULT_HALF_WIDTH = {"angle": np.radians(0.2), "length": 0.2e-3, "ratio": 5e-4}

#: Gauss-Newton iterations of the per-individual sphere fit (after the algebraic start)
INNER_ITERATIONS = 4


# --------------------------------------------------------------------------- option checks
def check_options(method: str, unknown: dict) -> None:
    """Reject options a backend does not know, with one clear line."""
    if unknown:
        raise ArmcalError(f"{method}: unknown option(s) {sorted(unknown)}")


def check_range(method: str, name: str, value, lo=None, hi=None, integer=False):
    """``value`` as float/int within [lo, hi]; ArmcalError naming the option otherwise."""
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)
    if ok and integer:
        ok = float(value) == int(value)
    if ok:
        value = int(value) if integer else float(value)
        ok = np.isfinite(value) and (lo is None or value >= lo) and (hi is None or value <= hi)
    if not ok:
        want = "an integer" if integer else "a number"
        rng = f" in [{lo}, {hi}]" if hi is not None else (f" >= {lo}" if lo is not None else "")
        raise ArmcalError(f"{method}: option {name} must be {want}{rng}, got {value!r}")
    return value


def check_choice(method: str, name: str, value, choices) -> str:
    if value not in choices:
        raise ArmcalError(f"{method}: option {name}={value!r}; expected one of: "
                          f"{', '.join(map(str, choices))}")
    return value


def start_vector(problem: Problem, u0, method: str) -> np.ndarray:
    """``u0`` checked (shape, finite) or the problem's default start."""
    if u0 is None:
        return problem.initial()
    u0 = np.asarray(u0, dtype=float)
    if u0.shape != (problem.n_unknowns,) or not np.all(np.isfinite(u0)):
        raise ArmcalError(f"{method}: u0 must be {problem.n_unknowns} finite unknowns, "
                          f"got shape {u0.shape}")
    return u0


# ---------------------------------------------------------------------------- search space
class SearchSpace:
    """Box around ``centre`` (the free parameters of the start) of half-widths ``half_width``.

    half_width: None (defaults per kind, :data:`DEFAULT_HALF_WIDTH`), a dict kind -> value
    [SI], or an array (n_free,) [SI] for the free parameters.
    """

    def __init__(self, problem: Problem, centre: np.ndarray, half_width=None,
                 method: str = "search"):
        kinds = [p.kind for p, f in zip(problem.model.parameters, problem.free, strict=True)
                 if f]
        if half_width is None or isinstance(half_width, dict):
            hw = dict(DEFAULT_HALF_WIDTH)
            if half_width:
                bad = set(half_width) - set(hw)
                if bad:
                    raise ArmcalError(f"{method}: half_width kinds {sorted(bad)}; expected "
                                      f"some of {sorted(hw)}")
                hw.update(half_width)
            w = np.array([hw[k] for k in kinds], dtype=float)
        else:
            w = np.asarray(half_width, dtype=float)
            if w.shape != (len(kinds),):
                raise ArmcalError(f"{method}: half_width must be a dict per kind or "
                                  f"{len(kinds)} values (one per free parameter)")
        if not np.all(np.isfinite(w) & (w > 0)):
            raise ArmcalError(f"{method}: half_width values must be finite and > 0")
        self.centre = np.asarray(centre, dtype=float).copy()
        self.half_width = w

    @property
    def n(self) -> int:
        return self.centre.size

    def from_z(self, z: np.ndarray) -> np.ndarray:
        """Free parameters (..., n) from normalised z (..., n) in [-1, 1]."""
        return self.centre + np.asarray(z) * self.half_width

    def from_genes(self, s: np.ndarray) -> np.ndarray:
        """Free parameters (..., n) from genes s (..., n) in [0, 1] (s = 0.5 is the centre)."""
        return self.from_z(2.0 * np.asarray(s) - 1.0)

    def to_z(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x) - self.centre) / self.half_width


# ------------------------------------------------------------------------ compiled kernels
@nb.njit(cache=True, inline="always")
def _solve3(A, b, out):
    """out = A^-1 b for a symmetric 3x3 A (cofactors); returns False if singular."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    if det == 0.0 or not np.isfinite(det):
        out[:] = 0.0
        return False
    c10 = A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]
    c11 = A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
    c12 = A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]
    c20 = A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]
    c21 = A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]
    c22 = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    out[0] = (c00 * b[0] + c10 * b[1] + c20 * b[2]) / det
    out[1] = (c01 * b[0] + c11 * b[1] + c21 * b[2]) / det
    out[2] = (c02 * b[0] + c12 * b[1] + c22 * b[2]) / det
    return True


@nb.njit(cache=True)
def _solve4(M, v):
    """Solve the 4x4 system M x = v by Gaussian elimination with partial pivoting."""
    A = M.copy()
    x = v.copy()
    for c in range(4):
        p = c
        for r in range(c + 1, 4):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if A[p, c] == 0.0:
            return np.zeros(4)
        if p != c:
            for k in range(4):
                A[c, k], A[p, k] = A[p, k], A[c, k]
            x[c], x[p] = x[p], x[c]
        for r in range(c + 1, 4):
            f = A[r, c] / A[c, c]
            for k in range(c, 4):
                A[r, k] -= f * A[c, k]
            x[r] -= f * x[c]
    for c in range(3, -1, -1):
        s = x[c]
        for k in range(c + 1, 4):
            s -= A[c, k] * x[k]
        x[c] = s / A[c, c]
    return x


@nb.njit(cache=True)
def _fit_spheres(tips, groups, starts, radii, fit_radius, iterations, centres, rad, ss):
    """Per individual b: best centres (S, 3) (and shared radius) of the sphere touches.

    tips (B, N, 3); groups: row indices of the sphere touches sorted by label, label k in
    groups[starts[k]:starts[k+1]]; radii (S,) known radii (start value if fit_radius).
    Out: centres (B, S, 3), rad (B, S), ss (B,) sum of squared sphere residuals.
    """
    B = tips.shape[0]
    S = radii.shape[0]
    A = np.empty((S, 3, 3))
    Bv = np.empty((S, 3))
    h = np.empty((S, 3))
    Ah = np.empty((S, 3))
    AB = np.empty((S, 3))
    M4 = np.empty((4, 4))
    v4 = np.empty(4)
    mean = np.empty((S, 3))
    c = np.empty((S, 3))
    for b in range(B):
        # algebraic (Kasa) start per label, in coordinates centred on the label's mean
        rsum = 0.0
        nsum = 0
        for k in range(S):
            i0, i1 = starts[k], starts[k + 1]
            n = i1 - i0
            for a in range(3):
                s = 0.0
                for i in range(i0, i1):
                    s += tips[b, groups[i], a]
                mean[k, a] = s / n
            M4[:, :] = 0.0
            v4[:] = 0.0
            for i in range(i0, i1):
                x0 = tips[b, groups[i], 0] - mean[k, 0]
                x1 = tips[b, groups[i], 1] - mean[k, 1]
                x2 = tips[b, groups[i], 2] - mean[k, 2]
                row = (2.0 * x0, 2.0 * x1, 2.0 * x2, 1.0)
                rhs = x0 * x0 + x1 * x1 + x2 * x2
                for p in range(4):
                    v4[p] += row[p] * rhs
                    for q in range(4):
                        M4[p, q] += row[p] * row[q]
            sol = _solve4(M4, v4)
            c[k, 0], c[k, 1], c[k, 2] = sol[0], sol[1], sol[2]
            rk2 = sol[3] + sol[0] ** 2 + sol[1] ** 2 + sol[2] ** 2
            rsum += np.sqrt(max(rk2, 0.0)) * n
            nsum += n
        r = rsum / nsum if fit_radius else 0.0
        # Gauss-Newton on the geometric distances (centres; shared radius by Schur complement)
        for _ in range(iterations):
            hr = 0.0
            for k in range(S):
                rk = r if fit_radius else radii[k]
                A[k, :, :] = 0.0
                Bv[k, :] = 0.0
                h[k, :] = 0.0
                for i in range(starts[k], starts[k + 1]):
                    d0 = tips[b, groups[i], 0] - mean[k, 0] - c[k, 0]
                    d1 = tips[b, groups[i], 1] - mean[k, 1] - c[k, 1]
                    d2 = tips[b, groups[i], 2] - mean[k, 2] - c[k, 2]
                    dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                    inv = 1.0 / max(dist, 1e-300)
                    n0, n1, n2 = d0 * inv, d1 * inv, d2 * inv
                    res = dist - rk
                    # J row = (-n, -1); h = -J^T res = (n res, res)
                    A[k, 0, 0] += n0 * n0
                    A[k, 0, 1] += n0 * n1
                    A[k, 0, 2] += n0 * n2
                    A[k, 1, 1] += n1 * n1
                    A[k, 1, 2] += n1 * n2
                    A[k, 2, 2] += n2 * n2
                    Bv[k, 0] += n0
                    Bv[k, 1] += n1
                    Bv[k, 2] += n2
                    h[k, 0] += n0 * res
                    h[k, 1] += n1 * res
                    h[k, 2] += n2 * res
                    hr += res
                A[k, 1, 0] = A[k, 0, 1]
                A[k, 2, 0] = A[k, 0, 2]
                A[k, 2, 1] = A[k, 1, 2]
            dr = 0.0
            if fit_radius:
                schur = float(nsum)
                rhs = hr
                for k in range(S):
                    _solve3(A[k], Bv[k], AB[k])
                    _solve3(A[k], h[k], Ah[k])
                    schur -= Bv[k, 0] * AB[k, 0] + Bv[k, 1] * AB[k, 1] + Bv[k, 2] * AB[k, 2]
                    rhs -= Bv[k, 0] * Ah[k, 0] + Bv[k, 1] * Ah[k, 1] + Bv[k, 2] * Ah[k, 2]
                dr = rhs / schur if schur > 0 else 0.0
                for k in range(S):
                    for a in range(3):
                        c[k, a] += Ah[k, a] - AB[k, a] * dr
                r += dr
            else:
                for k in range(S):
                    _solve3(A[k], h[k], Ah[k])
                    for a in range(3):
                        c[k, a] += Ah[k, a]
        # final residuals
        tot = 0.0
        for k in range(S):
            rk = r if fit_radius else radii[k]
            for i in range(starts[k], starts[k + 1]):
                d0 = tips[b, groups[i], 0] - mean[k, 0] - c[k, 0]
                d1 = tips[b, groups[i], 1] - mean[k, 1] - c[k, 1]
                d2 = tips[b, groups[i], 2] - mean[k, 2] - c[k, 2]
                res = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - rk
                tot += res * res
            for a in range(3):
                centres[b, k, a] = c[k, a] + mean[k, a]
            rad[b, k] = rk
        ss[b] = tot


# ----------------------------------------------------------------------------- objective
class PopulationObjective:
    """The paper's f for many parameter sets at once, inner unknowns solved per individual.

    ``f(x)`` for free parameters x (B, n_free) is the RMS of all unweighted residuals with the
    individual's best-fitting sphere centres (shared radius if fitted) and fixed points (mean
    of its tips); for sphere-only problems this is exactly the paper's f. Calibrated lengths,
    if any, are evaluated at those per-sphere centres (not jointly optimised). Problem weights
    (``joint_sigma``) are not used: the population methods minimise the paper's unweighted f.
    """

    def __init__(self, problem: Problem, inner_iterations: int = INNER_ITERATIONS):
        self.problem = problem
        self.inner_iterations = int(inner_iterations)
        p = problem
        order = np.argsort(p.sphere_of_row, kind="stable")
        self._groups = np.ascontiguousarray(p.sphere_rows[order], dtype=np.int64)
        counts = np.bincount(p.sphere_of_row, minlength=len(p.sphere_labels))
        self._starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self._radii = np.ascontiguousarray(p.radii, dtype=float)
        self._joints = np.ascontiguousarray(p.data.joints, dtype=float)
        self.evaluations = 0

    def solve(self, x: np.ndarray):
        """(f (B,), u (B, n_unknowns)) for free parameters x (B, n_free) [SI]."""
        p = self.problem
        x = np.atleast_2d(np.asarray(x, dtype=float))
        B = x.shape[0]
        params = np.repeat(p.nominal[None], B, axis=0)
        params[:, p.free] = x
        tips = p.model.tips(params, self._joints)
        S = len(p.sphere_labels)
        centres = np.zeros((B, S, 3))
        rad = np.zeros((B, S))
        ss = np.zeros(B)
        if S:
            _fit_spheres(tips, self._groups, self._starts, self._radii, p.fit_radius,
                         self.inner_iterations, centres, rad, ss)
        Q = len(p.point_labels)
        points = np.zeros((B, Q, 3))
        for k in range(Q):
            rows = p.point_rows[p.point_of_row == k]
            pts = tips[:, rows]
            points[:, k] = pts.mean(axis=1)
            ss += ((pts - points[:, k, None]) ** 2).sum(axis=(1, 2))
        if len(p.length_values):
            a, bb = p.length_pairs[:, 0], p.length_pairs[:, 1]
            cl = np.linalg.norm(centres[:, a] - centres[:, bb], axis=-1)
            ss += ((cl - p.length_values) ** 2).sum(axis=1)
        f = np.sqrt(ss / p.n_residuals)
        f[~np.isfinite(f)] = np.inf
        parts = [x, centres.reshape(B, -1), points.reshape(B, -1)]
        if p.fit_radius:
            parts.append(rad[:, :1])
        self.evaluations += B
        return f, np.concatenate(parts, axis=1)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.solve(x)[0]


class History:
    """Per-generation history entries (and the user's callback)."""

    def __init__(self, callback=None):
        self.entries: list[dict] = []
        self.callback = callback
        self.started = time.perf_counter()
        self.best = np.inf

    def record(self, iteration: int, best_f: float, evaluations: int, **extra) -> dict:
        self.best = min(self.best, best_f)
        entry = dict(iteration=int(iteration), rms_um=self.best * 1e6,
                     evaluations=int(evaluations),
                     seconds=time.perf_counter() - self.started, **extra)
        self.entries.append(entry)
        if self.callback:
            self.callback(entry)
        return entry
