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

``elastic`` (arms read from a file, ``--arm``)
    Joint elasticity: each revolute joint turns by a gain times the gravity torque on it,
    see :mod:`calib.terms.elastic`. Parameters ``elastic.<joint>.gain`` [urad/(N m)] when
    every link has a mass, else the lumped ``elastic.<joint>.<link>.hx|hy|hz`` [urad].

``elastic3`` (arms with every link's mass)
    Three-axis joint compliance: ``elastic``'s torsion gain plus two small rotations about
    the joint frame's axes perpendicular to the joint axis, each a gain times the gravity
    moment along that axis (:mod:`calib.terms.elastic`). Parameters ``elastic.<joint>.gain``,
    ``elastic.<joint>.bend_a``, ``elastic.<joint>.bend_b`` [urad/(N m)]. Not with ``elastic``.

On a general arm (:mod:`calib.kinematics.general`) the encoder term covers every revolute
joint (``encoder.<joint>.a1`` ...) and adds ``encoder.<joint>.scale`` to every prismatic
joint without a scale; compliance bends every link (``compliance.<joint>.bend_a`` ...) and
needs every link's mass (:func:`calib.terms.loads.loads_of_arm`).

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
from ..kinematics.general import GENERAL_MODELS, general_model
from ..kinematics.models import MODELS, KinematicModel, ParameterTable
from ..kinematics.parameters import Parameter
from .compliance import COLUMNS_PER_LINK, LINKS, PARAMS, compliance_basis
from .elastic import bending_axes, elastic_basis, elastic_columns
from .loads import Loads

#: the highest harmonic order a spec of the built-in arm may name (the scenario schema's
#: highest graduation harmonic, so every simulated encoder has a model); what one data set
#: can carry is checked against its readings (:func:`harmonics_supported`)
MAX_HARMONIC = 64
TERM_NAMES = ("compliance", "elastic", "encoder", f"encoderK (K = 1..{MAX_HARMONIC})")
_ENCODER = re.compile(r"^encoder([1-9][0-9]*)?$")
#: a general arm's encoder term: any order K >= 1 (the rank rule and the priors decide what
#: the data carry; MAX_HARMONIC_GENERAL only bounds the size of the model)
_ENCODER_GENERAL = _ENCODER
MAX_HARMONIC_GENERAL = 256


def valid_terms_text(general: bool = False) -> str:
    if general:
        return (f"compliance, elastic, elastic3, encoder (= encoder2), encoderK (K = 1 .. "
                f"{MAX_HARMONIC_GENERAL})")
    return f"compliance, encoder (= encoder2), encoder1 .. encoder{MAX_HARMONIC}"


def harmonics_supported(joints: np.ndarray, revolute=None) -> int:
    """The highest harmonic order K whose terms these readings (N, J) can carry: for each
    revolute joint (``revolute``: their columns; default every column but the first, the
    built-in arm's) the 2K + 1 functions 1, cos k theta, sin k theta (k <= K) are linearly
    independent on n distinct angles exactly when n >= 2K + 1 (a trigonometric polynomial
    of degree K has at most 2K roots in a period), so K = (fewest distinct readings - 1) // 2."""
    q = np.asarray(joints, dtype=float)
    cols = range(1, q.shape[1]) if revolute is None else revolute
    distinct = min((len(np.unique(np.mod(q[:, i], 2 * np.pi))) for i in cols), default=0)
    return max((distinct - 1) // 2, 0)


def canonical_spec(spec: str, general: bool = False):
    """(canonical spec, canonical terms, harmonics K, compliance) of ``spec``; ``general``:
    a spec for an arm read from a file (bases rpy, dh, mdh, poe; terms elastic, encoderK).

    ArmcalError for an unknown base or term, listing the valid ones.
    """
    if not isinstance(spec, str):
        raise ArmcalError(f"model spec must be a string, got {spec!r}")
    base, sep, rest = spec.strip().partition(":")
    base = base.strip()
    bases = GENERAL_MODELS if general else tuple(MODELS)
    if base not in bases:
        raise ArmcalError(f"unknown model {base!r} in spec {spec!r}; expected one of: "
                          f"{', '.join(bases)}{' (for an --arm chain)' if general else ''} "
                          f"(optionally followed by :TERM,... with terms "
                          f"{valid_terms_text(general)})")
    if not sep:
        return base, (), 0, False
    raw = [t.strip() for t in rest.split(",")]
    harmonics, found = 0, set()
    singles = ("elastic", "elastic3", "compliance") if general else ("compliance",)
    for t in raw:
        m = (_ENCODER_GENERAL if general else _ENCODER).match(t)
        most = MAX_HARMONIC_GENERAL if general else MAX_HARMONIC
        if t in singles and t not in found:
            found.add(t)
        elif m and not harmonics and int(m.group(1) or 2) <= most:
            harmonics = int(m.group(1) or 2)
        elif m and not harmonics:
            raise ArmcalError(f"model spec {spec!r}: term {t!r}: at most {most} "
                              f"harmonics; valid terms: {valid_terms_text(general)}")
        else:
            what = "repeated" if (t in singles or m) else "unknown"
            raise ArmcalError(f"model spec {spec!r}: {what} term {t!r}; valid terms: "
                              f"{valid_terms_text(general)} (each at most once)")
    if {"elastic", "elastic3"} <= found:
        raise ArmcalError(f"model spec {spec!r}: give elastic or elastic3, not both (elastic3 "
                          "includes elastic's torsion gains)")
    terms = tuple(sorted(list(found) + ([f"encoder{harmonics}"] if harmonics else [])))
    return f"{base}:{','.join(terms)}", terms, harmonics, "compliance" in found


# ------------------------------------------------------------------------------ assembly
def _encoder_parameters(base: KinematicModel, K: int) -> list[Parameter]:
    """A scale per prismatic joint without one, harmonics a_k, b_k per revolute joint."""
    out = []
    for j, (name, kind) in enumerate(zip(base.joint_names, base.joint_kinds, strict=True)):
        op = next(o for o in base.chain.ops if o.joint == j)
        if kind == "prismatic" and op.scale < 0:
            out.append(Parameter(f"encoder.{name}.scale", -1, "scale_ppm", "ratio",
                                 ("encoder", name)))
        if kind == "revolute":
            for k in range(1, K + 1):
                for c in "ab":
                    out.append(Parameter(f"encoder.{name}.{c}{k}", -1, f"{c}{k}_arcsec",
                                         "fine_angle", ("encoder", name)))
    return out


def _elastic_parameters(base: KinematicModel, three_axis: bool = False) -> list[Parameter]:
    """One per basis column of :func:`calib.terms.elastic.elastic_columns`."""
    names, out = base.joint_names, []
    for col in elastic_columns(base.arm, three_axis):
        j = names[col.joint]
        if col.bend >= 0:
            b = "ab"[col.bend]
            out.append(Parameter(f"elastic.{j}.bend_{b}", -1, f"bend_{b}_urad_per_n_m",
                                 "compliance", ("elastic", j)))
        elif col.link < 0:
            out.append(Parameter(f"elastic.{j}.gain", -1, "gain_urad_per_n_m", "compliance",
                                 ("elastic", j)))
        else:
            a = "xyz"[col.axis]
            out.append(Parameter(f"elastic.{j}.{names[col.link]}.h{a}", -1, f"h{a}_urad",
                                 "deflection", ("elastic", j, names[col.link])))
    return out


def _revolute(base) -> list[int]:
    return [j for j, k in enumerate(base.joint_kinds) if k == "revolute"]


def compliance_links(base) -> tuple[int, ...]:
    """The links that bend: the 1P3R arm's 1..3, every link of a general arm."""
    return LINKS if base.arm is None else tuple(range(base.n_joints))


def _compliance_parameters(base) -> list[Parameter]:
    if base.arm is None:
        return [Parameter(f"compliance.link{j}.{p}", -1, f"{p}_urad_per_n_m", "compliance",
                          ("compliance", f"link{j}")) for j in LINKS for p in PARAMS]
    names = base.joint_names
    return [Parameter(f"compliance.{names[j]}.{p}", -1, f"{p}_urad_per_n_m", "compliance",
                      ("compliance", names[j])) for j in compliance_links(base) for p in PARAMS]


def _bending_ops(base: KinematicModel, j: int, op_index: int, pa: int, pb: int,
                 ca: int, cb: int) -> list[Op]:
    """The ops of elastic3's bending of joint j, inserted just after its motion op
    ``op_index``: rotations about the joint frame's e_a, e_b (parameters pa, pb times basis
    columns ca, cb) through the joint's origin, written in the op's own frame (a constant
    rotation C and offset d from the model's frame to the arm's joint frame at the nominal):
    ``T(d) Rx Ry Rz T(-d)`` with the rotation vector C (e_a pa B_ca + e_b pb B_cb)."""
    q0 = np.zeros((1, base.n_joints))
    R_op, o_op, _ = base.chain.poses_after(base.nominal_params, q0, [op_index])
    R_j, o_j, _ = base.arm.joint_frames(q0)
    C = R_op[0, 0].T @ R_j[j, 0] @ bending_axes(base.arm.joints[j].axis)  # (3, 2)
    d = R_op[0, 0].T @ (o_j[j, 0] - o_op[0, 0])
    shift = [Op(TRANS, a, const=float(d[a])) for a in range(3) if abs(d[a]) > 1e-15]
    turns = [Op(ROT, a, basis=tuple((p, c, float(C[a, i])) for i, (p, c) in
                                    enumerate(((pa, ca), (pb, cb))) if abs(C[a, i]) > 1e-15))
             for a in range(3) if np.any(np.abs(C[a]) > 1e-15)]
    back = [Op(TRANS, a, const=-float(d[a])) for a in range(3) if abs(d[a]) > 1e-15]
    return shift + turns + back


def _assemble(base: KinematicModel, K: int, compliance: bool, elastic: bool = False,
              elastic3: bool = False):
    """(parameters, chain, n_encoder_columns) of the base model with the terms. Basis
    columns: the encoder harmonics, then compliance, then elasticity."""
    if elastic3 and not base.arm.has_masses:
        raise ArmcalError(f"{base.arm.source}: the elastic3 term needs every link's mass "
                          "(<inertial>, mass_kg); this arm file has none for some (use the "
                          "elastic term, whose lumped coefficients need no masses, or an arm "
                          "file with masses, e.g. --arm panda)")
    params = list(base.parameters)
    idx0 = len(params)
    comp = _compliance_parameters(base) if compliance else []
    enc = _encoder_parameters(base, K) if K else []
    ela = _elastic_parameters(base, elastic3) if (elastic or elastic3) else []
    params += comp + enc + ela
    index = {p.name: i for i, p in enumerate(params)}
    revolute = _revolute(base)
    n_enc_cols = 2 * K * len(revolute)
    links = compliance_links(base)
    n_comp_cols = COLUMNS_PER_LINK * len(links) if compliance else 0
    ela_cols, bend_cols = {}, {}
    cols = elastic_columns(base.arm, elastic3) if (elastic or elastic3) else ()
    for c, col in enumerate(cols):
        entry = (idx0 + len(comp) + len(enc) + c, n_enc_cols + n_comp_cols + c, 1.0)
        (bend_cols if col.bend >= 0 else ela_cols).setdefault(col.joint, []).append(entry)
    ops: list[Op] = []
    for k_op, op in enumerate(base.chain.ops):
        j = op.joint
        name = base.joint_names[j] if j >= 0 else ""
        if K and j >= 0 and base.joint_kinds[j] == "prismatic" and op.scale < 0:
            op = replace(op, scale=index[f"encoder.{name}.scale"])
        bterms = []
        if K and j >= 0 and base.joint_kinds[j] == "revolute":
            col = 2 * K * revolute.index(j)
            for k in range(1, K + 1):
                bterms.append((index[f"encoder.{name}.a{k}"], col + 2 * (k - 1), -1.0))
                bterms.append((index[f"encoder.{name}.b{k}"], col + 2 * (k - 1) + 1, -1.0))
        bterms += ela_cols.get(j, []) if j >= 0 else []
        if bterms:
            op = replace(op, basis=tuple(bterms))
        ops.append(op)
        if j >= 0 and j in bend_cols:
            (pa, ca, _), (pb, cb, _) = bend_cols[j]
            ops += _bending_ops(base, j, k_op, pa, pb, ca, cb)
        if compliance and op.joint in links:
            j = op.joint
            pidx = [index[comp[PARAMS.index(p) + len(PARAMS) * links.index(j)].name]
                    for p in PARAMS]
            c0 = n_enc_cols + COLUMNS_PER_LINK * links.index(j)
            for a, (kind, axis) in enumerate([(TRANS, 0), (TRANS, 1), (TRANS, 2),
                                              (ROT, 0), (ROT, 1), (ROT, 2)]):
                ops.append(Op(kind, axis, basis=tuple((pi, c0 + 3 * a + p, 1.0)
                                                      for p, pi in enumerate(pidx))))
    n_cols = n_enc_cols + n_comp_cols + len(ela)
    assert len(params) - idx0 == len(comp) + len(enc) + len(ela)
    return (tuple(params), Chain(tuple(ops), len(params), base.n_joints, n_cols), n_enc_cols)


def encoder_basis(joints: np.ndarray, K: int, derivative: bool = False, revolute=(1, 2, 3)):
    """Harmonic basis (N, 2K r): per revolute joint i (default the 1P3R arm's 1..3) and
    k = 1..K, cos(k q_i), sin(k q_i); and its derivative w.r.t. the joints (N, 2K r, n)."""
    q = np.asarray(joints, dtype=float)
    n = len(q)
    B = np.empty((n, 2 * K * len(revolute)))
    dB = np.zeros((*B.shape, q.shape[1])) if derivative else None
    for r, i in enumerate(revolute):
        for k in range(1, K + 1):
            c = 2 * K * r + 2 * (k - 1)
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
    elastic: bool = False
    elastic3: bool = False

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.base.joint_names

    @property
    def joint_kinds(self) -> tuple[str, ...]:
        return self.base.joint_kinds

    @property
    def arm(self):
        return self.base.arm

    @property
    def groups(self):
        return self.base.groups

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
            B, dB = encoder_basis(joints, self.harmonics, derivative, _revolute(self.base))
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
                                     derivative, compliance_links(self.base))
            parts.append(B)
            dparts.append(dB)
        if self.elastic or self.elastic3:
            B, dB = elastic_basis(self.arm, joints, derivative, self.elastic3)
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
        """Probe centres (..., N, 3) [m]; params (..., P) SI; joints (N, n_joints)."""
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

    def basis_columns(self, name: str) -> tuple[int, ...]:
        """The columns of :meth:`basis`'s B that term parameter ``name`` multiplies, sorted
        (read from the chain, the one place the layout is made): one for an encoder
        harmonic coefficient (its cos or sin column), several for a compliance."""
        i = self.index(name)
        return tuple(sorted({c for op in self.chain.ops for p, c, _ in op.basis if p == i}))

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


_GENERAL_TERMS: dict = {}


def _general_term_model(arm, canonical: str) -> TermModel:
    key = (id(arm), canonical)
    hit = _GENERAL_TERMS.get(key)
    if hit is None or hit[0] is not arm:
        spec, terms, K, comp = canonical_spec(canonical, general=True)
        base = general_model(arm, spec.partition(":")[0])
        elastic, elastic3 = "elastic" in terms, "elastic3" in terms
        params, chain, n_enc = _assemble(base, K, comp, elastic, elastic3)
        hit = _GENERAL_TERMS[key] = (arm, TermModel(spec, base, terms, K, comp, params, chain,
                                                    n_enc, None, elastic, elastic3))
    return hit[1]


def model_from_spec(spec: str, arm=None):
    """The model of ``spec``: a :class:`KinematicModel` for a plain base name, a
    :class:`TermModel` (without loads) otherwise; ``arm`` (an ArmDescription): the model
    of that arm (:mod:`calib.kinematics.general`), None: the built-in 1P3R arm."""
    canonical, terms, _, _ = canonical_spec(spec, general=arm is not None)
    if arm is not None:
        return general_model(arm, canonical) if not terms else _general_term_model(arm,
                                                                                   canonical)
    if not terms:
        return MODELS[canonical]
    return _term_model(canonical)
