"""Model adequacy without the truth: does the fitted model explain the residuals?

Every diagnostic works on the whitened residuals projected off the model's span
(:class:`calib.analysis.residual_space.ResidualSpace`: ``e``, with ``dof`` degrees of freedom),
for any base model and terms and any estimator. Each is a family of hypothesis tests; the
families share one family-wise level ``level``: each of the F families tested is at
``level / F`` (Bonferroni), with Holm's step-down correction over the family's own tests, so
on an adequate model some warning appears with probability <= ``level``:

- ``chi2`` -- residual RMS against the readings' noise (only when the noise is known):
  ``|e|^2 ~ chi2(dof)``; fires when the residuals are larger than the noise explains.
- ``harmonics`` -- per revolute joint i and harmonic k = 1..K not in the model: regress e on
  the projected columns of an encoder error ``a cos k theta_i + b sin k theta_i`` (the
  residuals' sensitivity to theta_i times the harmonic); F-test with (2, dof - 2) degrees of
  freedom. A significant k names an unmodelled harmonic of that encoder, its amplitude the
  fitted ``hypot(a, b)``.
- ``column`` -- per prismatic joint: a reading error and a small rigid motion of the arm
  that vary smoothly with the joint's travel (Legendre polynomials 1..3 and 1..2 of the
  normalised travel): F-test; names a column error (tilt, scale, straightness).
- ``drift`` -- changes linear in the session's time (the touches' time stamps when the data
  carry them, else the touch order), four candidates: the lengths growing together (a
  uniform thermal growth; on an arm with a column, and the column's growth on its own),
  each link's length (its length parameters times themselves), each joint's zero creeping,
  the arm moving against the artifacts; F-tests; names a change during the session.
- ``mount`` -- the arm tilting under its own weight's moment about its base (the moments of
  weights at the joints' origins and the probe, about a pivot on the base's axis; with the
  model's mass model, two more candidates: the known links' weight moment, tilting about the
  base's x and y axes with a compliance each, and with one compliance for both, the isotropic
  mount of a symmetric tripod); F-tests; names a compliant mount or column.
- ``probe`` -- sphere touches only: the stylus bending under the trigger force (the
  displacement ``n - s (s.n)``, n the contact normal, s the stylus: the force's part across
  the stylus, one unknown compliance x force) and the probe ball's form (its radius varying
  with the contact direction in the last joint's frame: real spherical harmonics of degrees
  2..4, their directions the probing sees well, :data:`BALL_FORM_VISIBLE`); F-tests; names a
  bending stylus or an out-of-round ball.
- ``artifacts`` -- leave one artifact out (its group: a sphere, a ball bar's two spheres, a
  fixed point): the linearised deleted residuals of its rows (Sherman-Morrison-Woodbury on its
  block of the hat matrix) and the F-test of a mean shift of those rows, (q_a, dof - q_a);
  names an artifact the others do not agree with. ``mode="exact"`` refits without it.

Harmonics, column, drift, mount and probe are selected forward together (:func:`select`): one
unmodelled error is reported once, by the candidate that explains it best.

The F-tests need no noise level (they compare the explained part with the rest of the same
residuals), so they run on data without a stated noise too (then on the fit's own weights).
Under the null (the model's span holds the truth, Gaussian noise) some family fires with
probability <= ``level``; ``tests/test_diagnostics.py`` measures it on in-span data.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import special

from ..kinematics.chain import TRANS
from ..linalg.spherical import real_harmonics
from ..problem.residuals import Problem
from ..terms.model import MAX_HARMONIC, MAX_HARMONIC_GENERAL
from ..units import ARCSEC
from .residual_space import ResidualSpace

#: default family-wise level of all the diagnostics together
LEVEL = 0.05
#: highest encoder harmonic tested
HARMONICS = 32
#: a candidate column whose projection keeps less than this of its norm is in the span
IN_SPAN = 1e-6
#: a direction of a candidate's projected columns whose singular value is below this times
#: the candidate's largest column norm is (nearly) in the model's span and not tested: what
#: is left of it is rounding, or the part of a direction the rank rule dropped from the model
#: (a weakly identified parameter combination), and its F would be arbitrary
NEAR_SPAN = 1e-3
#: a candidate is tested only when the residuals have at least this many dof per column it
#: uses: with fewer, the rest's variance is too poorly known and the F-test's tail is heavier
#: than its nominal level (a 22-column ball form on 43 dof fired in 3 of 100 in-span cases at
#: 0.36 %)
DOF_PER_COLUMN = 3
FAMILIES = ("chi2", "harmonics", "column", "drift", "mount", "probe", "artifacts")
#: spherical-harmonic degrees of the ball-form candidate (0 and 1, the radius and the probe's
#: offset, are in every model)
BALL_FORM_DEGREES = (2, 3, 4)
#: of the ball form's directions (right singular vectors of its columns, 1 um per harmonic
#: coefficient, as the fitted model leaves them) those whose squared singular value is at
#: least this fraction of the largest one's are tested. With independent, equally likely
#: coefficients (the form model of models/ballform.py) a direction's expected noncentrality
#: is its squared singular value: the faint ones add degrees of freedom and little signal
#: (a sphere probed from one side sees its ball over a cap only)
BALL_FORM_VISIBLE = 0.1
#: 1 - leverage below which an artifact alone determines a direction (not cross-validated)
LEVERAGE_ONE = 1e-6


@dataclass(frozen=True)
class HypothesisTest:
    """One hypothesis test: family, subject, statistic, degrees of freedom, p-value and
    what it estimated (``detail``); ``significant`` after the family's Holm correction."""

    family: str
    subject: str
    statistic: float
    dof: tuple[int, ...]
    p: float
    detail: dict = field(default_factory=dict)
    significant: bool = False

    def to_json(self) -> dict:
        return {"subject": self.subject, "statistic": float(self.statistic),
                "dof": [int(d) for d in self.dof], "p": float(self.p),
                "significant": bool(self.significant), **self.detail}


@dataclass(frozen=True)
class Diagnostics:
    """The diagnostics of one fit: ``warnings`` (one line each: the effect and what to try),
    every test per family, the residual space's dof and, with a known noise, the RMS of the
    whitened residuals (1 when they are noise)."""

    warnings: list[str]
    tests: dict[str, list[HypothesisTest]]
    level: float
    dof: int
    noise: str
    rms_ratio: float | None
    mode: str
    family_level: float | None = None  # each family's level (level / the families tested)

    def fired(self, family: str) -> bool:
        return any(t.significant for t in self.tests.get(family, []))

    def to_json(self) -> dict:
        return {
            "warnings": list(self.warnings),
            "level": self.level,
            "family_level": self.family_level,
            "correction": "Bonferroni over the families, Holm within each",
            "dof": self.dof,
            "noise": self.noise,
            "rms_ratio": self.rms_ratio,
            "mode": self.mode,
            "fired": {f: self.fired(f) for f in FAMILIES if f in self.tests},
            "tests": {f: [t.to_json() for t in ts] for f, ts in self.tests.items()},
        }


# -------------------------------------------------------------------------- statistics
def holm(tests: list[HypothesisTest], level: float) -> list[HypothesisTest]:
    """``tests`` with ``significant`` set by Holm's step-down procedure at ``level``."""
    order = np.argsort([t.p for t in tests], kind="stable")
    sig = np.zeros(len(tests), bool)
    for rank, i in enumerate(order):
        if tests[i].p > level / (len(tests) - rank):
            break
        sig[i] = True
    return [HypothesisTest(t.family, t.subject, t.statistic, t.dof, t.p, t.detail, bool(s))
            for t, s in zip(tests, sig, strict=True)]


def f_test(space: ResidualSpace, X: np.ndarray):
    """(F, q, p, coefficients) of regressing the projected residuals on candidate columns
    ``X`` (m, k) (problem rows, unwhitened); None when the columns are in the model's span
    or too many for the dof (fewer than DOF_PER_COLUMN dof per column)."""
    Xw = space.whiten(X)
    return f_test_projected(space, Xw, space.project_whitened(Xw))


def f_test_projected(space: ResidualSpace, Xw: np.ndarray, Xt: np.ndarray):
    """:func:`f_test` of whitened columns ``Xw`` (m', k) and their projection ``Xt``."""
    keep = np.linalg.norm(Xt, axis=0) > IN_SPAN * np.maximum(np.linalg.norm(Xw, axis=0), 1e-300)
    if not keep.any():
        return None
    Xk = Xt[:, keep]
    U, S, Vt = np.linalg.svd(Xk, full_matrices=False)
    good = S > max(1e-8 * S[0], NEAR_SPAN * float(np.linalg.norm(Xw[:, keep], axis=0).max()))
    if not good.any():
        return None
    q = int(good.sum())
    if DOF_PER_COLUMN * q > space.dof:
        return None
    F, q, p, c = _f_statistic(space, U[:, good].T @ space.e, S[good], Vt[good])
    coef = np.zeros(Xw.shape[1])
    coef[keep] = c
    return F, q, p, coef


def _f_statistic(space: ResidualSpace, z: np.ndarray, S: np.ndarray, Vt: np.ndarray):
    """(F, q, p, coefficients) from the projections z (q,) of e on the candidate's left
    singular vectors, its singular values S (q,) and right vectors Vt (q, k)."""
    q = z.shape[0]
    ss = float(z @ z)
    rest = max(space.rss - ss, 1e-300)
    F = (ss / q) / (rest / (space.dof - q))
    return F, q, float(special.fdtrc(q, space.dof - q, F)), Vt.T @ (z / S)


def f_tests_projected(space: ResidualSpace, Xws: list, Xts: list, nws: list | None = None
                      ) -> list:
    """:func:`f_test_projected` of many candidates against one space: the candidates of one
    shape whose columns all stay out of the span are decomposed in one batched SVD (a
    forward selection tests hundreds of harmonics per round); the others one by one.
    ``nws``: the column norms of each ``Xws`` (k,) if known."""
    out: list = [None] * len(Xws)
    if nws is None:
        nws = [np.linalg.norm(Xw, axis=0) for Xw in Xws]
    groups: dict[tuple, list[int]] = {}
    for n, Xt in enumerate(Xts):
        groups.setdefault(Xt.shape, []).append(n)
    for idx in groups.values():
        Xt = np.stack([Xts[n] for n in idx])  # (g, m', k)
        nt = np.linalg.norm(Xt, axis=1)  # (g, k)
        nw = np.stack([nws[n] for n in idx])
        U, S, Vt = np.linalg.svd(Xt, full_matrices=False)
        whole = (nt > IN_SPAN * np.maximum(nw, 1e-300)).all(axis=1) & (
            S > np.maximum(1e-8 * S[:, :1], NEAR_SPAN * nw.max(axis=1, keepdims=True))
        ).all(axis=1) & (DOF_PER_COLUMN * S.shape[1] <= space.dof)
        every = np.ones(S.shape[1], dtype=bool)
        for g, n in enumerate(idx):  # U[g][:, every]: the layout f_test_projected has, same bits
            out[n] = (_f_statistic(space, U[g][:, every].T @ space.e, S[g], Vt[g][every])
                      if whole[g] else f_test_projected(space, Xws[n], Xts[n]))
    return out


def joint_kinds(problem: Problem) -> list[str]:
    """'prismatic' or 'revolute' per joint (the model's, else from the op each joint
    drives)."""
    kinds = getattr(problem.model.base, "joint_kinds", None)
    if kinds:
        return list(kinds)
    chain = problem.model.base.chain
    ops = {o.joint: ("prismatic" if o.kind == TRANS else "revolute")
           for o in chain.ops if o.joint >= 0}
    return [ops[j] for j in range(chain.n_joints)]


def joint_names(problem: Problem) -> list[str]:
    """The joints' names (the model's, else d{j} / theta{j})."""
    names = getattr(problem.model.base, "joint_names", None)
    if names:
        return list(names)
    return [("d" if k == "prismatic" else "theta") + str(j)
            for j, k in enumerate(joint_kinds(problem))]


def _legendre(x: np.ndarray, orders) -> np.ndarray:
    """(N, len(orders)) Legendre polynomials of x in [-1, 1]."""
    return np.stack([np.polynomial.legendre.Legendre.basis(k)(x) for k in orders], axis=1)


def _normalised(x: np.ndarray) -> np.ndarray:
    span = np.ptp(x)
    return 2 * (x - x.min()) / span - 1 if span > 0 else np.zeros_like(x)


def _rigid(tips: np.ndarray) -> np.ndarray:
    """(N, 3, 6) probe displacements of 3 translations and 3 small rotations about the base
    origin."""
    out = np.zeros((len(tips), 3, 6))
    for a in range(3):
        e = np.eye(3)[a]
        out[:, :, a] = e
        out[:, :, 3 + a] = np.cross(e, tips)
    return out


def _modulated(V: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(N, 3, k * j) displacement columns V (N, 3, k) times each of the functions f (N, j)."""
    return (V[:, :, :, None] * f[:, None, None, :]).reshape(len(V), 3, -1)


# ---------------------------------------------------------------------------- families
@dataclass(frozen=True)
class Candidate:
    """An error the model may lack: whitened columns ``Xw`` (m', k) of its effect on the
    residuals, and what to report about it (``detail``; ``amplitude``: report the fitted
    coefficients' hypot in arcsec)."""

    family: str
    subject: str
    Xw: np.ndarray
    detail: dict = field(default_factory=dict)
    amplitude: bool = False


def select(space: ResidualSpace, families: dict[str, list[Candidate]], level: float):
    """Forward selection with Holm's thresholds in every family at once.

    Each round tests every candidate left against the space. In each family the candidate
    with the smallest p is significant if p <= level / (the family's candidates left); of
    the families with one, the one whose p is smallest relative to its threshold wins: the
    candidate joins the model (the space is augmented by its columns) and the round is done
    again. Under the null each family's first rejection is Holm's (family-wise error <=
    level); later rounds test what is left given what was found, so one unmodelled error is
    reported once, by the candidate that explains it best, not again by its aliases (nearby
    harmonics on few angles, a drift that looks like a harmonic of the joint that moved).
    Returns ({family: tests}, augmented space)."""
    cands = [c for cs in families.values() for c in cs]
    projected = [space.project_whitened(c.Xw) for c in cands]
    norms = [np.linalg.norm(c.Xw, axis=0) for c in cands]
    last: dict[int, HypothesisTest] = {}
    left = set(range(len(cands)))
    while left:
        best: dict[str, tuple] = {}
        results = f_tests_projected(space, [cands[i].Xw for i in sorted(left)],
                                    [projected[i] for i in sorted(left)],
                                    [norms[i] for i in sorted(left)])
        for i, res in zip(sorted(left), results, strict=True):
            if res is None:
                left.discard(i)
                continue
            last[i] = _hypothesis(cands[i], space, res, False)
            f = cands[i].family
            if f not in best or res[2] < best[f][1][2]:
                best[f] = (i, res)
        count = {f: sum(cands[i].family == f for i in left) for f in best}
        ratio = {f: res[2] * count[f] / level for f, (_, res) in best.items()}
        winner = min(ratio, key=ratio.get, default=None)
        if winner is None or ratio[winner] > 1.0:
            break
        i, res = best[winner]
        last[i] = _hypothesis(cands[i], space, res, True, projected[i])
        left.discard(i)
        space, Q = space.augmented(projected[i])
        projected = [X - Q @ (Q.T @ X) for X in projected]
    tests = {f: [last[i] for i in sorted(last) if cands[i].family == f] for f in families}
    return tests, space


def _hypothesis(c: Candidate, space: ResidualSpace, res, significant: bool,
                Xt: np.ndarray | None = None) -> HypothesisTest:
    """The test of ``c`` from its F-test result ``res``; with its projected columns ``Xt``
    (m', k) an amplitude candidate also gets the amplitude's standard deviation."""
    F, q, pv, coef = res
    detail = dict(c.detail)
    if c.amplitude:
        detail["amplitude_arcsec"] = float(np.hypot(*coef[:2])) / ARCSEC
        sd = _amplitude_sd(space, Xt, F, q, coef) if Xt is not None else float("nan")
        if np.isfinite(sd):
            detail["amplitude_sd_arcsec"] = sd / ARCSEC
    return HypothesisTest(c.family, c.subject, F, (q, space.dof - q), pv, detail, significant)


def _amplitude_sd(space: ResidualSpace, Xt: np.ndarray, F: float, q: int,
                  coef: np.ndarray) -> float:
    """Standard deviation [rad] of hypot(coef[0], coef[1]) by the delta method: the
    coefficients' covariance is s^2 (Xt' Xt)^+, s^2 the residuals' variance after the
    candidate joins the model (rss / (dof - q + q F), from the F statistic)."""
    a = np.hypot(*coef[:2])
    if not a > 0:
        return float("nan")
    cov = space.rss / (space.dof - q + q * F) * np.linalg.pinv(Xt.T @ Xt)
    g = np.zeros(len(coef))
    g[:2] = coef[:2] / a
    return float(np.sqrt(max(g @ cov @ g, 0.0)))


def chi2_test(space: ResidualSpace) -> list[HypothesisTest]:
    if not space.noise_known or space.dof <= 0:
        return []
    p = float(special.chdtrc(space.dof, space.rss))
    return [HypothesisTest("chi2", "residuals", space.rss, (space.dof,), p,
                           {"rms_ratio": float(np.sqrt(space.rss / space.dof))})]


def harmonic_candidates(space: ResidualSpace, harmonics: int = HARMONICS) -> list[Candidate]:
    """One candidate per revolute joint and harmonic k the model lacks (module docstring)."""
    p = space.problem
    q = p.data.joints
    out = []
    names = joint_names(p)
    ks = np.arange(p.model.harmonics + 1, harmonics + 1)
    for j, kind in enumerate(joint_kinds(p)):
        if kind != "revolute" or not len(ks):
            continue
        g = space.joint_jacobian[:, :, j]
        arg = ks[None, :] * q[:, j:j + 1]  # (N, K)
        f = np.stack([np.cos(arg), np.sin(arg)], axis=2).reshape(len(q), -1)  # cos, sin per k
        Xw = space.whiten(space.touch_columns(g[:, :, None] * f[:, None, :]))
        out += [Candidate("harmonics", f"{names[j]} harmonic {k}", Xw[:, 2 * n:2 * n + 2],
                          {"joint": names[j], "harmonic": int(k)}, amplitude=True)
                for n, k in enumerate(ks)]
    return out


def column_candidates(space: ResidualSpace) -> list[Candidate]:
    """Per prismatic joint: reading error (orders 1..3) and rigid motion (orders 1..2) of the
    normalised travel."""
    p = space.problem
    out = []
    names = joint_names(p)
    for j, kind in enumerate(joint_kinds(p)):
        if kind != "prismatic":
            continue
        x = _normalised(p.data.joints[:, j])
        V = np.concatenate([_modulated(space.joint_jacobian[:, :, j:j + 1],
                                       _legendre(x, (1, 2, 3))),
                            _modulated(_rigid(space.tips), _legendre(x, (1, 2)))], axis=2)
        out.append(Candidate("column", names[j], space.whiten(space.touch_columns(V)),
                             {"joint": names[j]}))
    return out


def session_clock(data) -> np.ndarray:
    """(N,) each touch's place in the session, normalised to [-1, 1]: its elapsed time when
    the data carry time stamps (``data.time_s``: pauses between placements count), else its
    row (the touch order)."""
    t = data.time_s
    return _normalised(np.arange(len(data), dtype=float) if t is None else np.asarray(t, float))


def drift_candidates(space: ResidualSpace) -> list[Candidate]:
    """Changes linear in the session's time (:func:`session_clock`), one candidate each: the
    arm's lengths growing together (every length parameter times itself, and the travel
    scale: a uniform thermal growth; on an arm with a column, :func:`column_growth` too),
    each link's length on its own, each joint's zero creeping, and the whole arm moving
    against the artifacts."""
    p = space.problem
    t = session_clock(p.data)[:, None]
    _, Jp = p._jacobian_params(space.params)
    base = p.model.base
    links = sorted({par.joint for par in base.parameters if par.kind == "length"})
    scale = np.stack([sum(space.params[i] * Jp[:, :, i] for i, par in enumerate(base.parameters)
                          if par.kind == "length" and par.joint == j) for j in links], axis=2)
    prism = [j for j, k in enumerate(joint_kinds(p)) if k == "prismatic"]
    travel = space.joint_jacobian[:, :, prism] * p.data.joints[:, None, prism]
    growth = np.concatenate([scale, travel], axis=2)
    together = growth.sum(axis=2, keepdims=True)
    if prism and prism[0] == 0 and links and links[0] == 0:
        together = np.concatenate([together, column_growth(scale, travel)], axis=2)
    parts = (("growth", "lengths growing together", together),
             ("link growth", "each link's length", growth),
             ("zero creep", "each joint's zero", space.joint_jacobian),
             ("arm drift", "the arm against the artifacts", _rigid(space.tips)))
    return [Candidate("drift", subject, space.whiten(space.touch_columns(_modulated(V, t))),
                      {"what": what}) for subject, what, V in parts]


def column_growth(scale: np.ndarray, travel: np.ndarray) -> np.ndarray:
    """(N, 3, 1) the growth of an arm's column (a prismatic first joint; link 0): its
    lengths (``scale[:, :, 0]``, the first link's length parameters times themselves) and
    its travel scale (``travel[:, :, 0]``). A column is usually steel or granite and the
    tubes aluminium or carbon fibre (the simulator's ``thermal.column_ppm_per_k`` against
    the tubes' material), so the two grow at different rates: with the uniform growth this
    spans both. On an arm without a column the first link's growth is the base's offset
    growing, a translation of the whole arm, which the uniform growth and ``arm drift``
    already carry."""
    return (scale[:, :, 0] + travel[:, :, 0])[:, :, None]


def mount_candidates(space: ResidualSpace) -> list[Candidate]:
    """The arm tilting under its own weight's moment about its base (a compliant mount or
    column): the tilt is proportional to the moment, a sum of the moments of weights at the
    moving joints' origins and the probe (unknown masses), about a pivot on the base's axis
    (unknown height); gravity along the model's loads, else -z of the base."""
    p = space.problem
    base = p.model.base
    from ..terms.compliance import joint_ops

    kinds = joint_kinds(p)
    ops = [k for j, k in enumerate(joint_ops(base.chain)) if kinds[j] == "revolute"]
    _, origins, tips = base.chain.poses_after(space.params[: base.n_params], p.data.joints, ops)
    loads = p.model.loads
    g = np.array([0.0, 0.0, -1.0]) if loads is None else np.asarray(loads.gravity, float)
    g = g / max(np.linalg.norm(g), 1e-300)
    # per weight at X, the tilt per unit weight (N, 3), up to the stiffness: cross(X, g)
    V = np.concatenate([_tilt(np.cross(X, g), tips) for X in [*origins, tips]], axis=2)
    out = [Candidate("mount", "weight moment", space.whiten(space.touch_columns(V)))]
    known = known_weight_moment(base.chain, space.params[: base.n_params], p.data.joints, loads)
    if known is not None:
        out.append(Candidate("mount", "weight moment, known masses",
                             space.whiten(space.touch_columns(tilt_columns(known, tips)))))
        out.append(Candidate("mount", "weight moment, known masses, isotropic mount",
                             space.whiten(space.touch_columns(isotropic_tilt_columns(known,
                                                                                     tips)))))
    return out


def probe_candidates(space: ResidualSpace) -> list[Candidate]:
    """The stylus bending and the ball's form (module docstring), from the sphere touches;
    none without sphere touches."""
    from ..terms.compliance import joint_ops, stylus_directions

    p = space.problem
    if not len(p.sphere_rows):
        return []
    base = p.model.base
    params = space.params[: base.n_params]
    n = np.zeros((len(p.data), 3))
    n[p.sphere_rows] = space.normals
    s = stylus_directions(base, params, p.data.joints)  # (N, 3) up the stylus
    across = n - s * np.einsum("ni,ni->n", s, n)[:, None]  # the force's part across it
    R, _, _ = base.chain.poses_after(params, p.data.joints, joint_ops(base.chain)[-1:])
    d = np.einsum("nji,nj->ni", R[0], -n)  # contact direction on the ball, last joint's frame
    form = n[:, :, None] * (real_harmonics(d, BALL_FORM_DEGREES) * 1e-6)[:, None, :]  # (N, 3, 21)
    return [Candidate("probe", "stylus bending", space.whiten(space.touch_columns(
                across[:, :, None]))),
            Candidate("probe", "ball form", visible_directions(
                space, space.whiten(space.touch_columns(form)), BALL_FORM_VISIBLE))]


def visible_directions(space: ResidualSpace, Xw: np.ndarray, fraction: float) -> np.ndarray:
    """(m', k') combinations of the whitened columns ``Xw`` (m', k) along the right singular
    vectors of their projection whose squared singular value is at least ``fraction`` times
    the largest one's (all of them when the projection is zero)."""
    _, S, Vt = np.linalg.svd(space.project_whitened(Xw), full_matrices=False)
    if not S[0] > 0:
        return Xw
    return Xw @ Vt[S**2 >= fraction * S[0] ** 2].T


def known_weight_moment(chain, params: np.ndarray, joints: np.ndarray, loads):
    """(N, 3) [N m] the moment of the model's known link weights (``loads``: a mass and a
    centre of mass at q = 0 per joint's link, gravity) about the base origin at each touch's
    joints, or None without a mass model. The probe's trigger force is left out (about 1 N
    against tens of newtons of weight)."""
    from ..terms.compliance import joint_ops

    ops = joint_ops(chain)
    if loads is None or len(loads.mass) != len(ops) or not np.any(loads.mass > 0):
        return None
    R0, o0, _ = chain.poses_after(params, np.zeros((1, chain.n_joints)), ops)
    R, o, _ = chain.poses_after(params, joints, ops)  # (links, N, 3, 3), (links, N, 3)
    local = np.einsum("lji,lj->li", R0[:, 0], loads.com - o0[:, 0])  # (links, 3) link frames
    X = o + np.einsum("lnij,lj->lni", R, local)  # (links, N, 3) centres of mass
    return np.einsum("l,lni->ni", loads.mass, np.cross(X, loads.gravity))


def _tilt(omega: np.ndarray, tips: np.ndarray) -> np.ndarray:
    """(N, 3, 2) probe displacements of a small tilt ``omega`` (N, 3) [rad] of the arm about a
    pivot on the base's z axis: about the base origin, and the pivot height's part (the tilt
    times the axis)."""
    return np.stack([np.cross(omega, tips), np.cross(omega, np.array([0.0, 0.0, 1.0]))], axis=2)


def tilt_columns(moment: np.ndarray, tips: np.ndarray) -> np.ndarray:
    """(N, 3, 4) probe displacements of a mount tilting about the base's x and y axes in
    proportion to the moment's x and y parts (N, 3) (two unknown compliances), about a pivot
    on the base's z axis (its height unknown: the tilt times the axis)."""
    cols = []
    for a in (0, 1):
        omega = np.zeros_like(moment)
        omega[:, a] = moment[:, a]
        cols.append(_tilt(omega, tips))
    return np.concatenate(cols, axis=2)


def isotropic_tilt_columns(moment: np.ndarray, tips: np.ndarray) -> np.ndarray:
    """(N, 3, 2) probe displacements of a mount whose tilt stiffness is the same about every
    horizontal axis (a tripod's three symmetric feet, a round base): the tilt is the moment's
    horizontal part times one unknown compliance, about a pivot on the base's z axis (its
    height unknown: the tilt times the axis)."""
    return _tilt(moment * np.array([1.0, 1.0, 0.0]), tips)


def artifact_tests(space: ResidualSpace, deleted=None) -> list[HypothesisTest]:
    """Leave each artifact group out (linearised; ``deleted``: {labels: whitened deleted
    residuals of its rows} from exact refits instead)."""
    out = []
    e, U = space.e, space.U
    for g in space.groups:
        n = len(g.rows) - g.Q.shape[1]
        if n <= 0 or not len(g.rows):
            continue
        ea, Ua = e[g.rows], U[g.rows]
        w, vec = np.linalg.eigh(np.eye(U.shape[1]) - Ua.T @ Ua)
        ok = w > LEVERAGE_ONE
        inv = (vec[:, ok] / w[ok]) @ vec[:, ok].T
        lin = ea + Ua @ (inv @ (Ua.T @ ea))  # deleted residuals (SMW)
        d = lin if deleted is None else deleted.get(g.labels, lin)
        T = float(d @ (d - Ua @ (Ua.T @ d)))  # d' (I - H_aa) d
        q = n - int((~ok).sum())
        if q <= 0 or q >= space.dof:
            continue
        F = (T / q) / (max(space.rss - T, 1e-300) / (space.dof - q))
        pv = float(special.fdtrc(q, space.dof - q, F))
        fit = space.unwhiten(ea, g.rows)
        loo = space.unwhiten(d, g.rows)
        out.append(HypothesisTest("artifacts", "+".join(g.labels), F, (q, space.dof - q), pv,
                                  {"labels": list(g.labels), "rows": len(g.rows),
                                   "fit_rms_um": _rms_um(fit), "loo_rms_um": _rms_um(loo),
                                   "linear_loo_rms_um": _rms_um(space.unwhiten(lin, g.rows))}))
    return out


def _rms_um(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) * 1e6


# ------------------------------------------------------------------------------ entry
def diagnose(problem: Problem, u: np.ndarray, joint_sigma=None, *, level: float = LEVEL,
             harmonics: int = HARMONICS, length_sigma: float | None = None,
             refit=None) -> Diagnostics:
    """Every diagnostic of the fit ``u`` of ``problem`` (module docstring). joint_sigma: (4,)
    the readings' random error (SI) or None; length_sigma [m]: of the calibrated lengths
    (None: the problem's; 0: exact); ``refit(problem, u0) -> u``: leave each artifact out by
    refitting with it (:mod:`calib.analysis.loao`) instead of the linearised form.

    ``level``: the family-wise level of all the diagnostics together; each of the F families
    that has a test runs at ``level / F``. chi2 is tested on the model as fitted; harmonics,
    column, drift, mount and probe together by forward selection (:func:`select`); the artifacts
    given what those found (their columns join the model), so one unmodelled error is
    reported once, by the family that names it best."""
    from .loao import exact_deleted

    space = ResidualSpace(problem, u, joint_sigma, length_sigma)
    dof = space.dof
    chi2 = chi2_test(space)
    candidates = {"harmonics": harmonic_candidates(space, harmonics),
                  "column": column_candidates(space),
                  "drift": drift_candidates(space),
                  "mount": mount_candidates(space),
                  "probe": probe_candidates(space)}
    n_families = (bool(chi2) + sum(bool(c) for c in candidates.values())
                  + bool(space.groups))
    each = level / max(n_families, 1)  # Bonferroni over the families
    tests = {"chi2": holm(chi2, each)}
    found, space = select(space, candidates, each)
    tests.update(found)
    deleted = None if refit is None else exact_deleted(space, refit)
    tests["artifacts"] = holm(artifact_tests(space, deleted), each)
    rms = tests["chi2"][0].detail["rms_ratio"] if tests["chi2"] else None
    noise = "stated" if space.noise_known else "not stated: the fit's weights, F-tests only"
    mode = "linear" if refit is None else "exact"
    return Diagnostics(warnings(problem, tests), tests, level, dof, noise, rms, mode,
                       family_level=each)


# --------------------------------------------------------------------------- warnings
def _p(p: float) -> str:
    return f"{p:.1g}"


def _amplitude(detail: dict) -> str:
    """'4.1 +- 0.9"': a harmonic's fitted amplitude and its standard deviation [arcsec]."""
    sd = detail.get("amplitude_sd_arcsec")
    sd = "" if sd is None else f" ± {sd:.1g}"
    return f"{detail['amplitude_arcsec']:.2g}{sd}\""


def _f_clause(t: HypothesisTest) -> str:
    """'F = ... on q and dof - q dof, p = ...' of an F-test."""
    return f"F = {t.statistic:.3g} on {t.dof[0]} and {t.dof[1]} dof, p = {_p(t.p)}"


def _spec_with_harmonics(problem: Problem, k: int) -> str:
    m = problem.model
    terms = [t for t in m.terms if not t.startswith("encoder")] + [f"encoder{k}"]
    return f"{m.base.name}:{','.join(sorted(terms))}"


#: what to try for each drift found
DRIFT_ADVICE = {
    "growth": "thermal growth? let the arm reach a steady temperature or compensate it, and "
              "re-probe a reference artifact at the start and the end",
    "link growth": "thermal growth of a link? let the arm reach a steady temperature, and "
                   "re-probe a reference artifact at the start and the end",
    "zero creep": "an encoder or its mounting creeps: let the arm settle, re-probe a "
                  "reference artifact at the start and the end",
    "arm drift": "the arm or the artifacts moved: check the mount and the fixtures",
}


def _drift_warnings(problem: Problem, tests: list[HypothesisTest]) -> list[str]:
    clock = "touch order" if problem.data.time_s is None else "time stamps"
    return [f"residuals drift with the {clock}: {t.detail['what']} ({_f_clause(t)}): the arm "
            f"changed during the session; {DRIFT_ADVICE.get(t.subject, '')}"
            for t in tests if t.significant]


#: what each probe finding means and what to try
PROBE_ADVICE = {
    "stylus bending": ("residuals follow the probe force's part across the stylus", "the "
                       "stylus bends under the trigger force, or the joints have play (it also "
                       "follows the approach direction; then chi2 and the mount or artifacts "
                       "usually fire too): use a shorter or stiffer stylus or a model with the "
                       "probe's compliance, and check the joints for play"),
    "ball form": ("residuals follow the contact direction on the probe ball", "the ball is "
                  "out of round (worn, damaged or dirty): clean it, qualify the probe on a "
                  "reference sphere or replace the ball"),
}


def _probe_warnings(tests: list[HypothesisTest]) -> list[str]:
    return [f"{PROBE_ADVICE[t.subject][0]} ({_f_clause(t)}): {PROBE_ADVICE[t.subject][1]}"
            for t in tests if t.significant]


def warnings(problem: Problem, tests: dict) -> list[str]:
    """One line per fired diagnostic (per joint for the harmonics): effect and what to try."""
    out = []
    for t in tests.get("chi2", []):
        if t.significant:
            out.append(f"residuals are {t.detail['rms_ratio']:.2g}x what the reading noise "
                       f"explains (chi2 = {t.statistic:.4g} on {t.dof[0]} dof, p = {_p(t.p)}): "
                       "the model misses a systematic error (see the other warnings) or the "
                       "noise is understated")
    by_joint: dict[str, list[HypothesisTest]] = {}
    for t in tests.get("harmonics", []):
        if t.significant:
            by_joint.setdefault(t.detail["joint"], []).append(t)
    for joint, ts in by_joint.items():
        ts = sorted(ts, key=lambda t: t.p)
        top, ks = ts[0], sorted(t.detail["harmonic"] for t in ts)
        need = max(ks)
        also = f"; also {', '.join(str(k) for k in ks if k != top.detail['harmonic'])}" \
            if len(ks) > 1 else ""
        most = MAX_HARMONIC if getattr(problem.model, "arm", None) is None else \
            MAX_HARMONIC_GENERAL
        what = f"try {_spec_with_harmonics(problem, min(need, most))}"
        if need > most:
            what += f" and an error map of this encoder (the encoder terms stop at {most})"
        out.append(f"residuals show harmonic {top.detail['harmonic']} of {joint} "
                   f"({_amplitude(top.detail)}, p = {_p(top.p)}{also}): "
                   f"the model lacks it; {what}")
    for t in tests.get("column", []):
        if t.significant:
            base = problem.model.base.name
            what = ("try rpy+ (column tilt and scale)" if base in ("rpy", "dh", "mdh") else
                    "the column's straightness or its carriage's rotation varies along the "
                    "travel (no model term): map the column")
            out.append(f"residuals vary with the travel of {t.detail['joint']} "
                       f"({_f_clause(t)}): the model lacks a column error; {what}")
    out += _drift_warnings(problem, tests.get("drift", []))
    for t in tests.get("mount", []):
        if t.significant:
            loaded = problem.model.compliance or "elastic" in problem.model.terms
            term = "compliance" if getattr(problem.model, "arm", None) is None else "elastic"
            what = ("stiffen the mount (a base plate or magnetic base on a granite plate)"
                    if loaded else f"stiffen the mount, or the arm bends under its weight "
                                   f"(try a model with :{term})")
            out.append(f"residuals follow the moment of the arm's weight about its base "
                       f"({_f_clause(t)}): the mount or column tilts under the arm; {what}")
    out += _probe_warnings(tests.get("probe", []))
    for t in tests.get("artifacts", []):
        if t.significant:
            d = t.detail
            out.append(f"artifact {t.subject} does not fit the others (leave-one-out RMS "
                       f"{d['loo_rms_um']:.3g} um against {d['fit_rms_um']:.3g} um in the fit, "
                       f"p = {_p(t.p)}): check its radius, length and fixing, or an error "
                       "that depends on where or how the arm probes (mount, loads, probe)")
    return out
