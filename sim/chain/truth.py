"""Ground truth of a simulated run of an arm read from a file (TRUTH.json).

As the paper arm's (:mod:`armcal.sim.truth`): a calibration file -- here of the arm's general
``rpy`` model (:mod:`armcal.calib.kinematics.general`), parameters per joint name, its
``"arm"`` the nominal arm file -- with the true geometry and the artifacts' placements, plus
``rpy_exact`` (false when something the rpy model does not represent is simulated: a
prismatic joint's scale error, encoder harmonics, compliance; ``physical`` then describes
it), ``lengths``, ``artifacts_input`` (the artifacts JSON to calibrate the dataset with) and,
when the arm file gives every link's mass, ``loads`` (the mass model, gravity, the trigger
force: what a compliance or elastic term is calibrated with).
"""

from __future__ import annotations

import numpy as np

from armcal.calib import get_model
from armcal.calib.io.calibration import Calibration
from armcal.calib.terms.loads import loads_of_arm
from armcal.calib.units import ARCSEC

from ..truth import artifacts_input
from .world import ChainWorld


def true_parameters(world: ChainWorld) -> np.ndarray:
    """(P,) the true geometry in the nominal arm's general rpy model (SI)."""
    nominal = get_model("rpy", world.arm)
    true = get_model("rpy", world.true)
    if nominal.names != true.names:  # same chain structure by construction
        raise AssertionError("true and nominal rpy models differ in their parameters")
    return np.array(true.nominal_params, dtype=float)


def physical(world: ChainWorld) -> dict:
    """What the rpy parameter set does not represent (and the injected errors), file units."""
    e, names = world.errors, world.arm.joint_names
    kinds = world.arm.joint_kinds
    out = {
        "errors": {n: {"xyz_mm": [float(v * 1e3) for v in e.xyz[j]],
                       "rpy_deg": [float(np.degrees(v)) for v in e.rpy[j]],
                       ("zero_mm" if kinds[j] == "prismatic" else "zero_deg"):
                           float(e.zeros[j] * 1e3 if kinds[j] == "prismatic"
                                 else np.degrees(e.zeros[j])),
                       **({"scale_ppm": float(e.scales[j] * 1e6)} if kinds[j] == "prismatic"
                          else {})}
                   for j, n in enumerate(names)},
        "tool_error_mm": [float(v * 1e3) for v in e.tool],
        "encoders": world.encoders.describe(names),
    }
    c = world.compliance
    comp = {"enabled": c is not None, "gravity_m_s2": [float(v) for v in world.gravity],
            "probing_force_n": world.force}
    if c is not None:
        m = world.spec().compile()
        comp.update({
            "model": "Gauss-pair bending hinges, k = 2EI/L at x = L/2 (1 -/+ 1/sqrt 3); "
                     "joint elasticity: a hinge about the joint's axis, k = 1/elasticity",
            "bending": dict(zip(names, (bool(b) for b in c.bending), strict=True)),
            "elasticity_urad_per_nm": dict(zip(names, (float(v * 1e6) for v in c.elasticity),
                                               strict=True)),
            "torsion": c.torsion, "axial": c.axial, "stiffness_scale": c.stiffness_scale,
            "stiffness": {m.joint(j).name: float(m.jnt_stiffness[j]) for j in range(m.njnt)
                          if m.jnt_stiffness[j] > 0},
            "stiffness_units": "N m/rad (hinges), N/m (slides)"})
    out["compliance"] = comp
    return out


def chain_truth_dict(world: ChainWorld) -> dict:
    """TRUTH.json content of a chain world (module docstring)."""
    rb = world.probe.ball_radius
    lay = world.layout
    cal = Calibration(
        get_model("rpy", world.arm), true_parameters(world),
        centres={s.label: s.centre for s in lay.spheres},
        radii={s.label: s.radius + rb for s in lay.spheres},
        points={p.label: p.point for p in lay.points},
        fit={"method": "truth", "status": "exact", "rms_um": 0.0, "iterations": 0,
             "history": []},
        provenance={"source": "armcal simulate", "scenario": world.scenario.name,
                    "seed": world.seed, "scenario_sha256": world.scenario.content_hash()})
    d = cal.to_dict()
    for s in lay.spheres:
        d["artifacts"][s.label].update({"type": "sphere", "placement": s.placement,
                                        "probe_radius_mm": rb * 1e3,
                                        "artifact_radius_mm": s.radius * 1e3})
    for p in lay.points:
        d["artifacts"][p.label].update({"type": "cone_seat", "placement": p.placement,
                                        "probe_radius_mm": rb * 1e3,
                                        "axis": [float(v) for v in p.axis]})
    d["rpy_exact"] = bool(world.rpy_exact)
    if not world.rpy_exact:
        d["physical"] = physical(world)
    d["lengths"] = artifacts_input(world)["lengths"]
    d["artifacts_input"] = artifacts_input(world)
    if world.arm.has_masses:
        d["loads"] = loads_of_arm(world.arm, world.force).to_json()
    return d


def encoder_curves_arcsec(world: ChainWorld, samples: int = 721) -> dict:
    """{joint: RMS of the true reading error over its range without its mean [arcsec]}."""
    out = {}
    for j, (name, r) in enumerate(zip(world.arm.joint_names, world.arm.ranges, strict=True)):
        if world.arm.joint_kinds[j] != "revolute":
            continue
        q = np.zeros((samples, world.arm.n_joints))
        q[:, j] = np.linspace(r[0], r[1], samples)
        e = world.encoders.systematic(q)[:, j]
        out[name] = float(np.sqrt(np.mean((e - e.mean()) ** 2)) / ARCSEC)
    return out
