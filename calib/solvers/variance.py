"""Per-artifact variance components: one noise level per artifact label, estimated with the fit.

Touches of different artifacts are not equally noisy: a ball resting in a worn socket, a
socket reached only at the edge of the workspace, a sphere touched with the arm stretched
out. With ``weights = "per-artifact"`` every artifact label g (a sphere, a fixed point, an
external instrument's label) gets its own standard deviation sigma_g of each of its touch
residuals, estimated by variance-component estimation (Helmert; Foerstner's redundancy form):

    sigma_g^2 = sum_{rows i of g} r_i^2 / (n_g - sum_{rows i of g} h_ii)

r the unweighted residuals [m] at the solution, n_g the number of residual rows of g, h_ii the
diagonal of the hat matrix H = J (J^T J)^+ J^T of the weighted, column-scaled Jacobian on the
retained directions (the rank rule, :mod:`calib.linalg.subspace`): n_g - sum h_ii is the
redundancy of the group, what its residuals can show of its noise after the fit absorbed
its share. The fit is repeated with the weights 1 / sigma_g until no sigma_g changes by more
than ``tol`` (relative, default 0.1 %), each fit LM on every unknown from the last solution
(:func:`calib.solvers.lm.refine`; the first fit is the method's own, from the start).

A length without its own ``sigma_um`` is weighted with ``length_ratio`` x the smallest sigma_g
(default 1e-3: a near-constraint, as a nominal artifact length is a fixed number, not a
measurement with noise comparable to the touches).

Shapes: per-touch sigma (N,) [m]; ``sigmas`` {label: sigma_g [m]}.
"""

from __future__ import annotations

import numpy as np

from ..errors import ArmcalError
from ..io.data import ProbeData
from ..problem.residuals import Problem

WEIGHTINGS = ("unit", "per-artifact")
#: the options the re-weighted fits (LM) take from the caller's
LM_KEYS = ("max_iterations", "ftol", "xtol", "rcond", "loss", "f_scale", "term_priors")
#: a length's sigma relative to the smallest touch sigma (a near-constraint)
LENGTH_RATIO = 1e-3
#: relative change of every sigma_g below which the estimation stops
TOL = 1e-3
MAX_OUTER = 50
#: singular values below this fraction of the largest are outside the retained directions
RCOND = 1e-7


def row_groups(problem: Problem) -> tuple[list[str], np.ndarray]:
    """(labels, group of every residual row (m,) or -1 for a length row): the residual rows'
    artifact labels in the Problem's row order (spheres, lengths, points, externals)."""
    labels = list(problem.sphere_labels) + list(problem.point_labels) + list(
        problem.external_labels)
    ns, npt = len(problem.sphere_labels), len(problem.point_labels)
    parts = [problem.sphere_of_row, np.full(len(problem.length_values), -1),
             np.repeat(ns + problem.point_of_row, 3),
             np.repeat(ns + npt + problem.external_of_row, 3)]
    return labels, np.concatenate(parts).astype(int)


def hat_diagonal(problem: Problem, u: np.ndarray) -> np.ndarray:
    """Diagonal (m,) of the hat matrix of the weighted data rows at ``u`` (prior rows, if any,
    take part in the fit but are not returned)."""
    _, J = problem.jacobian(u)
    Js = J * problem.column_scales
    U, s, _ = np.linalg.svd(Js, full_matrices=False)
    keep = s > RCOND * s[0]
    h = np.sum(U[:, keep] ** 2, axis=1)
    return h[: problem.n_residuals]


def group_sigmas(problem: Problem, u: np.ndarray) -> dict[str, float]:
    """{label: sigma_g [m]} of the residuals at ``u`` (module docstring)."""
    labels, group = row_groups(problem)
    r = problem.raw_residuals(u)
    h = hat_diagonal(problem, u)
    out = {}
    for g, lab in enumerate(labels):
        rows = group == g
        redundancy = rows.sum() - h[rows].sum()
        if redundancy <= 0.5:
            raise ArmcalError(f"{problem.data.source}: artifact {lab!r}: its touches leave no "
                              "redundancy to estimate its noise from (touch it more often, "
                              "or use unit weights)")
        out[lab] = float(np.sqrt(np.sum(r[rows] ** 2) / redundancy))
    return out


def weighted_problem(problem: Problem, sigmas: dict[str, float],
                     length_ratio: float = LENGTH_RATIO) -> Problem:
    """The same problem with every touch weighted by 1 / sigma of its label and every length
    without its own sigma by 1 / (length_ratio x min sigma)."""
    d = problem.data
    floor = min(sigmas.values())
    sigma = np.array([max(sigmas[lab], 1e-12) for lab in d.labels])
    data = ProbeData(d.labels, d.joints, d.source, sigma, d.measured, d.time_s)
    return Problem(problem.model, data, problem.artifacts, problem.nominal, problem.free,
                   None, length_ratio * max(floor, 1e-12))


def calibrate_per_artifact(problem: Problem, method: str = "lm", u0=None, *,
                           length_ratio: float = LENGTH_RATIO, tol: float = TOL,
                           max_outer: int = MAX_OUTER, **options):
    """(result, sigmas {label: m}, outer iterations) of ``calibrate`` with per-artifact
    variance components (module docstring). ``problem`` must not carry its own touch
    sigmas or a reading-noise model (the components replace them)."""
    from .calibrators import calibrate
    from .lm import refine

    if problem.data.sigma is not None or problem.joint_sigma is not None:
        raise ArmcalError(f"{problem.data.source}: per-artifact weights are estimated from the "
                          "residuals: give no touch sigma_um and no --encoder-noise-arcsec")
    res = calibrate(problem, method, u0, **options)
    sigmas = group_sigmas(res.problem, res.u)
    lm_options = {k: v for k, v in options.items() if k in LM_KEYS}
    for outer in range(1, max_outer + 1):
        current = weighted_problem(problem, sigmas, length_ratio)
        res = refine(current, res.u, **lm_options)
        new = group_sigmas(res.problem, res.u)
        change = max(abs(new[k] / sigmas[k] - 1.0) for k in sigmas)
        sigmas = new
        if change < tol:
            return res, sigmas, outer
    return res, sigmas, max_outer
