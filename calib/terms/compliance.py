"""Elastostatic compliance of the links: virtual joints loaded by gravity and the probe force.

Link j (j = 1..3) is the rigid body moved by joint j, from its *root* (where joint j's axis
is: the origin of the model's frame just after joint j's op) to its *end* (the same point of
joint j+1, or the probe centre for link 3). It bends like a uniform beam: two virtual
bending hinges at the Gauss-Legendre stations ``xi = (1 -/+ 1/sqrt 3) / 2`` of the link
(each rotating by ``c_bend * moment``, the lumped beam that reproduces Euler-Bernoulli tip
slope and deflection exactly for end loads) about the two normals of the link,

    n_a = the part of joint j's axis normal to the link,   n_b = u x n_a  (u along the link),

and one torsion hinge about u (``c_torsion * torque``). Per link the compliances
``(c_bend_a, c_bend_b, c_torsion)`` [rad/(N m)] are the parameters; the deflection is linear
in them. The moment at a station is that of every load distal to it:

- gravity ``m g`` of the links beyond, from the mass model (mass and centre of mass per link);
- gravity of the link's own mass: split into two point masses at its root and end that keep
  its mass and centre of mass (Klimchik's split), of which the end one is distal;
- the probe force at the probe centre.

A mass at the link's root loads only proximal links. Sag that does not change with the
configuration (e.g. links 1 and 2 sweep about vertical axes, so their own weight is constant in
their frames) is absorbed by the geometric parameters; what the data see is compliance x load.

The hinges of link j act, to first order, as one small rigid motion of everything distal to
the station, expressed at link j's root frame: rotation ``phi = sum_s phi_s`` and translation
``t = sum_s o_s x phi_s``. :mod:`calib.terms.model` inserts it as six ops (Tx Ty Tz Rx Ry Rz) right
after joint j's op; their values are ``sum_p c_p * B[row, col]`` with the basis ``B`` computed
here, at the *reference* geometry (the parameters whose frames give the lever arms).

On a general arm (:mod:`calib.kinematics.general`) every link is a beam (``links`` = all
joints), with the masses of :func:`calib.terms.loads.loads_of_arm`; a prismatic joint moves
the points beyond it without turning them.

Shapes: joints (N, n) SI; forces (N, 3) [N], base frame, on the probe; basis (N, 18 x the
number of links: 54 for the 1P3R arm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics.chain import TRANS, Chain
from .loads import Loads

GAUSS = (0.5 * (1 - 1 / np.sqrt(3)), 0.5 * (1 + 1 / np.sqrt(3)))
LINKS = (1, 2, 3)
PARAMS = ("bend_a", "bend_b", "torsion")
#: basis columns per link: 6 ops (Tx, Ty, Tz, Rx, Ry, Rz) x 3 parameters
COLUMNS_PER_LINK = 18
MIN_LINK_LENGTH = 1e-6  # [m]: a shorter link carries no hinges


@dataclass(frozen=True)
class LinkBeam:
    """One link in its root frame (the frame just after joint j's op).

    end (3,) [m]; axes (3, 3): rows n_a, n_b, u; stations (2, 3) [m]; parts: ((mass [kg],
    position (3,) [m]), ...) of the link's own mass; bends: False for a link too short to bend.
    """

    joint: int
    end: np.ndarray
    axes: np.ndarray
    stations: np.ndarray
    parts: tuple
    bends: bool


def joint_ops(chain: Chain) -> list[int]:
    """Index of the op each joint drives, joints 0..n-1."""
    return [next(k for k, o in enumerate(chain.ops) if o.joint == j)
            for j in range(chain.n_joints)]


def stylus_directions(base, params: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """(N, 3) unit vectors from the probe centre up the last link of the geometric model
    ``base`` at ``params`` (its own parameters) and ``joints`` (N, J): the direction of the
    reaction on the probe when a surface is touched along the stylus."""
    ops = joint_ops(base.chain)
    _, o, P = base.chain.poses_after(np.asarray(params, float)[: base.n_params], joints,
                                     ops[-1:])
    stylus = o[0] - P
    return stylus / np.linalg.norm(stylus, axis=1)[:, None]


def _normal(axis: np.ndarray, u: np.ndarray) -> np.ndarray:
    n = axis - (axis @ u) * u
    if np.linalg.norm(n) < 0.1:  # link (nearly) along its joint axis: any normal will do
        e = np.eye(3)[np.argmin(np.abs(u))]
        n = e - (e @ u) * u
    return n / np.linalg.norm(n)


def link_beams(chain: Chain, reference: np.ndarray, loads: Loads,
               links=LINKS) -> tuple[LinkBeam, ...]:
    """The ``links`` of ``chain`` (default the 1P3R arm's 1..3) at the reference parameters
    (q = 0), with their masses."""
    ops = joint_ops(chain)
    R, o, P = chain.poses_after(reference, np.zeros((1, chain.n_joints)), ops)
    beams = []
    for j in links:
        Rj, pj = R[j, 0], o[j, 0]
        end_world = o[j + 1, 0] if j + 1 < len(ops) else P[0]
        e = Rj.T @ (end_world - pj)
        length = float(np.linalg.norm(e))
        c = Rj.T @ (loads.com[j] - pj)
        m = float(loads.mass[j])
        if length < MIN_LINK_LENGTH:
            beams.append(LinkBeam(j, e, np.eye(3), np.zeros((2, 3)), ((m, c),), False))
            continue
        u = e / length
        na = _normal(np.eye(3)[chain.ops[ops[j]].axis], u)
        axes = np.array([na, _cross(u, na), u])
        frac = float(c @ e) / length**2
        perp = c - frac * e
        parts = ((m * (1.0 - frac), perp), (m * frac, e + perp))
        stations = np.array([xi * e for xi in GAUSS])
        beams.append(LinkBeam(j, e, axes, stations, parts, True))
    return tuple(beams)


def _cross(a, b):
    """a x b over the last axis (broadcasting); faster than np.cross for (N, 3) arrays."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _moments(beam, Xl, ml, Pl, gl, Fl):
    """Moments (2, N, 3) at the two stations of ``beam`` in its root frame: distal point
    masses at Xl (M, N, 3) with masses ml (M,), the probe at Pl (N, 3); gl, Fl (N, 3)."""
    out = np.empty((2, *Pl.shape))
    for s, os_ in enumerate(beam.stations):
        tau = _cross(Pl - os_, Fl)
        for x, m in zip(Xl, ml, strict=True):
            tau = tau + m * _cross(x - os_, gl)
        out[s] = tau
    return out


def _columns(beam: LinkBeam, tau: np.ndarray) -> np.ndarray:
    """Basis columns (N, 18) of one link from station moments tau (2, N, 3), root frame.

    Column order (op, parameter), ops Tx, Ty, Tz, Rx, Ry, Rz and parameters bend_a, bend_b,
    torsion: col = 3 * op + parameter.
    """
    n = tau.shape[1]
    out = np.zeros((n, COLUMNS_PER_LINK))
    if not beam.bends:
        return out
    for p, e in enumerate(beam.axes):
        stations = (0, 1) if p < 2 else (0,)  # one torsion hinge: its place on the line is moot
        for s in stations:
            t = tau[s] @ e  # (N,) load on the hinge
            lever = _cross(beam.stations[s], e)  # translation per unit rotation
            for a in range(3):
                out[:, 3 * a + p] += lever[a] * t
                out[:, 3 * (3 + a) + p] += e[a] * t
    return out


def compliance_basis(chain: Chain, reference: np.ndarray, loads: Loads, joints: np.ndarray,
                     forces: np.ndarray | None = None, derivative: bool = False,
                     links=LINKS):
    """Basis (N, 54) of the compliance ops (links 1..3 x 18 columns) and, with
    ``derivative``, its derivative w.r.t. the joints (N, 54, 4).

    chain: the *geometric* chain; reference (P,): its parameters giving the lever arms;
    joints (N, 4); forces (N, 3) [N] on the probe, base frame (None: gravity only).
    """
    joints = np.asarray(joints, dtype=float)
    n = len(joints)
    forces = np.zeros((n, 3)) if forces is None else np.asarray(forces, dtype=float)
    beams = link_beams(chain, reference, loads, links)
    ops = joint_ops(chain)
    R, o, P = chain.poses_after(reference, joints, ops)  # (4, N, 3, 3), (4, N, 3), (N, 3)
    axes = [R[j][:, :, chain.ops[ops[j]].axis] for j in range(len(ops))]  # world joint axes
    g = loads.gravity
    # world positions of every point mass: (link, mass, (N, 3))
    masses = [(b.joint, m, o[b.joint] + np.einsum("nij,j->ni", R[b.joint], x))
              for b in beams for m, x in b.parts]
    B = np.zeros((n, COLUMNS_PER_LINK * len(beams)))
    dB = np.zeros((*B.shape, chain.n_joints)) if derivative else None
    for i, beam in enumerate(beams):
        j = beam.joint
        Rt = np.swapaxes(R[j], -1, -2)

        def local(v, Rt=Rt):
            return np.einsum("nij,nj->ni", Rt, v)

        gl, Fl = local(np.broadcast_to(g, (n, 3))), local(forces)
        distal = [(lk, m, X) for lk, m, X in masses if lk > j]
        own_end = beam.parts[-1] if beam.bends else None
        Xl = [local(X - o[j]) for _, _, X in distal]
        ml = [m for _, m, _ in distal]
        if own_end is not None:
            Xl.append(np.broadcast_to(own_end[1], (n, 3)))
            ml.append(own_end[0])
        Pl = local(P - o[j])
        cols = slice(COLUMNS_PER_LINK * i, COLUMNS_PER_LINK * (i + 1))
        B[:, cols] = _columns(beam, _moments(beam, Xl, ml, Pl, gl, Fl))
        if not derivative:
            continue
        for k in range(chain.n_joints):
            slide = chain.ops[ops[k]].kind == TRANS
            if slide and k <= j:  # a translation moves the link and all beyond alike
                continue
            if slide:  # points beyond joint k move along its axis
                dXl = [local(np.broadcast_to(axes[k], X.shape)) if lk >= k
                       else np.zeros((n, 3)) for lk, _, X in distal]
                if own_end is not None:
                    dXl.append(np.zeros((n, 3)))
                dPl = local(np.broadcast_to(axes[k], P.shape))
                dtau = np.stack([_cross(dPl, Fl) + sum(m * _cross(dx, gl)
                                                       for dx, m in zip(dXl, ml, strict=True))
                                 for _ in beam.stations])
            elif k <= j:  # the link frame turns: gravity and force turn in it
                w = local(axes[k])
                dtau = _moments(beam, Xl, ml, Pl, -_cross(w, gl), -_cross(w, Fl))
            else:  # points beyond joint k move about its axis
                dXl = [local(_cross(axes[k], X - o[k])) if lk >= k else np.zeros((n, 3))
                       for lk, _, X in distal]
                if own_end is not None:
                    dXl.append(np.zeros((n, 3)))
                dPl = local(_cross(axes[k], P - o[k]))
                dtau = np.stack([_cross(dPl, Fl) + sum(m * _cross(dx, gl)
                                                       for dx, m in zip(dXl, ml, strict=True))
                                 for _ in beam.stations])
            dB[:, cols, k] = _columns(beam, dtau)
    return B, dB
