"""Error terms (issue 12): specs, the chain with per-row basis terms, Jacobians, files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from armcal.calib import MODELS, ArmcalError, get_model
from armcal.calib.io.calibration import calibration_from_dict
from armcal.calib.terms.loads import Loads, loads_from_json
from armcal.calib.units import ARCSEC
from armcal.models import joint_ranges, nominal_parameters
from armcal.models.loads import nominal_for_spec, nominal_loads

BASES = ("rpy", "rpy+", "dh", "mdh", "poe")
LOADS = Loads([1.2, 0.25, 0.76, 0.7],
              [[0, 0, 0], [0.175, 0, 0], [0.35, -0.005, 0], [0.35, -0.05, 0.07]],
              [0.0, 0.0, -9.81], 0.2)


def _model(spec):
    return get_model(spec).with_loads(LOADS)


def _random_state(model, rng, n=6):
    q = rng.uniform(joint_ranges()[:, 0], joint_ranges()[:, 1], (n, 4))
    x = model.nominal(nominal_parameters(model.base.name))
    x[: model.n_base] += 1e-4 * rng.standard_normal(model.n_base)
    x[model.n_base:] = 2e-5 * rng.standard_normal(model.n_params - model.n_base)
    forces = 0.3 * rng.standard_normal((n, 3))
    return q, x, forces


# ----------------------------------------------------------------------------- specs
@pytest.mark.parametrize("spec, canonical", [
    ("rpy+:encoder,compliance", "rpy+:compliance,encoder2"),
    (" mdh : encoder4 ", "mdh:encoder4"),
    ("poe:encoder1,compliance", "poe:compliance,encoder1"),
    ("dh:compliance", "dh:compliance"),
])
def test_specs_are_canonical(spec, canonical):
    m = get_model(spec)
    assert m.name == canonical and get_model(canonical) is m


def test_plain_spec_is_the_geometric_model():
    for name in BASES:
        assert get_model(name) is MODELS[name]


@pytest.mark.parametrize("spec", ["rpy+:bogus", "rpy:", "rpy:encoder65", "rpy:encoder0",
                                  "rpy:encoder04", "rpy:encoder,encoder4",
                                  "rpy:compliance,compliance", "xyz:compliance"])
def test_bad_specs_name_the_valid_terms(spec):
    with pytest.raises(ArmcalError) as e:
        get_model(spec)
    assert "\n" not in str(e.value)
    assert ("compliance" in str(e.value) and "encoder" in str(e.value)) or "rpy+" in str(e.value)


def test_every_schema_harmonic_has_a_spec():
    """The schema's highest graduation harmonic is the highest encoderK (one limit)."""
    from dataclasses import fields

    from armcal.calib.terms.model import MAX_HARMONIC
    from armcal.scenarios.schema import EncoderConfig

    f = next(f for f in fields(EncoderConfig) if f.name == "graduation_harmonics")
    assert f.metadata["hi"] == MAX_HARMONIC
    m = get_model(f"rpy:encoder{MAX_HARMONIC}")
    assert m.harmonics == MAX_HARMONIC and f"encoder.theta3.b{MAX_HARMONIC}" in m.names


def test_harmonics_the_readings_carry():
    """2K + 1 distinct readings per revolute joint carry K harmonics, 2K do not: the
    harmonic columns of one joint (with the constant) have full rank exactly from 2K + 1."""
    from armcal.calib.terms.model import encoder_basis, harmonics_supported

    rng = np.random.default_rng(3)
    for n in (5, 6, 9, 40):
        q = rng.uniform(-2.5, 2.5, (n, 4))
        K = harmonics_supported(q)
        assert K == (n - 1) // 2
        for k, full in ((K, True), (K + 1, False)):
            B = np.column_stack([np.ones(n), encoder_basis(q, k)[0][:, : 2 * k]])
            assert bool(np.linalg.matrix_rank(B) == B.shape[1]) is full
    q = np.repeat(rng.uniform(-2.5, 2.5, (3, 4)), 10, axis=0)  # 30 touches, 3 angles
    assert harmonics_supported(q) == 1


def test_parameter_names():
    m = get_model("rpy:compliance,encoder2")
    assert m.names[: 24] == MODELS["rpy"].names
    assert "encoder.d0.scale" in m.names and "encoder.theta3.b2" in m.names
    assert "compliance.link2.torsion" in m.names
    assert "encoder.d0.scale" not in get_model("rpy+:encoder2").names  # rpy+ has scale_0
    assert len(get_model("poe:encoder4").names) == 21 + 24


# -------------------------------------------------------------------------- kinematics
@pytest.mark.parametrize("base", BASES)
def test_zero_terms_reproduce_the_base_model(base):
    m = _model(f"{base}:compliance,encoder3")
    q, _, forces = _random_state(m, np.random.default_rng(1))
    x0 = nominal_parameters(base)
    np.testing.assert_allclose(m.tips(m.nominal(x0), q, forces), MODELS[base].tips(x0, q),
                               atol=1e-15)


@pytest.mark.parametrize("base", BASES)
def test_parameter_jacobian_matches_finite_differences(base):
    m = _model(f"{base}:compliance,encoder3")
    q, x, forces = _random_state(m, np.random.default_rng(2))
    basis = m.basis(q, forces, x)
    _, J = m.jacobian_params(x, q, basis=basis)
    h = 1e-7 * np.maximum(1.0, np.abs(x))
    Jn = np.stack([(m.tips(x + h[i] * e, q, basis=basis) - m.tips(x - h[i] * e, q, basis=basis))
                   / (2 * h[i]) for i, e in enumerate(np.eye(m.n_params))], axis=-1)
    assert np.abs(J - Jn).max() < 1e-7 * np.abs(J).max()
    # every term column acts (except link 3 torsion: the probe is on link 3's axis)
    col = np.abs(J).max(axis=(0, 1))[m.n_base:]
    zero = {n for n, c in zip(m.names[m.n_base:], col, strict=True) if c == 0}
    assert zero <= {"compliance.link3.torsion", "compliance.link2.bend_a",
                    "compliance.link2.bend_b", "compliance.link2.torsion"}


@pytest.mark.parametrize("base", BASES)
def test_joint_jacobian_matches_finite_differences(base):
    """dP/dq including how the encoder harmonics and the loads change with the readings."""
    m = _model(f"{base}:compliance,encoder3")
    q, x, forces = _random_state(m, np.random.default_rng(3))
    _, Jq = m.jacobian_joints(x, q, forces)
    h = 1e-6
    Jn = np.stack([(m.tips(x, q + h * e, forces) - m.tips(x, q - h * e, forces)) / (2 * h)
                   for e in np.eye(4)], axis=-1)
    assert np.abs(Jq - Jn).max() < 1e-7 * np.abs(Jq).max()


def test_batched_equals_looped():
    m = _model("rpy+:compliance,encoder2")
    q, x, forces = _random_state(m, np.random.default_rng(4))
    xs = np.stack([x, x + 1e-5, x - 2e-5])
    batched = m.tips(xs, q, forces)
    for k in range(3):
        assert np.array_equal(batched[k], m.tips(xs[k], q, forces))


def test_encoder_term_is_the_reading_error():
    """theta_true = reading - sum (a_k cos k r + b_k sin k r): the base model at true angles."""
    m = get_model("rpy:encoder2")
    q, x, _ = _random_state(m, np.random.default_rng(5))
    base = MODELS["rpy"]
    true = q.copy()
    true[:, 0] *= 1 + x[m.index("encoder.d0.scale")]
    for i in (1, 2, 3):
        for k in (1, 2):
            true[:, i] -= (x[m.index(f"encoder.theta{i}.a{k}")] * np.cos(k * q[:, i])
                           + x[m.index(f"encoder.theta{i}.b{k}")] * np.sin(k * q[:, i]))
    np.testing.assert_allclose(m.tips(x, q), base.tips(x[:24], true), atol=1e-15)


def test_compliance_is_linear_in_the_loads():
    """Deflection = compliance x load: doubling masses, gravity-free probe force add up."""
    m = _model("rpy+:compliance")
    q, x, forces = _random_state(m, np.random.default_rng(6))
    rigid = m.tips(m.nominal(x[: m.n_base]), q)

    def deflection(loads, f):
        return m.with_loads(loads).tips(x, q, f) - rigid

    g_only = deflection(LOADS, None)
    f_only = deflection(Loads(LOADS.mass * 0, LOADS.com, LOADS.gravity), forces)
    both = deflection(LOADS, forces)
    np.testing.assert_allclose(both, g_only + f_only, atol=1e-3 * np.abs(both).max())
    double = deflection(LOADS.with_mass_factors([2, 2, 2, 2]), None)
    np.testing.assert_allclose(double, 2 * g_only, atol=1e-3 * np.abs(g_only).max())


# ------------------------------------------------------------------------------- files
def test_calibration_file_round_trip_with_terms():
    model, x0 = nominal_for_spec("rpy:compliance,encoder2", LOADS)
    rng = np.random.default_rng(7)
    x = x0 + np.concatenate([np.zeros(24), 1e-5 * rng.standard_normal(model.n_params - 24)])
    from armcal.calib.io.calibration import Calibration

    cal = Calibration(model, x, fit={"method": "lm"})
    d = json.loads(json.dumps(cal.to_dict()))
    assert d["model"] == "rpy:compliance,encoder2"
    assert all(set(j) == {"alpha_rad", "beta_rad", "gamma_rad", "dx_mm", "dy_mm", "dz_mm"}
               for j in d["parameters"])
    assert set(d["terms"]) == {"compliance", "encoder"}
    assert set(d["terms"]["encoder"]["theta2"]) == {"a1_arcsec", "b1_arcsec", "a2_arcsec",
                                                    "b2_arcsec"}
    assert set(d["loads"]) == {"mass_kg", "com_mm", "gravity_m_s2", "probe_force_n"}
    back = calibration_from_dict(d, "t")
    np.testing.assert_allclose(back.params, x, rtol=1e-15, atol=1e-22)
    assert back.model.name == model.name and back.model.loads == back.loads
    np.testing.assert_allclose(back.loads.com, LOADS.com, atol=1e-18)
    d_plain = dict(d, model="rpy")
    with pytest.raises(ArmcalError, match="'terms' given"):
        calibration_from_dict(d_plain, "t")
    with pytest.raises(ArmcalError, match="no 'loads'"):
        calibration_from_dict({k: v for k, v in d.items() if k != "loads"}, "t")
    bad = json.loads(json.dumps(d))
    bad["terms"]["encoder"]["theta1"]["a7_arcsec"] = 1.0
    with pytest.raises(ArmcalError, match="a7_arcsec"):
        calibration_from_dict(bad, "t")


def test_loads_json_is_checked():
    d = LOADS.to_json()
    assert loads_from_json(d, "f").mass.tolist() == LOADS.mass.tolist()
    for broken in ({**d, "mass_kg": [1, 2]}, {**d, "probe_force_n": -1.0},
                   {k: v for k, v in d.items() if k != "gravity_m_s2"}, {**d, "extra": 1}):
        with pytest.raises(ArmcalError, match="loads"):
            loads_from_json(broken, "f")


# ------------------------------------------------------------------------- mass model
def test_nominal_mass_model_is_the_arm_data():
    from armcal.models.arm import load_arm

    arm = load_arm()
    loads = nominal_loads(probe_force_n=0.2)
    tube = [lk.material.density * lk.area * L for lk, L in zip(arm.links, (0.35, 0.05, 0.25),
                                                               strict=True)]
    h = arm.housing_masses
    np.testing.assert_allclose(loads.mass, [h[0], tube[0], h[1] + tube[1],
                                            h[2] + tube[2] + h[3]], rtol=2e-3)
    # link 1 is a tube from joint 1 to joint 2: its centre of mass half way (q = 0: along x)
    np.testing.assert_allclose(loads.com[1], [0.175, 0.0, 0.0], atol=1e-9)
    assert loads.probe_force == 0.2 and loads.gravity.tolist() == [0.0, 0.0, -9.81]


def test_harmonic_units_in_files():
    m = get_model("rpy+:encoder1")
    x = m.nominal(nominal_parameters("rpy+"))
    x[m.index("encoder.theta1.a1")] = 5 * ARCSEC
    from armcal.calib.io.calibration import Calibration

    d = Calibration(m, x).to_dict()
    assert d["terms"]["encoder"]["theta1"]["a1_arcsec"] == pytest.approx(5.0, rel=1e-14)


def test_the_model_says_which_basis_column_a_parameter_multiplies():
    """basis_columns (what the simulator's truth asks) names, for every harmonic
    coefficient, the column that holds cos / sin of k times that joint's reading."""
    from armcal.calib import get_model

    m = get_model("rpy+:compliance,encoder3")
    q = np.random.default_rng(3).uniform(-3.0, 3.0, (50, 4))
    B = get_model("rpy+:encoder3").basis(q)[0]  # the encoder columns come first
    for i in (1, 2, 3):
        for k in (1, 2, 3):
            (ca,), (cb,) = m.basis_columns(f"encoder.theta{i}.a{k}"), \
                m.basis_columns(f"encoder.theta{i}.b{k}")
            assert np.allclose(B[:, ca], np.cos(k * q[:, i]))
            assert np.allclose(B[:, cb], np.sin(k * q[:, i]))
    comp = m.basis_columns("compliance.link2.torsion")
    assert len(comp) == 6 and min(comp) >= m.n_encoder_columns
