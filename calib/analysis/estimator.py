"""The first-order error of the estimator actually used, in the fitted parameters.

A fit minimises its weighted residual rows -- the data rows (touches, calibrated lengths)
and, for a model with error terms fitted with empirical-Bayes priors, one prior row per term
parameter of a group with tau > 0 (:mod:`calib.terms.priors`) -- over the identifiable
subspace (the rank rule), with the held term groups and what the geometric model alone cannot
determine held fixed (the problem's gauge). Linearised around the truth x_t, with
``d = x_t - x_nominal`` and reading noise e on the data rows::

    x_hat - x_t = E d - M_d e,   E = M_d J - I

M (:func:`estimator_map`) is the pseudo-inverse of the column-scaled Jacobian of all rows, M_d
its data-row columns, J the data rows' Jacobian with *every* column (held groups too: the
truth still moves the data along them). On identifiable directions fitted without a prior
``M_d J = I``: the fit is unbiased there and only the noise term is left
(:func:`param_covariance`, the sandwich). A shrunk or held term group is biased by ``E d``,
which depends on the truth's term parameters d_T: :func:`term_bias` takes them from their
posterior given the data (:func:`term_posterior`).
"""

from __future__ import annotations

import numpy as np

from ..linalg.subspace import RCOND, scaled_svd

#: rows whose noise is zero (the calibrated lengths of exact artifacts) are given this
#: fraction of the median touch residual's standard deviation in the posterior of the terms
#: (they then act as the near-exact constraints they are)
EXACT_ROW_SHARE = 1e-3
#: the floor averages the bias over this many draws of the term groups' sizes
#: (:func:`term_size_draws`), drawn with this seed
SIZE_DRAWS = 16
SIZE_SEED = 0
#: a group's size distribution ends where its profile deviance reaches this value
#: (2 (l - min l) = 9: the likelihood at 1.1 % of its peak)
DEVIANCE_SUPPORT = 9.0


def residual_noise(problem, u: np.ndarray, joint_sigma: np.ndarray,
                   length_sigma: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Noise of the unweighted residuals of ``problem`` at ``u`` from independent reading
    errors of standard deviation ``joint_sigma`` (4,) per touch and ``length_sigma`` [m] per
    calibrated length: (variances (m,) [m^2], covariance blocks (Q, 3, 3) [m^2] of the
    point-touch residuals, one block per touch). The covariance is block diagonal: one block
    per touch."""
    params, centres, _, _ = problem.split(u)
    tips, Jq = problem.model.jacobian_joints(params, problem.data.joints)
    cq = np.einsum("nij,j,nkj->nik", Jq, np.asarray(joint_sigma, float) ** 2, Jq)
    d = tips[problem.sphere_rows] - centres[problem.sphere_of_row]
    n = d / np.linalg.norm(d, axis=1)[:, None]
    blocks = cq[problem.point_rows]
    var = np.concatenate([np.einsum("ni,nij,nj->n", n, cq[problem.sphere_rows], n),
                          np.full(len(problem.length_values), length_sigma**2),
                          np.einsum("nii->ni", blocks).ravel()])
    return var, blocks


def estimator_map(problem, u: np.ndarray, rcond: float = RCOND) -> np.ndarray:
    """M (n, rows) in column units: the first-order response of the fitted unknowns to the
    weighted residual rows (data rows, then the terms' prior rows if any), ``-M`` times a
    change of the rows being the change of the solution; the pseudo-inverse of the
    column-scaled Jacobian on its identifiable subspace (the rank rule)."""
    _, J = problem.jacobian(u)
    U, S, Vt, keep = scaled_svd(problem, J, rcond)
    return (Vt[keep].T / S[keep]) @ U[:, keep].T


def param_covariance(problem, u: np.ndarray, joint_sigma: np.ndarray | None = None,
                     touch_sigma: float | None = None, length_sigma: float = 0.0,
                     rcond: float = RCOND, M: np.ndarray | None = None) -> np.ndarray:
    """Covariance (n_free, n_free) [SI] of the fitted free parameters of ``problem`` (fitted
    as weighted by ``problem.weights``) from the readings' noise, on the identifiable
    subspace (sandwich form ``M_d W S W M_d'``).

    Residual noise: from ``joint_sigma`` (4,) (:func:`residual_noise`), else
    ``touch_sigma`` [m] on every unweighted residual, else unit variance of the weighted
    residuals (a fit weighted by its noise model). The terms' prior rows carry no noise:
    what they do to the error is the bias (:func:`term_bias`). ``M``: :func:`estimator_map`
    if already computed."""
    M = estimator_map(problem, u, rcond) if M is None else M
    m = problem.n_residuals  # data rows; error terms' prior rows may follow
    if joint_sigma is None:
        sigma = 1.0 if touch_sigma is None else touch_sigma * problem.weights
        Md = M[:, :m] * sigma
        cov_z = Md @ Md.T
    else:
        var, blocks = residual_noise(problem, u, joint_sigma, length_sigma)
        Mw = M[:, :m] * problem.weights  # the sandwich's middle: W S W, S block diagonal
        k = m - 3 * len(blocks)
        cov_z = (Mw[:, :k] * var[:k]) @ Mw[:, :k].T
        if len(blocks):
            Mp = Mw[:, k:].reshape(len(M), len(blocks), 3)
            cov_z += np.einsum("api,pij,bpj->ab", Mp, blocks, Mp)
    s = problem.column_scales
    nf = problem.n_free
    return (cov_z * np.outer(s, s))[:nf, :nf]


def term_columns(problem) -> tuple[np.ndarray, list]:
    """(indices of the free term parameters among the unknowns, their prior groups)."""
    from ..terms.priors import term_group

    groups = [term_group(k.name) for k in problem.unknowns[: problem.n_free]]
    idx = np.array([i for i, g in enumerate(groups) if g is not None], dtype=int)
    return idx, [groups[i] for i in idx]


def term_sizes(problem, cap: dict | None = None) -> dict:
    """{group: the largest size [SI] the data cannot exclude}: ``TermPriors.tau_upper`` (the
    upper end of the group's profile-likelihood interval at the holding threshold), at most
    ``cap`` {group: SI} (a documented prior range): the sizes of the floor's upper point
    ``floor_p95_um``."""
    pri = problem.priors
    cap = cap or {}
    return {g: max(min(pri.tau_upper.get(g, t), cap.get(g, np.inf)), 1e-30)
            for g, t in pri.tau.items()}


def size_distribution(sizes: np.ndarray, deviance: np.ndarray,
                      cap: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """The distribution of a term group's size tau given the data: (sizes (K,) [SI], cdf
    (K,)), piecewise linear in tau. Density ``exp(-deviance / 2)`` -- the profile likelihood
    tabulated by ``TermPriors.profile`` (flat below its first size, to tau = 0) -- times a
    uniform prior on ``[0, cap]`` (a documented prior range), restricted to the sizes whose
    deviance is at most :data:`DEVIANCE_SUPPORT`."""
    t = np.concatenate([[0.0], np.asarray(sizes, float)])
    dev = np.concatenate([[deviance[0]], np.asarray(deviance, float)])
    if cap < t[-1]:
        t, dev = np.append(t[t < cap], cap), np.append(dev[t < cap], np.interp(cap, t, dev))
    beyond = np.flatnonzero((dev > DEVIANCE_SUPPORT) & (t > t[np.argmin(dev)]))
    if beyond.size:  # the support ends where the deviance first reaches the threshold
        i = beyond[0]
        end = np.interp(DEVIANCE_SUPPORT, dev[i - 1:i + 1], t[i - 1:i + 1])
        t, dev = np.append(t[:i], end), np.append(dev[:i], DEVIANCE_SUPPORT)
    dens = np.exp(-0.5 * (dev - dev.min()))
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(t))])
    if cdf[-1] <= 0:
        return t[-1:], np.ones(1)
    return t, cdf / cdf[-1]


def _inverse_cdf(t: np.ndarray, cdf: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Sizes at probabilities p of the piecewise-linear density with nodes t and cdf."""
    if t.size == 1:
        return np.full(len(p), t[0])
    dens = np.diff(cdf) / np.diff(t)  # mean density per interval; the linear parts solved
    out = np.empty(len(p))
    for j, pj in enumerate(p):
        i = min(int(np.searchsorted(cdf, pj, side="right")) - 1, len(t) - 2)
        out[j] = t[i] + (pj - cdf[i]) / dens[i] if dens[i] > 0 else t[i]
    return out


def term_size_draws(problem, cap: dict | None = None, n: int | None = None) -> list[dict]:
    """``n`` (default :data:`SIZE_DRAWS`) equally weighted {group: tau [SI]} from the
    groups' size distributions (:func:`size_distribution` with ``cap`` {group: SI}, the
    groups independent): a stratified sample -- group g's k-th draw its
    ``(pi_g(k) + 1/2) / n`` quantile, pi_g a permutation drawn with :data:`SIZE_SEED`."""
    pri = problem.priors
    cap = cap or {}
    n = SIZE_DRAWS if n is None else n
    rng = np.random.default_rng(SIZE_SEED)
    probs = (np.arange(n) + 0.5) / n
    columns = {}
    for g in sorted(pri.tau):
        t, cdf = size_distribution(*pri.profile[g], cap.get(g, np.inf))
        columns[g] = np.maximum(_inverse_cdf(t, cdf, probs[rng.permutation(n)]), 1e-30)
    return [{g: float(c[k]) for g, c in columns.items()} for k in range(n)]


def _whitened(problem, u, joint_sigma, length_sigma):
    """Data rows whitened by their noise: (residuals (m,), Jacobian (m, n) column-scaled,
    every column)."""
    r, J = problem.data_jacobian(u, projected=False)
    Js = J * problem.column_scales
    var, blocks = residual_noise(problem, u, joint_sigma, length_sigma)
    w = problem.weights
    k = problem.n_residuals - 3 * len(blocks)
    sd = np.sqrt(var[:k]) * w[:k]
    ns = len(problem.sphere_rows)
    floor_sd = EXACT_ROW_SHARE * float(np.median(sd[:ns])) if ns else 1e-12
    sd = np.maximum(sd, floor_sd)
    out_r, out_J = r.copy(), Js.copy()
    out_r[:k] /= sd
    out_J[:k] /= sd[:, None]
    for b, C in enumerate(blocks):
        rows = slice(k + 3 * b, k + 3 * b + 3)
        L = np.linalg.cholesky(C * np.outer(w[rows], w[rows]) + floor_sd**2 * np.eye(3))
        out_r[rows] = np.linalg.solve(L, r[rows])
        out_J[rows] = np.linalg.solve(L, Js[rows])
    return out_r, out_J


def term_posterior(problem, u: np.ndarray, joint_sigma: np.ndarray, sizes: dict,
                   length_sigma: float = 0.0, rows=None) -> tuple[np.ndarray, np.ndarray]:
    """Posterior of the truth's departure from the nominal in the free term parameters,
    given the data, linearised at ``u``: (mean (k,), covariance (k, k)) [SI] over
    :func:`term_columns`. Model: the data rows whitened by the readings' noise
    (``joint_sigma``, ``length_sigma``), each term group a zero-mean Gaussian of standard
    deviation ``sizes[group]`` [SI], the geometry and the artifacts unknown (flat), the
    geometric gauge (what the geometric model alone cannot determine) left out. ``rows``:
    :func:`posterior_rows` of these inputs when already computed."""
    idx, groups, s, JtJ, Jtr, Z, x_dep = (posterior_rows(problem, u, joint_sigma, length_sigma)
                                          if rows is None else rows)
    prec = np.zeros(len(s))
    prec[idx] = (s[idx] / np.array([sizes[g] for g in groups])) ** 2
    lz = Z.T @ (JtJ + np.diag(prec)) @ Z
    shift = -Z @ np.linalg.solve(lz, Z.T @ (Jtr + prec * x_dep))
    cov = Z @ np.linalg.solve(lz, Z.T)
    mean = (x_dep + shift)[idx] * s[idx]
    return mean, cov[np.ix_(idx, idx)] * np.outer(s[idx], s[idx])


def posterior_rows(problem, u: np.ndarray, joint_sigma: np.ndarray, length_sigma: float = 0.0):
    """What :func:`term_posterior` needs besides the sizes: (term columns, their groups,
    column scales, J'J and J'r of the whitened data rows, the basis Z off the geometric
    gauge, the fit's departure from the nominal in column units)."""
    idx, groups = term_columns(problem)
    s = problem.column_scales
    rt, Jt = _whitened(problem, u, joint_sigma, length_sigma)
    n = problem.n_unknowns
    G = problem.geometry_gauge
    Z = np.linalg.svd(np.eye(n) - G @ G.T)[0][:, : n - G.shape[1]] if G.size else np.eye(n)
    x_dep = np.zeros(n)  # the fit's departure from the nominal, column units
    x_dep[idx] = ((u - problem.pack(problem.nominal, *_zero_artifacts(problem))) / s)[idx]
    return idx, groups, s, Jt.T @ Jt, Jt.T @ rt, Z, x_dep


def _zero_artifacts(problem):
    return (np.zeros((len(problem.sphere_labels), 3)), np.zeros((len(problem.point_labels), 3)))


def bias_response(problem, u: np.ndarray, M: np.ndarray | None = None,
                  rcond: float = RCOND) -> tuple[np.ndarray, np.ndarray]:
    """(term columns (k,), E (n_free, k) [SI per SI]): the fitted free parameters' error per
    unit of the truth's departure in each free term parameter, ``E = M_d J - I`` with J the
    data rows' Jacobian with every column (a held group's too: the truth still moves the
    data along it, and the fit absorbs what it can)."""
    idx, _ = term_columns(problem)
    M = estimator_map(problem, u, rcond) if M is None else M
    nf, s = problem.n_free, problem.column_scales
    _, J = problem.data_jacobian(u, projected=False)
    E = M[:nf, : problem.n_residuals] @ (J[:, idx] * s[idx])  # (nf, k) column units
    E[idx, np.arange(idx.size)] -= 1.0
    return idx, E * s[:nf, None] / s[idx]  # SI: dx_i = s_i (E dz)_i, dz_j = d_j / s_j


def term_bias(problem, u: np.ndarray, joint_sigma: np.ndarray, M: np.ndarray | None = None,
              cap: dict | None = None, length_sigma: float = 0.0, rcond: float = RCOND
              ) -> tuple[list[tuple[np.ndarray, np.ndarray]], tuple[np.ndarray, np.ndarray]] | None:
    """The estimator's bias ``E d`` in the free parameters (:func:`bias_response`) from the
    truth's term parameters d_T ~ :func:`term_posterior`, as (mean (n_free,), covariance
    (n_free, n_free)) [SI] pairs: (one per draw of the groups' sizes (:func:`term_size_draws`
    with ``cap``) -- equally weighted, their mixture is the bias's distribution given the
    data --, the one at the largest sizes the data cannot exclude (:func:`term_sizes`)).
    E and the posterior's rows are computed once for all. None for a problem without term
    priors."""
    if problem.priors is None or not term_columns(problem)[0].size:
        return None
    _, E = bias_response(problem, u, M, rcond)
    rows = posterior_rows(problem, u, joint_sigma, length_sigma)
    pairs = []
    for sizes in [*term_size_draws(problem, cap), term_sizes(problem, cap)]:
        mean_t, cov_t = term_posterior(problem, u, joint_sigma, sizes, length_sigma, rows)
        pairs.append((E @ mean_t, E @ cov_t @ E.T))
    return pairs[:-1], pairs[-1]
