"""The numpy twins of the compiled FK kernels (calib.kinematics.fk_numpy) equal them bit for
bit, on every built-in model (the 1P3R fast path), on odd 1P3R chains, on the chain arms (the
general kernel: 6 and 7 joints, prismatic and revolute about any axis) and for sin/cos over the
whole argument range -- so the choice of backend (calib.kinematics.fk) never changes a result."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armcal.calib.kinematics import fastfk, fk, fk_numpy
from armcal.calib.kinematics.chain import Chain, Op
from armcal.calib.kinematics.models import MODELS
from armcal.calib.kinematics.trig import MAX_ARGUMENT, sincos_array
from armcal.models.nominal import joint_ranges, nominal_parameters


def _both(monkeypatch, chain, X, q):
    monkeypatch.setenv("ARMCAL_FK", "numpy")
    a = fk.tips(chain, X, q)
    monkeypatch.setenv("ARMCAL_FK", "numba")
    b = fk.tips(chain, X, q)
    return a, b


def test_sincos_twin_equals_the_compiled_one():
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(-10, 10, 100_000),
                        np.sign(rng.normal(size=50_000)) * 10 ** rng.uniform(-3, 5, 50_000),
                        np.arange(-63661, 63662) * (np.pi / 2), [0.0, -0.0, 1e-300]])
    x = x[np.abs(x) <= MAX_ARGUMENT]
    s, c = np.empty_like(x), np.empty_like(x)
    sincos_array(x, s, c)
    s2, c2 = fk_numpy.sincos(x)
    np.testing.assert_array_equal(s2, s)
    np.testing.assert_array_equal(c2, c)


@pytest.mark.parametrize("name", list(MODELS))
def test_fast_path_twin_bit_for_bit(monkeypatch, name):
    x0 = nominal_parameters(name)
    rng = np.random.default_rng(11)
    X = x0 + 1e-3 * rng.normal(size=(6, x0.size))
    jr = joint_ranges()
    q = rng.uniform(jr[:, 0], jr[:, 1], size=(333, 4))
    a, b = _both(monkeypatch, MODELS[name].chain, X, q)
    np.testing.assert_array_equal(a, b)
    a1, b1 = _both(monkeypatch, MODELS[name].chain, X[2], q)  # one individual, no batch axis
    np.testing.assert_array_equal(a1, b1)
    np.testing.assert_array_equal(a1, a[2])


def _random_chain(draw_ops, n_joints, rng):
    """A chain of random ops with n_joints joints (prismatic or revolute about any axis,
    some with a scale parameter), constants and parameter terms."""
    ops, p = [], 0
    for j in range(n_joints + 1):
        for _ in range(draw_ops):
            kind = int(rng.integers(2))
            ops.append(Op(kind, int(rng.integers(3)), float(rng.normal(0, 0.3)),
                          ((p, float(rng.normal())),)))
            p += 1
        if j < n_joints:
            kind = int(rng.integers(2))
            scale = p if rng.random() < 0.4 else -1
            p += scale >= 0
            ops.append(Op(kind, int(rng.integers(3)), float(rng.normal(0, 0.1)),
                          ((p, 1.0),), joint=j, scale=scale))
            p += 1
    return Chain(tuple(ops), p, n_joints)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_joints=st.integers(1, 8), n_ind=st.integers(1, 5),
       n_touch=st.integers(1, 300), ops_per_segment=st.integers(0, 4))
def test_general_twin_bit_for_bit(seed, n_joints, n_ind, n_touch, ops_per_segment):
    import os

    rng = np.random.default_rng(seed)
    chain = _random_chain(ops_per_segment, n_joints, rng)
    X = rng.normal(0, 0.05, size=(n_ind, chain.n_params))
    q = rng.uniform(-3, 3, size=(n_touch, n_joints))
    old = os.environ.get("ARMCAL_FK")
    try:
        os.environ["ARMCAL_FK"] = "numpy"
        a = fk.tips(chain, X, q)
        os.environ["ARMCAL_FK"] = "numba"
        b = fk.tips(chain, X, q)
    finally:
        os.environ.pop("ARMCAL_FK") if old is None else os.environ.__setitem__("ARMCAL_FK", old)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(a, chain.tips(X, q), atol=1e-12)  # and both are right
    for got, want in zip(fk.collapse(chain, X), fastfk.collapse(chain, X), strict=True):
        np.testing.assert_array_equal(got, want)


def test_chain_arms_twin_bit_for_bit(monkeypatch):
    """The general kernel on the built-in 6- and 7-axis arms' rpy models."""
    from armcal.calib.spec import get_model
    from armcal.models.arms import load_arm

    rng = np.random.default_rng(5)
    for name in ("aacmm7", "ur5e", "panda"):
        model = get_model("rpy", load_arm(name))
        X = model.nominal_params + 1e-4 * rng.normal(size=(3, model.n_params))
        q = rng.uniform(-2, 2, size=(200, model.n_joints))
        a, b = _both(monkeypatch, model.chain, X, q)
        np.testing.assert_array_equal(a, b)


def test_auto_backend_rents_numpy_then_buys_numba(monkeypatch):
    """Before numba is loaded: numpy for small calls, numba for a call above
    COMPILED_ABOVE_WORK or once the process spent COMPILED_AFTER_SECONDS in numpy FK."""
    monkeypatch.setenv("ARMCAL_FK", "auto")
    monkeypatch.setattr(fk, "_numpy_seconds", 0.0)
    monkeypatch.delitem(__import__("sys").modules, "armcal.calib.kinematics.fastfk")
    assert fk.backend(10) == "numpy"
    assert fk.backend(fk.COMPILED_ABOVE_WORK + 1) == "numba"
    m = MODELS["rpy"]
    fk.tips(m.chain, nominal_parameters("rpy"), np.zeros((5, 4)))
    assert 0.0 < fk._numpy_seconds < fk.COMPILED_AFTER_SECONDS  # the numpy call was timed
    monkeypatch.setattr(fk, "_numpy_seconds", fk.COMPILED_AFTER_SECONDS + 0.01)
    assert fk.backend(10) == "numba"
    monkeypatch.setenv("ARMCAL_FK", "bogus")
    with pytest.raises(ValueError, match="ARMCAL_FK"):
        fk.backend()
