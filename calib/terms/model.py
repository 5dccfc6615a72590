"""Non-geometric error terms on top of any geometric model: the model spec ``BASE:TERM,...``.

Terms (canonical names; a spec lists them sorted, comma-separated, after a colon):

``encoderK`` (K = 1..``MAX_HARMONIC``; ``encoder`` means ``encoder2``)
    Per revolute joint i, the reading error ``dtheta = reading - true angle =
    sum_k=1..K (a_k cos k theta + b_k sin k theta)`` with theta the reading (1st harmonic: the
    eccentricity of a single read head; 2nd: ovality; higher: graduation). The joint op's value
    becomes ``reading - dtheta``: per-row basis terms ``-a_k cos(k theta_row)``. If the base
    model has no column scale (rpy, dh, mdh), the term adds the linear scale's error
    ``encoder.d0.scale`` (travel = (1 + scale) * reading); rpy+ and poe have ``scale_0``.
    Parameters ``encoder.theta{i}.a{k}``, ``encoder.theta{i}.b{k}`` [arcsec in files].

``compliance``
    Link bending (two directions) and torsion under gravity and the probe force, see
    :mod:`calib.terms.compliance`. Parameters ``compliance.link{j}.bend_a``, ``.bend_b``,
    ``.torsion`` [urad/(N m) in files]. Needs the loads (:class:`calib.terms.loads.Loads`).

Plain specs (``rpy``) are the geometric models of :mod:`calib.kinematics.models`, unchanged. A model
with terms evaluates through the numpy chain (the compiled kernel serves geometric models).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from functools import cache

import numpy as np

from ..errors import ArmcalError
from ..kinematics.chain import ROT, TRANS, Chain, Op
from ..kinematics.models import MODELS, N_JOINTS, KinematicModel, ParameterTable
from ..kinematics.parameters import Parameter
from .compliance import COLUMNS_PER_LINK, LINKS, PARAMS, compliance_basis
from .loads import Loads

#: the highest harmonic order a spec may name (the scenario schema's highest graduation
#: harmonic, so every simulated encoder has a model); what one data set can carry is checked
#: against its readings (:func:`harmonics_supported`)
MAX_HARMONIC = 64
TERM_NAMES = ("compliance", "encoder", f"encoderK (K = 1..{MAX_HARMONIC})")
_ENCODER = re.compile(r"^encoder([1-9][0-9]*)?$")


def valid_terms_text() -> str:
    return f"compliance, encoder (= encoder2), encoder1 .. encoder{MAX_HARMONIC}"


def harmonics_supported(joints: np.ndarray) -> int:
    """The highest harmonic order K whose terms these readings (N, 4) can carry: for each
    revolute joint the 2K + 1 functions 1, cos k theta, sin k theta (k <= K) are linearly
    independent on n distinct angles exactly when n >= 2K + 1 (a trigonometric polynomial
    of degree K has at most 2K roots in a period), so K = (fewest distinct readings - 1) // 2."""
    q = np.asarray(joints, dtype=float)
    distinct = min(len(np.unique(np.mod(q[:, i], 2 * np.pi))) for i in range(1, N_JOINTS))
    return max((distinct - 1) // 2, 0)


def canonical_spec(spec: str) -> tuple[str, tuple[str, ...], int, bool]:
    """(canonical spec, canonical terms, harmonics K, compliance) of ``spec``.

    ArmcalError for an unknown base or term, listing the valid ones.
    """
    if not isinstance(spec, str):
        raise ArmcalError(f"model spec must be a string, got {spec!r}")
    base, sep, rest = spec.strip().partition(":")
    base = base.strip()
    if base not in MODELS:
        raise ArmcalError(f"unknown model {base!r} in spec {spec!r}; expected one of: "
                          f"{', '.join(MODELS)} (optionally followed by :TERM,... with terms "
                          f"{valid_terms_text()})")
    if not sep:
        return base, (), 0, False
    raw = [t.strip() for t in rest.split(",")]
    harmonics, compliance = 0, False
    for t in raw:
        m = _ENCODER.match(t)
        if t == "compliance" and not compliance:
            compliance = True
        elif m and not harmonics and int(m.group(1) or 2) <= MAX_HARMONIC:
            harmonics = int(m.group(1) or 2)
        elif m and not harmonics:
            raise ArmcalError(f"model spec {spec!r}: term {t!r}: at most {MAX_HARMONIC} "
                              f"harmonics; valid terms: {valid_terms_text()}")
        else:
            what = "repeated" if (t == "compliance" or m) else "unknown"
            raise ArmcalError(f"model spec {spec!r}: {what} term {t!r}; valid terms: "
                              f"{valid_terms_text()} (each at most once)")
    terms = tuple(sorted((["compliance"] if compliance else [])
                         + ([f"encoder{harmonics}"] if harmonics else [])))
    return f"{base}:{','.join(terms)}", terms, harmonics, compliance


# ------------------------------------------------------------------------------ assembly
def _encoder_parameters(base: KinematicModel, K: int) -> list[Parameter]:
    out = []
    d0_op = next(o for o in base.chain.ops if o.joint == 0)
    if d0_op.scale < 0:
        out.append(Parameter("encoder.d0.scale", -1, "scale_ppm", "ratio", ("encoder", "d0")))
    for i in range(1, N_JOINTS):
        for k in range(1, K + 1):
            for c in "ab":
                out.append(Parameter(f"encoder.theta{i}.{c}{k}", -1, f"{c}{k}_arcsec",
                                     "fine_angle", ("encoder", f"theta{i}")))
    return out


def _compliance_parameters() -> list[Parameter]:
    return [Parameter(f"compliance.link{j}.{p}", -1, f"{p}_urad_per_n_m", "compliance",
                      ("compliance", f"link{j}")) for j in LINKS for p in PARAMS]


def _assemble(base: KinematicModel, K: int, compliance: bool):
    """(parameters, chain, n_encoder_columns) of the base model with the terms."""
    params = list(base.parameters)
    idx0 = len(params)
    comp = _compliance_parameters() if compliance else []
    enc = _encoder_parameters(base, K) if K else []
    params += comp + enc
    index = {p.name: i for i, p in enumerate(params)}
    n_enc_cols = 2 * K * (N_JOINTS - 1)
    ops: list[Op] = []
    for op in base.chain.ops:
        if K and op.joint == 0 and op.scale < 0:
            op = replace(op, scale=index["encoder.d0.scale"])
        if K and op.joint >= 1:
            i = op.joint
            col = 2 * K * (i - 1)
            bterms = []
            for k in range(1, K + 1):
                bterms.append((index[f"encoder.theta{i}.a{k}"], col + 2 * (k - 1), -1.0))
                bterms.append((index[f"encoder.theta{i}.b{k}"], col + 2 * (k - 1) + 1, -1.0))
            op = replace(op, basis=tuple(bterms))
        ops.append(op)
        if compliance and op.joint >= 1:
            j = op.joint
            pidx = [index[f"compliance.link{j}.{p}"] for p in PARAMS]
            c0 = n_enc_cols + COLUMNS_PER_LINK * (j - 1)
            for a, (kind, axis) in enumerate([(TRANS, 0), (TRANS, 1), (TRANS, 2),
                                              (ROT, 0), (ROT, 1), (ROT, 2)]):
                ops.append(Op(kind, axis, basis=tuple((pi, c0 + 3 * a + p, 1.0)
                                                      for p, pi in enumerate(pidx))))
    n_cols = n_enc_cols + (COLUMNS_PER_LINK * len(LINKS) if compliance else 0)
    assert len(params) - idx0 == len(comp) + len(enc)
    return tuple(params), Chain(tuple(ops), len(params), N_JOINTS, n_cols), n_enc_cols


def encoder_basis(joints: np.ndarray, K: int, derivative: bool = False):
    """Harmonic basis (N, 6K): per joint i = 1..3 and k = 1..K, cos(k q_i), sin(k q_i); and
    its derivative w.r.t. the joints (N, 6K, 4)."""
    q = np.asarray(joints, dtype=float)
    n = len(q)
    B = np.empty((n, 2 * K * (N_JOINTS - 1)))
    dB = np.zeros((*B.shape, N_JOINTS)) if derivative else None
    for i in range(1, N_JOINTS):
        for k in range(1, K + 1):
            c = 2 * K * (i - 1) + 2 * (k - 1)
            B[:, c], B[:, c + 1] = np.cos(k * q[:, i]), np.sin(k * q[:, i])
            if derivative:
                dB[:, c, i], dB[:, c + 1, i] = -k * B[:, c + 1], k * B[:, c]
    return B, dB


# ----------------------------------------------------------------------------- the model
@dataclass(frozen=True)
class TermModel(ParameterTable):
    """A geometric model plus error terms (see the module docstring).

    Parameters: the base model's (same order and names) followed by the terms'.
    ``loads`` (mass model, gravity, probe force) is needed when ``compliance`` is a term.
    Every evaluation takes ``forces`` (N, 3) [N] on the probe, base frame (None: gravity only)
    and evaluates the loads' lever arms at ``reference`` (the geometric parameters, default:
    those of ``params``); or a precomputed ``basis`` = (B, dB) from :meth:`basis`.
    """

    name: str
    base: KinematicModel
    terms: tuple[str, ...]
    harmonics: int
    compliance: bool
    parameters: tuple[Parameter, ...]
    chain: Chain
    n_encoder_columns: int
    loads: Loads | None = None

    @property
    def description(self) -> str:
        return f"{self.base.description}; terms: {', '.join(self.terms)}"

    @property
    def n_base(self) -> int:
        return self.base.n_params

    def with_loads(self, loads: Loads | None) -> TermModel:
        return replace(self, loads=loads)

    def basis(self, joints, forces=None, reference=None, derivative: bool = False):
        """(B (N, n_basis), dB (N, n_basis, 4) or None): the per-row values of the terms.

        reference (n_base,): geometric parameters for the loads' lever arms (compliance).
        """
        joints = np.asarray(joints, dtype=float)
        parts, dparts = [], []
        if self.harmonics:
            B, dB = encoder_basis(joints, self.harmonics, derivative)
            parts.append(B)
            dparts.append(dB)
        if self.compliance:
            if self.loads is None:
                raise ArmcalError(f"model {self.name}: the compliance term needs the loads "
                                  "(mass model, gravity, probe force): give a nominal with "
                                  "a 'loads' object")
            if reference is None:
                raise ValueError("compliance basis needs the reference geometry")
            ref = np.asarray(reference, dtype=float)[: self.n_base]
            B, dB = compliance_basis(self.base.chain, ref, self.loads, joints, forces,
                                     derivative)
            parts.append(B)
            dparts.append(dB)
        B = np.concatenate(parts, axis=1)
        return B, (np.concatenate(dparts, axis=1) if derivative else None)

    def _each(self, fn, params, joints, forces, basis, derivative=False):
        """Apply ``fn(params, basis)`` per parameter set when the basis depends on them."""
        if basis is not None or not self.compliance or params.ndim == 1:
            if basis is None:
                ref = params if self.compliance else None
                basis = self.basis(joints, forces, ref, derivative)
            return fn(params, basis)
        flat = params.reshape(-1, self.n_params)
        outs = [fn(x, self.basis(joints, forces, x, derivative)) for x in flat]
        return tuple(np.stack(o).reshape(*params.shape[:-1], *o[0].shape)
                     for o in zip(*outs, strict=True))

    def tips(self, params, joints, forces=None, basis=None) -> np.ndarray:
        """Probe centres (..., N, 3) [m]; params (..., P) SI; joints (N, 4)."""
        params, joints = self._check(params, joints)
        return self._each(lambda x, b: (self.chain.tips(x, joints, b[0]),), params, joints,
                          forces, basis)[0]

    def tips_reference(self, params, joints, forces=None, basis=None) -> np.ndarray:
        return self.tips(params, joints, forces, basis)

    def jacobian_params(self, params, joints, forces=None, basis=None):
        """(tips (..., N, 3), dP/dp (..., N, 3, P)); the loads' lever arms held at the
        reference (their change with the geometry, ~deflection / link length, is left out)."""
        params, joints = self._check(params, joints)
        return self._each(lambda x, b: self.chain.jacobian_params(x, joints, b[0]), params,
                          joints, forces, basis)

    def jacobian_joints(self, params, joints, forces=None, basis=None):
        """(tips (..., N, 3), dP/dq (..., N, 3, 4)), the basis' dependence on q included."""
        params, joints = self._check(params, joints)
        return self._each(lambda x, b: self.chain.jacobian_joints(x, joints, b[0], b[1]),
                          params, joints, forces, basis, derivative=True)

    def nominal(self, base_params: np.ndarray) -> np.ndarray:
        """Full parameter vector: the base model's ``base_params`` and zero terms."""
        x = np.zeros(self.n_params)
        x[: self.n_base] = base_params
        return x


@cache
def _term_model(canonical: str) -> TermModel:
    spec, terms, K, comp = canonical_spec(canonical)
    base = MODELS[spec.partition(":")[0]]
    params, chain, n_enc = _assemble(base, K, comp)
    return TermModel(spec, base, terms, K, comp, params, chain, n_enc)


def model_from_spec(spec: str):
    """The model of ``spec``: a :class:`KinematicModel` for a plain base name, a
    :class:`TermModel` (without loads) otherwise."""
    canonical, terms, _, _ = canonical_spec(spec)
    if not terms:
        return MODELS[canonical]
    return _term_model(canonical)
