"""Identifiability of a calibration problem: what the data can and cannot determine.

Rank rule (:mod:`calib.linalg.subspace`): SVD of the residual Jacobian at the starting (nominal)
parameters with centres fitted to the nominal tips; angle columns per mrad, length columns per
mm; singular values below 1e-7 x the largest count as zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..linalg.subspace import RCOND
from ..problem.linearise import spectrum
from ..problem.residuals import Problem
from .floor import Floor, floor


@dataclass(frozen=True)
class Identifiability:
    """rank / n_unknowns; singular values (scaled columns, descending); condition number over
    retained values; observability indices O1-O4 (Nahvi & Hollerbach) over retained values;
    base: names of an identifiable (base) set by QR with column pivoting; unidentifiable:
    parameters with a structurally zero column, or that are not in the base set;
    null_directions: human-readable combinations spanning the unidentifiable space;
    floor_um: the floor at the evaluation joints (:mod:`calib.analysis.floor`) [um]; floor: its
    terms
    (None when no noise is given)."""

    rank: int
    n_unknowns: int
    n_residuals: int
    singular_values: np.ndarray
    condition_number: float
    observability: dict
    base: list
    unidentifiable: list
    structurally_zero: list
    null_directions: list
    floor_um: float | None
    touch_sigma_um: float | None
    floor: Floor | None = None
    # singular values of the reduced system (calib.problem.linearise.Spectrum)
    reduced: bool = False

    def to_json(self) -> dict:
        return {
            "rank": self.rank,
            "n_unknowns": self.n_unknowns,
            "n_residuals": self.n_residuals,
            "condition_number": self.condition_number,
            "singular_values": [float(s) for s in self.singular_values],
            "observability": self.observability,
            "base_parameters": self.base,
            "unidentifiable": self.unidentifiable,
            "structurally_zero": self.structurally_zero,
            "null_directions": self.null_directions,
            "floor_um": self.floor_um,
            **({k: v for k, v in self.floor.to_json().items() if k != "floor_um"}
               if self.floor else {}),
            "touch_sigma_um": self.touch_sigma_um,
            "rule": "Jacobian at the starting parameters; angle columns per mrad, length "
                    "columns per mm; singular values < 1e-7 x max are zero",
            "singular_values_of": "reduced system" if self.reduced else "all unknowns",
        }


def _describe(v: np.ndarray, names: list[str], tol: float = 0.05, most: int = 6) -> str:
    order = np.argsort(-np.abs(v))
    terms = [f"{v[i]:+.3f}*{names[i]}" for i in order[:most] if abs(v[i]) >= tol]
    rest = int(np.sum(np.abs(v) >= tol)) - len(terms)
    return " ".join(terms) + (f" (+{rest} more)" if rest > 0 else "")


def analyse(problem: Problem, u: np.ndarray | None = None, touch_sigma: float | None = None,
            eval_joints: np.ndarray | None = None, rcond: float = RCOND,
            aligned: bool = True, joint_sigma: np.ndarray | None = None,
            floor_at: str | None = None) -> Identifiability:
    """Identifiability of ``problem`` at ``u`` (default: the starting point).

    The floor (:func:`calib.analysis.floor.floor`) needs the noise: ``joint_sigma`` (4,) the random
    error of one reading (both terms), or ``touch_sigma`` [m] of one residual (parameter
    term only); when neither is given and the problem is weighted by a noise model, its
    residuals are unit-variance. eval_joints (N, 4): where to predict it (default: the
    touched configurations), named ``floor_at``. aligned: predict the error left after the
    best rigid alignment of the predicted tips onto the true ones (the base frame is not
    observable from artifacts at unknown places).
    """
    u = problem.initial() if u is None else np.asarray(u, dtype=float)
    spec = spectrum(problem, u, rcond)
    names = [k.name for k in problem.unknowns]
    S, keep, rank = spec.singular_values, spec.keep, spec.rank
    Sk = S[keep]
    n, m = problem.n_unknowns, problem.n_residuals
    obs = {
        "O1": float(np.exp(np.mean(np.log(Sk))) / np.sqrt(m)),
        "O2": float(Sk[-1] / Sk[0]),
        "O3": float(Sk[-1]),
        "O4": float(Sk[-1] ** 2 / Sk[0]),
    }
    col_norm = spec.column_norms
    zero = [names[i] for i in np.flatnonzero(col_norm <= rcond * max(col_norm.max(), 1e-300))]
    base = spec.base
    not_base = [names[i] for i in sorted(set(range(n)) - set(base))]
    null = [_describe(v, names) for v in spec.null.T]
    fl = None
    weighted = not np.allclose(problem.weights, 1.0)
    if joint_sigma is not None or touch_sigma is not None or weighted:
        q = problem.data.joints if eval_joints is None else np.asarray(eval_joints, float)
        at = floor_at or ("touches" if eval_joints is None else "given")
        fl = floor(problem, u, q, at, joint_sigma=joint_sigma, touch_sigma=touch_sigma,
                   aligned=aligned)
    return Identifiability(
        rank=rank, n_unknowns=n, n_residuals=m, singular_values=S,
        condition_number=float(Sk[0] / Sk[-1]), observability=obs,
        base=[names[i] for i in base], unidentifiable=not_base, structurally_zero=zero,
        null_directions=null, floor_um=None if fl is None else fl.total_um,
        touch_sigma_um=None if touch_sigma is None else touch_sigma * 1e6, floor=fl,
        reduced=spec.reduced,
    )


def base_parameter_mask(problem: Problem, u: np.ndarray | None = None,
                        rcond: float = RCOND) -> np.ndarray:
    """(P,) bool: a base set of the free model parameters -- with the artifact unknowns
    (centres, points, registrations, radius) kept, the largest set of parameters whose
    columns are independent under the rank rule, chosen by QR with column pivoting after
    the artifact columns are projected out. Fixing the others removes the redundant
    parameters without changing what the fit can express (to first order at ``u``)."""
    import scipy.linalg

    from .combinations import projected_free_jacobian

    u = problem.initial() if u is None else np.asarray(u, dtype=float)
    Jp, smax = projected_free_jacobian(problem, u)
    _, R, piv = scipy.linalg.qr(Jp, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    keep = piv[: int(np.sum(d > rcond * smax))]
    mask = np.zeros(problem.model.n_params, dtype=bool)
    mask[np.flatnonzero(problem.free)[keep]] = True
    return mask
