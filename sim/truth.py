"""Ground truth of a simulated run as a calibration-file dictionary (TRUTH.json).

Besides the true rigid geometry (RPY form, and rpy+ when the column is tilted or scaled),
:func:`truth_dict` records the truth in the calibrator's error terms (:mod:`calib.terms.model`):

- ``loads``: the true mass model (masses and centres of mass per link at q = 0, world = base
  frame), gravity and the probe's trigger force;
- ``true_terms``: a calibration object of the spec ``rpy+:compliance,encoderK`` (K the highest
  harmonic the encoders carry, at least 1) holding the true rpy+ geometry, the compliances of
  the simulated hinges (each Gauss-station bending hinge of stiffness k is a compliance 1/k;
  the torsion hinge likewise; an axial slide has no counterpart) and the encoder harmonics in
  the calibrator's convention (error = reading - true angle as a function of the reading);
  ``true_terms.residual`` says how exactly these describe the simulated physics (the
  deflection field of the calibrator's beam model with these values against the simulator's,
  at random configurations and probe forces; the encoder curves on a dense grid).
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

from armcal.calib import get_model
from armcal.calib.io.calibration import Calibration
from armcal.calib.kinematics.parameters import to_file
from armcal.calib.terms.loads import Loads
from armcal.calib.units import ARCSEC

from .world import World

#: configurations and random probe-force directions of the compliance residual
RESIDUAL_SAMPLES = 200


def artifacts_input(world: World) -> dict:
    """The artifacts JSON (docs/formats.md) for calibrating this dataset (probe-centre radii)."""
    rb = world.probe.ball_radius
    return {
        "spheres": {s.label: {"radius_mm": (s.radius + rb) * 1e3} for s in world.layout.spheres},
        "lengths": [
            {"a": a, "b": b, "length_mm": length * 1e3} for a, b, length in world.layout.lengths
        ],
        "points": [p.label for p in world.layout.points],
    }


def physical(world: World) -> dict:
    """What the RPY parameter set does not represent, in file units."""
    g = world.geometry
    out = {
        "column_tilt_x_rad": g.tilt_x,
        "column_tilt_y_rad": g.tilt_y,
        "column_scale_ppm": g.scale * 1e6,
        "column_travel": "(1 + scale) * d0 along Rx(tilt_x) Ry(tilt_y) e_z of frame 0",
        "encoders": world.encoders.describe(),
    }
    c = world.compliance
    comp = {"enabled": c is not None, "gravity_m_s2": world.gravity, "probing_force_n": world.force}
    if c is not None:
        m = world.spec().compile()
        comp.update(
            {
                "model": "Gauss-pair bending hinges, k = 2EI/L at x = L/2 (1 -/+ 1/sqrt 3)",
                "links": list(c.links),
                "torsion": c.torsion,
                "axial": c.axial,
                "stiffness_scale": c.stiffness_scale,
                "stiffness": {
                    m.joint(j).name: float(m.jnt_stiffness[j])
                    for j in range(m.njnt)
                    if m.jnt_stiffness[j] > 0
                },
                "stiffness_units": "N m/rad (hinges), N/m (slides)",
            }
        )
    out["compliance"] = comp
    return out


def truth_dict(world: World) -> dict:
    """TRUTH.json content: the true rigid geometry in RPY form, exactness flag, placements."""
    rb = world.probe.ball_radius
    lay = world.layout
    cal = Calibration(
        get_model("rpy"),
        np.array(world.geometry.rpy),
        centres={s.label: s.centre for s in lay.spheres},
        radii={s.label: s.radius + rb for s in lay.spheres},
        points={p.label: p.point for p in lay.points},
        fit={"method": "truth", "status": "exact", "rms_um": 0.0, "iterations": 0, "history": []},
        provenance={
            "source": "armcal simulate",
            "scenario": world.scenario.name,
            "seed": world.seed,
            "scenario_sha256": world.scenario.content_hash(),
        },
    )
    d = cal.to_dict()
    for s in lay.spheres:
        d["artifacts"][s.label].update(
            {
                "type": "sphere",
                "placement": s.placement,
                "probe_radius_mm": rb * 1e3,
                "artifact_radius_mm": s.radius * 1e3,
            }
        )
    for p in lay.points:
        d["artifacts"][p.label].update(
            {
                "type": "cone_seat",
                "placement": p.placement,
                "probe_radius_mm": rb * 1e3,
                "axis": [float(v) for v in p.axis],
            }
        )
    d["rpy_exact"] = bool(world.rpy_exact)
    if not world.rpy_exact:
        d["physical"] = physical(world)
    g = world.geometry
    if not g.rpy_exact:
        m = get_model("rpy+")
        d["rpy_plus"] = {"model": "rpy+", "parameters": to_file(m.parameters, g.rpy_plus)}
    d["lengths"] = artifacts_input(world)["lengths"]
    d["artifacts_input"] = artifacts_input(world)
    loads = true_loads(world)
    d["loads"] = loads.to_json()
    d["true_terms"] = true_terms(world, loads)
    return d


def true_loads(world: World) -> Loads:
    """The true arm's mass model, gravity (0, 0, -g) and probe force."""
    from armcal.models.loads import mass_model

    mass, com = mass_model(world.spec().compile())
    return Loads(mass, com, np.array([0.0, 0.0, -world.gravity]), world.force)


def true_harmonics(world: World) -> tuple[int, np.ndarray]:
    """(K, coefficients (3, K, 2) [rad]): a_k, b_k per joint in the calibrator's convention.

    The simulator's error ``A sin(k theta + phi)`` of the true angle is, to first order in the
    error, ``a cos k r + b sin k r`` of the reading r with a = A sin phi, b = A cos phi."""
    K = max([1] + [k for e in world.encoders.angles for k in e.harmonics])
    coef = np.zeros((3, K, 2))
    for i, e in enumerate(world.encoders.angles):
        for k, a, ph in zip(e.harmonics, e.amplitudes, e.phases, strict=True):
            coef[i, k - 1] += [a * np.sin(ph), a * np.cos(ph)]
    return K, coef


def true_compliances(world: World) -> dict:
    """{name: compliance [rad/(N m)]} of ``compliance.link{j}.{bend_a,bend_b,torsion}``."""
    out = {f"compliance.link{j}.{p}": 0.0 for j in (1, 2, 3)
           for p in ("bend_a", "bend_b", "torsion")}
    if world.compliance is None:
        return out
    m = world.spec().compile()
    for jid in range(m.njnt):
        name, k = m.joint(jid).name, float(m.jnt_stiffness[jid])
        if k <= 0 or not name.startswith("link"):
            continue
        link = name[4]
        if name.endswith("_c1_bend_a"):  # both stations and directions share one stiffness
            out[f"compliance.link{link}.bend_a"] = out[f"compliance.link{link}.bend_b"] = 1 / k
        elif name.endswith("_twist"):
            out[f"compliance.link{link}.torsion"] = 1 / k
    return out


def true_terms(world: World, loads: Loads) -> dict:
    """The truth as a calibration of ``rpy+:compliance,encoderK`` with its residual."""
    K, coef = true_harmonics(world)
    model = get_model(f"rpy+:compliance,encoder{K}").with_loads(loads)
    x = model.nominal(world.geometry.rpy_plus)
    for name, v in true_compliances(world).items():
        x[model.index(name)] = v
    for i in range(3):
        for k in range(K):
            x[model.index(f"encoder.theta{i + 1}.a{k + 1}")] = coef[i, k, 0]
            x[model.index(f"encoder.theta{i + 1}.b{k + 1}")] = coef[i, k, 1]
    cal = Calibration(model, x, fit={"method": "truth", "status": "exact"},
                      provenance={"source": "armcal simulate", "seed": world.seed})
    d = cal.to_dict()
    d["residual"] = {**_encoder_residual(world, model, x), **_compliance_residual(world, model, x)}
    return d


def _encoder_residual(world: World, model, x) -> dict:
    """Largest difference [arcsec] between the true reading error and its harmonic form."""
    r = np.linspace(-np.pi, np.pi, 2001)
    worst = 0.0
    for i, e in enumerate(world.encoders.angles):
        true_err = r - e.true_from_reading(r)
        q = np.zeros((len(r), 4))
        q[:, i + 1] = r
        B = model.basis(q, reference=x)[0]
        fit = np.zeros_like(r)
        for k in range(1, model.harmonics + 1):
            a, b = f"encoder.theta{i + 1}.a{k}", f"encoder.theta{i + 1}.b{k}"
            (ca,), (cb,) = model.basis_columns(a), model.basis_columns(b)
            fit += x[model.index(a)] * B[:, ca] + x[model.index(b)] * B[:, cb]
        worst = max(worst, float(np.max(np.abs(true_err - fit))))
    return {"encoder_max_arcsec": worst / ARCSEC}


def _compliance_residual(world: World, model, x) -> dict:
    """Deflection field of the beam model with the true compliances vs the simulator's [um]:
    RMS and max of the difference, and RMS after what the rpy+ geometry absorbs."""
    from .truearm import TrueArm

    arm = TrueArm(world)
    rng = np.random.default_rng(np.random.SeedSequence(world.seed, spawn_key=(79,)))
    q = arm.random_joints(RESIDUAL_SAMPLES, rng)
    d = rng.standard_normal((len(q), 3))
    forces = world.force * d / np.linalg.norm(d, axis=1)[:, None]
    sim = arm.tip(q, forces) - arm.rigid_tip(q)  # q: true angles (no reading error)
    x_geo = x.copy()
    x_geo[model.n_base:] = 0.0
    x_comp = x_geo.copy()
    comp = [i for i, n in enumerate(model.names) if n.startswith("compliance.")]
    x_comp[comp] = x[comp]
    calc = model.tips(x_comp, q, forces) - model.tips(x_geo, q)
    e = calc - sim
    base = model.base
    _, Jg = base.jacobian_params(x[: model.n_base], q)
    A = Jg.reshape(-1, base.n_params)
    rest = e.ravel() - A @ np.linalg.lstsq(A, e.ravel(), rcond=1e-10)[0]
    field = sim.ravel() - A @ np.linalg.lstsq(A, sim.ravel(), rcond=1e-10)[0]

    def rms(v):
        return float(np.sqrt(np.mean(np.sum(v.reshape(-1, 3) ** 2, axis=1))) * 1e6)

    return {"compliance_rms_um": rms(e), "compliance_max_um": float(
                np.max(np.linalg.norm(e, axis=1)) * 1e6),
            "compliance_rms_after_geometry_um": rms(rest),
            "deflection_rms_um": rms(sim), "deflection_rms_after_geometry_um": rms(field),
            "configurations": len(q),
            "note": "random configurations, probe force of the scenario in random directions; "
                    "'after geometry': what no rpy+ geometry can absorb"}
def canonical_sha256(obj) -> str:
    """SHA-256 (hex) of the canonical JSON of ``obj`` (sorted keys, separators ``,`` and
    ``:``, ASCII): how a dataset checksums its metadata records (docs/integrity.md)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def truth_checksums(truth: dict) -> dict:
    """{part: sha256} of a truth dict: ``artifacts_input`` (what a calibration of the dataset
    reads) and ``truth`` (everything else), each checked on read."""
    rest = {k: v for k, v in truth.items() if k != "artifacts_input"}
    return {"truth_sha256": canonical_sha256(rest),
            "artifacts_input_sha256": canonical_sha256(truth.get("artifacts_input"))}
