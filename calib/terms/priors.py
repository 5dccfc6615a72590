"""Empirical-Bayes priors of the error terms: fit only what the data show, as far as they show it.

A model with many error terms (e.g. 24 encoder harmonics) on data that determine some of them
poorly is, fitted by plain least squares, a worse predictor than the geometric model alone:
weakly determined combinations are fitted to the noise and extrapolate wildly (on the
simulated `complete` arm, seeds 1-3, ``rpy+:compliance,encoder4`` fitted by least squares
missed held-out points by 11.6-19.5 um RMS, fitted as below by 2.3-4.5 um). The remedy used
here is the textbook one for many
small, poorly separated effects (ridge regression with its variances estimated from the data,
i.e. type-II maximum likelihood):

* the term parameters are grouped by what they are -- encoder harmonics of order k (all joints,
  ``a_k`` and ``b_k``), the column's scale error, the link compliances;
* each group g gets a zero-mean Gaussian prior of standard deviation ``tau_g``;
* ``tau_g`` and the residual standard deviation ``sigma`` maximise the marginal likelihood of
  the residuals of the geometric fit, in the linearised model with the geometry (and the
  artifacts) profiled out;
* a group whose likelihood gain over ``tau_g = 0`` is not significant (likelihood-ratio
  statistic below 2.71: 5 % for one variance parameter on its boundary) is held at nominal:
  the data do not show it.

The fit is then least squares with one pseudo-residual ``sigma * x / tau_g`` per free term
parameter (the prior), and its covariance is the posterior one. On data that carry no term
effect (a rigid arm, exact encoders) every group is held and the model predicts as its base.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..units import ARCSEC

#: unit in which each kind's prior standard deviation is optimised and reported
UNIT = {"fine_angle": (ARCSEC, "arcsec"), "ratio": (1e-6, "ppm"),
        "compliance": (1e-6, "urad_per_n_m"), "deflection": (1e-6, "urad")}
#: likelihood-ratio threshold (5 % for a variance on the boundary of its range)
LR_THRESHOLD = 2.71
TAU_RANGE = (1e-4, 1e5)  # in the unit of the group
#: the profile likelihood of each group's tau is tabulated at this many sizes, geometrically
#: spaced from PROFILE_SPAN[0] to PROFILE_SPAN[1] times its upper end ``tau_upper``
PROFILE_NODES = 41
PROFILE_SPAN = (1e-2, 30.0)
START_TAUS = (0.3, 3.0, 30.0)  # starting values of the optimisation, in the unit of the group


def term_group(name: str) -> str | None:
    """Prior group of a parameter name; None for geometric parameters."""
    if name.startswith("encoder."):
        last = name.rsplit(".", 1)[1]
        return "encoder.scale" if last == "scale" else f"encoder.harmonic{last[1:]}"
    if name.startswith("compliance."):
        return "compliance"
    if name.startswith("elastic."):
        return "elastic"
    return None


@dataclass(frozen=True)
class TermPriors:
    """tau: {group: prior standard deviation [SI]} (0: held at nominal); sigma: residual
    standard deviation (the problem's residual units); lr: {group: likelihood-ratio
    statistic}; units: {group: (factor SI per unit, unit name)}; tau_upper: {group: the
    largest tau [SI] the data cannot exclude} -- the upper end of the profile-likelihood
    interval ``2 (nll(tau) - nll_min) <= LR_THRESHOLD``, the other groups at their estimates
    (the size a held group can still have in the truth; capped at ``TAU_RANGE``);
    profile: {group: (sizes (K,) [SI], deviance (K,))} -- the same profile likelihood
    tabulated, as ``2 (l(tau) - min l)`` (the minimum over the table and tau = 0), at
    :data:`PROFILE_NODES` sizes (what the floor's size distribution is made of,
    ``calib.analysis.estimator.term_size_draws``)."""

    tau: dict
    sigma: float
    lr: dict
    units: dict
    tau_upper: dict = field(default_factory=dict)
    profile: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        def group(g):
            f, unit = self.units[g]
            out = {f"tau_{unit}": self.tau[g] / f, "likelihood_ratio": self.lr[g],
                   "held": self.tau[g] == 0.0}
            if g in self.tau_upper:
                out[f"tau_upper_{unit}"] = self.tau_upper[g] / f
            return out

        return {
            "method": "type-II maximum likelihood per group; groups with a likelihood-ratio "
                      f"statistic < {LR_THRESHOLD} held at nominal",
            "sigma": self.sigma,
            "groups": {g: group(g) for g in self.tau},
        }


def _marginal(AtA, Atb, bb, m, gi, n_groups):
    """Negative log marginal likelihood of b ~ N(0, s2 I + A D A^T) and its gradient.

    A (m, n) term columns in group units with the geometry profiled out (only A^T A, A^T b,
    b^T b and m are needed); D = diag(tau[gi]^2); p = (log s2, log tau_1..G). With
    K = A^T A + s2 D^-1 and y = K^-1 A^T b::

        2 nll = (b^T b - y^T A^T b) / s2 + (m - n) log s2 + log det K + log det D
    """
    onehot = np.eye(n_groups)[gi]  # (n, G)

    def nll(p, held=()):
        s2 = np.exp(p[0])
        t2 = np.exp(2.0 * p[1:])[gi]
        keep = ~np.isin(gi, held)
        grad = np.zeros_like(p)
        if not keep.any():
            grad[0] = 0.5 * (m - bb / s2)
            return 0.5 * (bb / s2 + m * p[0]), grad
        d = s2 / t2[keep]
        K = AtA[np.ix_(keep, keep)] + np.diag(d)
        try:
            c = np.linalg.cholesky(K)
        except np.linalg.LinAlgError:
            return np.inf, grad
        Kinv = np.linalg.inv(K)
        y = Kinv @ Atb[keep]
        q = bb - Atb[keep] @ y
        n = int(keep.sum())
        value = 0.5 * (q / s2 + (m - n) * p[0] + 2 * np.sum(np.log(np.diag(c)))
                       + np.sum(np.log(t2[keep])))
        dKy = d * y**2  # y^T dK y for dK = d (diagonal), per entry
        tr = d * np.diag(Kinv)
        grad[0] = 0.5 * (-q / s2 + np.sum(dKy) / s2 + (m - n) + np.sum(tr))
        # d/dlog tau_i: dK_ii = -2 d_i
        per = 0.5 * (-2 * dKy / s2 - 2 * tr + 2.0)
        grad[1:] = per @ onehot[keep]
        return value, grad

    return nll


def _linearised(problem, u):
    """The type-II likelihood's inputs at ``u``: (nll, group names, units {group: (SI per
    unit, name)}, log s2 of the residuals' mean square)."""
    names = [k.name for k in problem.unknowns]
    groups = [term_group(n) if i < problem.n_free else None for i, n in enumerate(names)]
    T = np.array([g is not None for g in groups])
    if not T.any():
        return None
    gnames = sorted({g for g in groups if g})
    gi = np.array([gnames.index(g) for g in np.array(groups, dtype=object)[T]])
    kinds = {g: k.kind for g, k in zip(groups, problem.unknowns, strict=True) if g}
    units = {g: UNIT[kinds[g]] for g in gnames}
    unit = np.array([units[groups[i]][0] for i in np.flatnonzero(T)])
    r, J = problem.data_jacobian(u)
    s = problem.column_scales
    JG = (J * s)[:, ~T]
    A = J[:, T] * unit
    U, sv, _ = np.linalg.svd(JG, full_matrices=False)
    Q = U[:, sv > 1e-7 * sv[0]] if sv.size else U[:, :0]
    Ap, b = A - Q @ (Q.T @ A), r - Q @ (Q.T @ r)
    m = len(r) - Q.shape[1]
    AtA, Atb, bb = Ap.T @ Ap, Ap.T @ b, float(b @ b)
    nll = _marginal(AtA, Atb, bb, m, gi, len(gnames))
    return nll, gnames, units, np.log(max(bb, 1e-300) / m)


def _profile_sigma(nll, p, held, bounds) -> float:
    """min over log s2 of nll(p, held), the taus as in p."""
    from scipy.optimize import minimize  # imported on use: `armcal calibrate` starts faster

    def sub(q):
        v, gr = nll(np.concatenate([q, p[1:]]), held)
        return v, gr[:1]

    return float(minimize(sub, p[:1], jac=True, method="L-BFGS-B", bounds=bounds[:1]).fun)


def _profile(nll, best, k, held, bounds):
    """l(log tau) of group k: the likelihood profiled over sigma, the other groups at
    ``best`` (held ones held); and l at tau = 0."""
    others = [h for h in held if h != k]

    def profile(log_t):
        p = best.copy()
        p[1 + k] = log_t
        return _profile_sigma(nll, p, others, bounds)

    return profile, _profile_sigma(nll, best, others + [k], bounds)


def _tau_upper(nll, best, k, held, bounds) -> tuple[float, float]:
    """The largest tau of group k (in its unit) that the data cannot exclude: the upper end
    of ``{t: 2 (l(t) - min l) <= LR_THRESHOLD}`` with l(t) the likelihood profiled over sigma,
    the other groups at ``best`` (held ones held); and min l."""
    from scipy.optimize import brentq, minimize_scalar

    profile, at_zero = _profile(nll, best, k, held, bounds)
    lo, hi = bounds[1 + k]
    inner = minimize_scalar(profile, bounds=(lo, hi), method="bounded",
                            options={"xatol": 1e-3})
    start = inner.x if inner.fun < at_zero else lo
    low = min(at_zero, float(inner.fun))
    level = low + LR_THRESHOLD / 2

    def excess(log_t):
        return profile(log_t) - level

    if excess(hi) <= 0:
        return float(np.exp(hi)), low
    if excess(start) >= 0:
        return float(np.exp(start)), low
    return float(np.exp(brentq(excess, start, hi, xtol=1e-4))), low


def _tabulate(nll, best, k, held, bounds, upper: float, low: float):
    """(sizes (K,) in the group's unit, deviance 2 (l - min l) (K,)) of group k on
    :data:`PROFILE_NODES` sizes from ``PROFILE_SPAN`` times ``upper`` (within the bounds)."""
    profile, _ = _profile(nll, best, k, held, bounds)
    lo, hi = bounds[1 + k]
    logs = np.clip(np.log(upper) + np.log(np.geomspace(*PROFILE_SPAN, PROFILE_NODES)), lo, hi)
    logs = np.unique(logs)
    values = np.array([profile(t) for t in logs])
    return np.exp(logs), 2.0 * (values - min(low, float(values.min())))


def estimate_priors(problem, u) -> TermPriors | None:
    """Priors of the free term parameters of ``problem`` from its residuals at ``u`` (the
    geometric fit, terms at nominal). None when the problem has no free term parameter."""
    from scipy.optimize import minimize

    lin = _linearised(problem, u)
    if lin is None:
        return None
    nll, gnames, units, s2_0 = lin
    bounds = [(s2_0 - 30.0, s2_0 + 5.0)] + [tuple(np.log(TAU_RANGE))] * len(gnames)
    # the likelihood can be flat or have several maxima: start from several values
    starts = [np.concatenate([[s2_0], np.full(len(gnames), np.log(t))]) for t in START_TAUS]
    fits = [minimize(nll, p0, jac=True, method="L-BFGS-B", bounds=bounds) for p0 in starts]
    best = min(fits, key=lambda f: f.fun).x
    held: list[int] = []
    lr = {}
    for k, g in enumerate(gnames):  # likelihood ratio of each group against tau_g = 0
        lr[g] = float(2.0 * (_profile_sigma(nll, best, [k] + held, bounds)
                             - nll(best, held)[0]))
        if lr[g] < LR_THRESHOLD:
            held.append(k)
    if held:  # re-estimate the rest without the held groups
        best = _refit(nll, best, held, bounds)
    tau = {g: (0.0 if k in held else float(np.exp(best[1 + k])) * units[g][0])
           for k, g in enumerate(gnames)}
    upper, profile = {}, {}
    for k, g in enumerate(gnames):
        t_up, low = _tau_upper(nll, best, k, held, bounds)
        sizes, deviance = _tabulate(nll, best, k, held, bounds, t_up, low)
        upper[g] = t_up * units[g][0]
        profile[g] = (sizes * units[g][0], deviance)
    return TermPriors(tau, float(np.sqrt(np.exp(best[0]))), lr, units, upper, profile)


def _refit(nll, best, held, bounds) -> np.ndarray:
    """``best`` with sigma and the taus of the groups not ``held`` re-estimated."""
    from scipy.optimize import minimize

    free = [k for k in range(len(best) - 1) if k not in held]
    sel = np.concatenate([[0], 1 + np.array(free, dtype=int)])

    def nll_free(q):
        p = best.copy()
        p[sel] = q
        v, gr = nll(p, held)
        return v, gr[sel]

    q = minimize(nll_free, best[sel], jac=True, method="L-BFGS-B",
                 bounds=[bounds[0]] + [bounds[1]] * len(free)).x
    out = best.copy()
    out[sel] = q
    return out
