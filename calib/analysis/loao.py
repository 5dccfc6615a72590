"""Leave one artifact out, exactly: refit without an artifact group, predict its touches.

For each artifact group of a :class:`calib.analysis.residual_space.ResidualSpace` (a sphere, a
ball bar's spheres with their length, a fixed point), the problem without the group's labels
is fitted again by ``refit`` (the calibration's own estimator, started from the full fit),
then the group's own local unknowns (its centres or point) are fitted to its touches with the
refitted parameters held (Gauss-Newton in the whitened metric). Its residuals then are the
deleted residuals that :func:`calib.analysis.diagnostics.artifact_tests` linearises with the
Sherman-Morrison-Woodbury identity; to first order in the residuals both agree when ``refit``
is least squares in the same metric (``tests/test_diagnostics.py``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import ArmcalError
from ..problem.residuals import Problem
from .residual_space import ResidualSpace

#: Gauss-Newton steps of the left-out group's local unknowns
LOCAL_STEPS = 8
#: weight of an exact calibrated length against a touch in the local fit
EXACT_WEIGHT = 1e6


def without(problem: Problem, labels) -> Problem:
    """``problem`` with the touches and artifacts of ``labels`` removed (same model, nominal,
    free mask and noise)."""
    drop = set(labels)
    keep = np.array([lab not in drop for lab in problem.data.labels])
    d = problem.data
    data = d.subset(keep, f"{d.source} without {'+'.join(sorted(drop))}")
    a = problem.artifacts
    kept = [k for k, x in enumerate(a.lengths) if x[0] not in drop and x[1] not in drop]
    sigmas = getattr(a, "length_sigmas", ())
    arts = replace(a, spheres={k: v for k, v in a.spheres.items() if k not in drop},
                   lengths=tuple(a.lengths[k] for k in kept),
                   points=tuple(x for x in a.points if x not in drop),
                   externals=tuple(x for x in getattr(a, "externals", ()) if x not in drop),
                   length_sigmas=tuple(sigmas[k] for k in kept) if sigmas else (),
                   articulations={})
    return Problem(problem.model, data, arts, problem.nominal, problem.free,
                   problem.joint_sigma, problem.length_sigma)


def _local_columns(problem: Problem, labels) -> np.ndarray:
    names = [k.name for k in problem.unknowns]
    return np.array([i for i, n in enumerate(names)
                     if "[" in n and n.split("[", 1)[1][:-1] in set(labels)], dtype=int)


def _group_rows(space: ResidualSpace, labels) -> np.ndarray:
    """The problem's residual rows of the group's touches and lengths."""
    g = next(g for g in space.groups if g.labels == tuple(labels))
    return np.sort(np.concatenate([space.kept[g.rows], g.constraints]))


def refit_group(space: ResidualSpace, labels, refit) -> np.ndarray:
    """Whitened deleted residuals (on the group's kept rows, in the space's order) of the
    group ``labels`` from an exact refit without it."""
    p, u = space.problem, space.u
    sub = without(p, labels)
    params, centres, points, radii = p.split(u)
    keep_s = [k for k, lab in enumerate(p.sphere_labels) if lab not in labels]
    keep_p = [k for k, lab in enumerate(p.point_labels) if lab not in labels]
    reg = _registrations(p, u)
    keep_e = [k for k, lab in enumerate(getattr(p, "external_labels", ())) if lab not in labels]
    extra = {} if reg is None else {"registrations": reg[keep_e]}
    u0 = sub.pack(params, centres[keep_s], points[keep_p],
                  radii[0] if p.fit_radius else None, **extra)
    u_sub = np.asarray(refit(sub, u0), dtype=float)
    sp, sc, spt, sr = sub.split(u_sub)
    centres, points = centres.copy(), points.copy()
    centres[keep_s], points[keep_p] = sc, spt
    if reg is not None:
        reg = reg.copy()
        reg[keep_e] = _registrations(sub, u_sub)
        extra = {"registrations": reg}
    full = p.pack(sp, centres, points, sr[0] if p.fit_radius and len(sr) else None, **extra)
    full = _fit_locals(space, full, labels)
    r = p.raw_residuals(full)[:, None]
    d = space.whiten(r)[:, 0]
    g = next(g for g in space.groups if g.labels == tuple(labels))
    return d[g.rows]


def _registrations(problem: Problem, u: np.ndarray):
    """(F, 6) the external instruments' registrations of ``u``, None when there are none."""
    if not getattr(problem, "external_labels", None):
        return None
    return problem.registrations(u)


def _fit_locals(space: ResidualSpace, u: np.ndarray, labels) -> np.ndarray:
    """``u`` with the group's local unknowns refitted to its rows, all else held."""
    p = space.problem
    cols, rows = _local_columns(p, labels), _group_rows(space, labels)
    w = np.ones(len(rows))
    w[np.isin(rows, space.constraint_rows)] = EXACT_WEIGHT
    u = u.copy()
    for _ in range(LOCAL_STEPS):
        r, J = p._raw(u, True)
        A = space.whiten_rows(rows, J[np.ix_(rows, cols)]) * w[:, None]
        b = space.whiten_rows(rows, r[rows, None])[:, 0] * w
        step = np.linalg.lstsq(A, -b, rcond=None)[0]
        u[cols] += step
        if np.max(np.abs(step)) < 1e-13:
            break
    return u


def exact_deleted(space: ResidualSpace, refit) -> dict:
    """{group labels: whitened deleted residuals} for every group whose problem without it can
    be fitted (a group that alone carries something the rest cannot fit is left to the
    linearised form)."""
    out = {}
    for g in space.groups:
        try:
            out[g.labels] = refit_group(space, g.labels, refit)
        except ArmcalError:
            continue
    return out
