"""Identifiable combinations of a model's parameters: what the data determine, with a
standard deviation that means something.

Where a parameter is not identifiable alone, its own standard deviation from the
pseudo-inverse covariance is the gauge's, not the arm's (it depends on which directions the
fit held at nominal). The data determine *combinations*: with the artifact unknowns
(centres, points, radius, registrations) projected out of the column-scaled Jacobian, QR
with column pivoting picks a base set b of the free parameters (the rank rule of
:mod:`calib.linalg.subspace`); every other free column n is, to the rule's tolerance, a
combination of the base columns, J_n = J_b C, so the fit determines exactly::

    beta_i = p_{b_i} + sum_j C_ij (s_{b_i} / s_{n_j}) p_{n_j}      (SI; s: column scales)

and nothing else of the parameters. Each beta_i is gauge-free: its standard deviation from
the stored covariance (sqrt of T cov T', T the rows above) is the same whatever the gauge.
Reported in file units: ``terms`` maps ``<name>_<unit>`` (``dx_1_mm``, ``alpha_0_rad``) to
its coefficient, the combination in the unit of its base parameter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics.parameters import UNITS
from ..linalg.subspace import RCOND

#: coefficients below this (column-scaled units) are left out of a combination
COEF_TOL = 1e-9


@dataclass(frozen=True)
class Combination:
    """One identifiable combination: ``name`` (its base parameter), ``terms`` {file name:
    coefficient} (file units, the base parameter's coefficient 1), ``value`` and ``sigma``
    in ``unit`` (the base parameter's file unit)."""

    name: str
    terms: dict
    value: float
    sigma: float
    unit: str

    def expression(self, most: int = 4) -> str:
        """``dx_1_mm + 0.998*dz_2_mm - 350*alpha_0_rad (+3 more)``."""
        items = sorted(self.terms.items(), key=lambda kv: (kv[1] != 1.0, -abs(kv[1])))
        parts = []
        for k, (name, c) in enumerate(items[:most]):
            sign = "-" if c < 0 else "+"
            mag = "" if f"{abs(c):.4g}" == "1" else f"{abs(c):.4g}*"
            parts.append(f"{'-' if c < 0 else ''}{mag}{name}" if k == 0 else
                         f"{sign} {mag}{name}")
        rest = len(items) - most
        return " ".join(parts) + (f" (+{rest} more)" if rest > 0 else "")

    def to_json(self) -> dict:
        return {"name": self.name, "terms": self.terms, "value": self.value,
                "sigma": self.sigma, "unit": self.unit}


def _file_name(p) -> str:
    return p.name + UNITS[p.kind][0]


def projected_free_jacobian(problem, u: np.ndarray):
    """(column-scaled free-parameter Jacobian with the artifact columns projected out, the
    largest singular value of the whole column-scaled Jacobian)."""
    _, J = problem.jacobian(u)
    Js = J * problem.column_scales
    nf = problem.n_free
    Jp, Jc = Js[:, :nf], Js[:, nf:]
    if Jc.shape[1]:
        Q, _ = np.linalg.qr(Jc)
        Jp = Jp - Q @ (Q.T @ Jp)
    return Jp, float(np.linalg.svd(Js, compute_uv=False)[0])


def combination_rows(problem, u: np.ndarray, rcond: float = RCOND):
    """(T (k, n_free) [SI], base indices (k,) into the free parameters): beta = T p_free."""
    import scipy.linalg

    Jp, smax = projected_free_jacobian(problem, u)
    _, R, piv = scipy.linalg.qr(Jp, mode="economic", pivoting=True)
    k = int(np.sum(np.abs(np.diag(R)) > rcond * smax))
    b, n = piv[:k], piv[k:]
    C = np.linalg.lstsq(Jp[:, b], Jp[:, n], rcond=None)[0] if len(n) else np.zeros((k, 0))
    s = problem.column_scales[: problem.n_free]
    T = np.zeros((k, problem.n_free))
    T[np.arange(k), b] = 1.0
    T[:, n] = np.where(np.abs(C) > COEF_TOL, C, 0.0) * s[b][:, None] / s[n][None, :]
    return T, b


def identifiable_combinations(problem, u: np.ndarray, cov: np.ndarray,
                              rcond: float = RCOND) -> list[Combination]:
    """The combinations the data determine (module docstring) at the solution ``u``, with
    their values and standard deviations from ``cov`` (P, P) [SI], base parameters in the
    model's order."""
    T, b = combination_rows(problem, u, rcond)
    free = np.flatnonzero(problem.free)
    params = problem.split(u)[0]
    pars = [problem.model.parameters[i] for i in free]
    values = T @ params[free]
    var = np.einsum("ki,ij,kj->k", T, cov[np.ix_(free, free)], T)
    out = []
    for k in np.argsort(b, kind="stable"):
        base = pars[b[k]]
        f = base.file_factor
        terms = {_file_name(p): float(T[k, j] * f / p.file_factor)
                 for j, p in enumerate(pars) if T[k, j] != 0.0}
        out.append(Combination(base.name, terms, float(values[k] * f),
                               float(np.sqrt(max(var[k], 0.0)) * f), UNITS[base.kind][0][1:]))
    return out
