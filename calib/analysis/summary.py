"""What a calibration file says of itself: its frame, what the data determine, and the
predicted uncertainty of the points it gives; and the calibration built from a result.

Three objects of the calibration file (``docs/formats.md``):

- ``frame``: the calibration frame (:mod:`calib.analysis.points`): its definition, how many
  of the six rigid motions of the whole arm the data leave undetermined (then the tips are
  defined up to them and every uncertainty is relative), how many directions were held at
  nominal, and the reference workspace of the relative uncertainty;
- ``identifiability``: rank, the identifiable combinations of the parameters with their
  standard deviations (:mod:`calib.analysis.combinations`), the directions not determined;
- ``point_uncertainty_um``: rms and p95 of the 3D point error over the reference workspace
  (relative), from the covariance and the reading noise (stated, or estimated from the
  residuals: :mod:`calib.analysis.noise`).
"""

from __future__ import annotations

import numpy as np

from ..linalg.subspace import RCOND
from ..problem.linearise import ANALYSE_BLOCK_MIN_UNKNOWNS, spectrum
from .combinations import identifiable_combinations
from .floor import WORKSPACE_MARGIN, WORKSPACE_POINTS, WORKSPACE_SEED
from .noise import ReadingNoise, estimate_reading_noise
from .points import point_uncertainty, reference_joints, undetermined_motions

FRAME_DEFINITION = (
    "the arm's nominal base frame as this calibration realises it: every direction the data "
    "do not determine is held at its nominal value (the minimum-norm change from the nominal "
    "parameters)")
RELATIVE = ("relative: the error left after the best rigid alignment of the calibrated arm "
            "onto the true one over the reference workspace")


def joint_factors(kinds) -> np.ndarray:
    """File units per SI unit of each joint: mm per m (prismatic), rad per rad."""
    return np.array([1e3 if k == "prismatic" else 1.0 for k in kinds])


def _describe(v: np.ndarray, names: list[str], tol: float = 0.05, most: int = 6) -> str:
    order = np.argsort(-np.abs(v))
    terms = [f"{v[i]:+.3f}*{names[i]}" for i in order[:most] if abs(v[i]) >= tol]
    rest = int(np.sum(np.abs(v) >= tol)) - len(terms)
    return " ".join(terms) + (f" (+{rest} more)" if rest > 0 else "")


def _null_parameters(problem, null: np.ndarray) -> np.ndarray:
    """(P, k) [SI per column-scaled unit]: the parameter part of null directions (n, k)."""
    out = np.zeros((problem.model.n_params, null.shape[1]))
    s = problem.column_scales[: problem.n_free]
    out[np.flatnonzero(problem.free)] = null[: problem.n_free] * s[:, None]
    return out


def frame_record(problem, u: np.ndarray, ranges: np.ndarray, kinds, null: np.ndarray) -> dict:
    """The ``frame`` object of a calibration of ``problem`` at ``u`` (module docstring);
    ``null`` (n_unknowns, k) the directions the data do not determine (column-scaled)."""
    params = problem.split(u)[0]
    ref = reference_joints(ranges)
    rigid, other = undetermined_motions(problem.model, params, _null_parameters(problem, null),
                                        ref)
    f = joint_factors(kinds)
    out = {
        "name": "calibration frame",
        "definition": FRAME_DEFINITION,
        "undetermined_rigid_motions": rigid,
        "defined_up_to": ("a rigid motion of the whole arm" if rigid == 6 else
                          f"{rigid} of the 6 rigid motions" if rigid else "nothing: the data "
                          "fix the base frame"),
        "fixed_by": ("the gauge choice (the data fix none of the six rigid motions)"
                     if rigid == 6 else f"the data ({6 - rigid} of the six rigid motions) and "
                     "the gauge choice (the rest)"),
        "held_at_nominal": int(null.shape[1]),
        "undetermined_workspace_motions": other,
        "uncertainty": RELATIVE if rigid else "absolute (in this frame)",
        "reference_workspace": {
            "sampler": "uniform inside the joint ranges", "points": WORKSPACE_POINTS,
            "seed": WORKSPACE_SEED, "margin": WORKSPACE_MARGIN,
            "joint_ranges": [[float(lo * k), float(hi * k)]
                             for (lo, hi), k in zip(np.asarray(ranges), f, strict=True)],
        },
    }
    return out


def identifiability_record(problem, u: np.ndarray, cov: np.ndarray | None, rank: int,
                           null: np.ndarray) -> dict:
    """The ``identifiability`` object: rank, combinations (with sigmas when ``cov``), and
    the directions not determined (described over all unknowns)."""
    names = [k.name for k in problem.unknowns]
    out = {"rank": int(rank), "n_unknowns": int(problem.n_unknowns),
           "not_identifiable": [_describe(v, names) for v in null.T]}
    if problem.n_unknowns >= ANALYSE_BLOCK_MIN_UNKNOWNS:
        out["combinations"] = None
        out["combinations_note"] = (f"not computed for {problem.n_unknowns} unknowns "
                                    f"(from {ANALYSE_BLOCK_MIN_UNKNOWNS} on)")
        return out
    combos = identifiable_combinations(problem, u, cov if cov is not None else
                                       np.zeros((problem.model.n_params,) * 2))
    out["parameters_rank"] = len(combos)
    out["combinations"] = [c.to_json() for c in combos]
    return out


def describe_calibration(problem, u: np.ndarray, cov: np.ndarray | None, ranges: np.ndarray,
                         noise: ReadingNoise | None = None, rcond: float = RCOND) -> dict:
    """{"frame", "identifiability", "point_uncertainty_um"} of a calibration of ``problem``
    at ``u`` with parameter covariance ``cov`` (P, P) [SI] (None: no uncertainty), over the
    joint ``ranges`` (n_joints, 2) SI; ``noise``: the readings' noise (default: estimated
    from the residuals)."""
    spec = spectrum(problem, u, rcond)
    kinds = problem.model.joint_kinds
    out = {"frame": frame_record(problem, u, ranges, kinds, spec.null),
           "identifiability": identifiability_record(problem, u, cov, spec.rank, spec.null)}
    if cov is not None:
        noise = noise or estimate_reading_noise(problem, u, spec.rank, kinds)
        pu = point_uncertainty(problem.model, problem.split(u)[0], cov, ranges,
                               noise.joint_sigma)
        out["point_uncertainty_um"] = {**pu.to_json(), "reading_noise": noise.to_json(kinds)}
    return out


def calibration_from_result(res, problem, ranges: np.ndarray, provenance: dict, *,
                            loss: str = "linear", loads=None, extra_fit: dict | None = None,
                            noise: ReadingNoise | None = None):
    """The :class:`calib.io.calibration.Calibration` of a result ``res`` of ``problem``: its
    parameters, artifacts, ``fit`` (method, status, f, iterations, rank, free parameters,
    history), ``provenance`` as given, the covariance, and :func:`describe_calibration`'s
    objects (over the joint ``ranges`` (n_joints, 2) SI)."""
    from ..io.calibration import Calibration

    fit = {
        "method": res.method,
        "status": res.status,
        "converged": res.converged,
        "fit_status": res.fit_status,
        "message": res.message,
        "rms_um": res.rms_um,
        "iterations": res.iterations,
        "evaluations": res.evaluations,
        "seconds": res.seconds,
        "rank": res.rank,
        "n_unknowns": res.n_unknowns,
        "n_touches": len(problem.data),
        "free": [n for n, f in zip(problem.model.names, problem.free, strict=True) if f],
        "loss": loss,
        "history": [dict(h) for h in res.history],
    }
    fit.update(extra_fit or {})
    fit.update({k: v for k, v in res.extra.items() if k == "term_priors"})
    solved = res.problem if res.problem is not None else problem
    extra = describe_calibration(solved, res.u, res.covariance, ranges, noise)
    return Calibration(problem.model, res.params, res.centres, res.radii, res.points, fit,
                       provenance, res.covariance, extra=extra, loads=loads,
                       registrations=res.registrations)


def reference_ranges(frame: dict, kinds, source: str) -> np.ndarray:
    """(n_joints, 2) SI: the joint ranges of a calibration file's reference workspace
    (``frame.reference_workspace.joint_ranges``, file units: mm | rad); ArmcalError naming
    the field when it is not a pair of finite numbers per joint."""
    from ..errors import ArmcalError

    where = f"{source}: frame.reference_workspace.joint_ranges"
    try:
        r = np.asarray(frame["reference_workspace"]["joint_ranges"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise ArmcalError(f"{where}: expected one [low, high] pair per joint") from None
    if r.shape != (len(kinds), 2) or not np.all(np.isfinite(r)) or np.any(r[:, 0] >= r[:, 1]):
        raise ArmcalError(f"{where}: expected {len(kinds)} [low, high] pairs with low < high")
    return r / joint_factors(kinds)[:, None]


def frame_is_relative(frame: dict) -> bool:
    """Whether a calibration file's tips are defined only up to rigid motions of the whole
    arm (then its uncertainties are relative); a file without ``frame``: True (no fit of
    touches on artifacts at unknown places fixes the base frame)."""
    return int(frame.get("undetermined_rigid_motions", 6)) > 0


def frame_sentence(frame: dict) -> str:
    """One line saying which frame a calibration's tips are in."""
    if not frame:
        return ("tips are in the arm's nominal base frame as the fit's gauge choice realises "
                "it (this file predates frame records: defined up to a rigid motion)")
    return (f"tips are in the calibration frame, defined up to "
            f"{frame.get('defined_up_to', 'a rigid motion of the whole arm')}; fixed by "
            f"{frame.get('fixed_by', 'the gauge choice')}")
