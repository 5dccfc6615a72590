"""One test suite run against every calibrator (``class TestX(CalibratorMixin): method = 'x'``).

Synthetic, kinematic-only data with known RPY errors of the paper's Table 3 size on two
spheres; recovery is judged on *held-out* touches of the same spheres (f with re-fitted
centres), which measures exactly what sphere data can identify. Each method has the tolerance
it is expected to reach: LM and the hybrids the noise floor, CMA-ES close to it, the GAs their
stopping target (the paper's 10 um).
"""

from __future__ import annotations

import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.errors import ArmcalError
from armcal.calib.io.data import ProbeData
from armcal.calib.kinematics.parameters import select
from armcal.calib.problem.artifacts import ArtifactSet
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.calibrators import METHODS, calibrate
from armcal.calib.solvers.population import PopulationObjective
from armcal.models.nominal import joint_ranges, nominal_parameters
from armcal.sim.synthetic import perturb, sphere_touches

RADIUS = 0.0155  # probe-centre radius [m]
CENTRES = np.array([[0.30, -0.20, 0.10], [0.10, 0.35, 0.20]])
STATUSES = {"converged", "max_iterations", "target_reached", "stalled", "failed"}


def _make(seed=7, per_sphere=25, noise=False):
    rng = np.random.default_rng(seed)
    nominal = nominal_parameters("rpy")
    true = perturb("rpy", nominal, rng, angle_sigma=np.radians(0.05), length_sigma=0.04e-3)
    kw = {} if noise else dict(angle_noise=0.0, d0_noise=0.0)
    fit = sphere_touches("rpy", true, CENTRES, RADIUS, per_sphere, rng, joint_ranges(), **kw)
    test = sphere_touches("rpy", true, CENTRES, RADIUS, per_sphere, rng, joint_ranges(), **kw)
    art = ArtifactSet.uniform_spheres(fit.data.label_names(), RADIUS * 1e3)
    model = get_model("rpy")
    return dict(problem=Problem(model, fit.data, art, nominal), true=true, nominal=nominal,
                held_out=Problem(model, test.data, art, nominal))


@pytest.fixture(scope="module")
def case():
    return _make()


def held_out_um(case, params) -> float:
    """f [um] of ``params`` on the held-out touches, centres re-fitted."""
    test = case["held_out"]
    return test.sphere_rms(test.initial(params)) * 1e6


_RESULTS: dict = {}


class CalibratorMixin:
    method: str = ""
    options: dict = {}  # options for the recovery run
    quick: dict = {}  # options for the short runs (determinism, masks)
    train_um: float = 0.0  # tolerance on the final f (noise-free data)
    held_out_um: float = 0.0  # tolerance on f at held-out touches
    seeded: bool = True  # the method draws random numbers
    elitist: bool = False  # history has population_best_um that must never increase

    def run(self, case):
        if self.method not in _RESULTS:
            _RESULTS[self.method] = calibrate(case["problem"], self.method, seed=3,
                                              **self.options)
        return _RESULTS[self.method]

    def test_listed(self):
        assert self.method in METHODS

    def test_recovers_known_errors(self, case):
        r = self.run(case)
        nominal_um = held_out_um(case, case["nominal"])
        assert nominal_um > 50.0  # the errors matter
        assert r.status in STATUSES and r.status != "failed"
        assert r.rms_um <= self.train_um, r.message
        assert held_out_um(case, r.params) <= self.held_out_um

    def test_reported_rms_is_recomputed_from_params_and_centres(self, case):
        r = self.run(case)
        p = case["problem"]
        tips = p.model.tips(r.params, p.data.joints)
        labels = p.data.labels
        res = [np.linalg.norm(tips[labels == lab] - c, axis=1) - r.radii[lab]
               for lab, c in r.centres.items()]
        f_um = np.sqrt(np.mean(np.concatenate(res) ** 2)) * 1e6
        assert abs(r.rms_um - f_um) < 0.01
        assert abs(r.history[-1]["rms_um"] - r.rms_um) < 0.01
        assert r.method == self.method and r.model_name == "rpy"

    def test_history_is_monotone_and_complete(self, case):
        r = self.run(case)
        h = r.history
        assert len(h) >= 2
        for e in h:
            assert {"iteration", "rms_um", "evaluations", "seconds"} <= set(e)
        its = [e["iteration"] for e in h]
        assert all(b >= a for a, b in zip(its, its[1:], strict=False))
        f = np.array([e["rms_um"] for e in h])
        assert np.all(np.diff(f) <= 1e-9 * f[:-1])  # best f never increases
        if self.elitist:
            pb = np.array([e["population_best_um"] for e in h])
            assert np.all(np.diff(pb) <= 0.0)  # elitism: the population's best never lost

    def test_same_seed_same_result(self, case):
        p = case["problem"]
        a = calibrate(p, self.method, seed=11, **self.quick)
        b = calibrate(p, self.method, seed=11, **self.quick)
        np.testing.assert_array_equal(a.u, b.u)
        assert [e["rms_um"] for e in a.history] == [e["rms_um"] for e in b.history]
        if self.seeded:
            c = calibrate(p, self.method, seed=12, **self.quick)
            assert not np.array_equal(a.u, c.u)

    def test_mask_is_honoured(self, case):
        base = case["problem"]
        model = base.model
        fixed = select(model.parameters, "*_0,dx_1,gamma_2")
        p = Problem(model, base.data, base.artifacts, base.nominal, free=~fixed)
        calls = []
        r = calibrate(p, self.method, seed=5, callback=calls.append, **self.quick)
        np.testing.assert_array_equal(r.params[fixed], base.nominal[fixed])
        assert not np.array_equal(r.params[~fixed], base.nominal[~fixed])
        assert r.rms_um < held_out_um(case, base.nominal)
        assert len(calls) == len(r.history)

    def test_bad_option_is_one_clear_error(self, case):
        with pytest.raises(ArmcalError, match="unknown option"):
            calibrate(case["problem"], self.method, no_such_option=1)

    def test_bad_option_value(self, case):
        name, value = self.bad_value
        with pytest.raises(ArmcalError, match=name):
            calibrate(case["problem"], self.method, **{name: value})

    def test_bad_start_vector(self, case):
        with pytest.raises(ArmcalError, match="u0"):
            calibrate(case["problem"], self.method, u0=np.zeros(3))

    bad_value = ("max_generations", 0)


class TestLM(CalibratorMixin):
    method = "lm"
    train_um, held_out_um = 0.01, 0.1
    seeded = False
    bad_value = ("loss", "bogus")


class TestGeneralGA(CalibratorMixin):
    method = "ga"
    quick = dict(max_generations=40)
    train_um, held_out_um = 30.0, 60.0
    elitist = True
    bad_value = ("pc", 1.5)


class TestNormalizedGA(CalibratorMixin):
    method = "nga"
    quick = dict(max_generations=40)
    train_um, held_out_um = 30.0, 60.0
    elitist = True
    bad_value = ("population", 2)


class TestCMAES(CalibratorMixin):
    method = "cmaes"
    quick = dict(max_generations=30)
    train_um, held_out_um = 0.1, 0.5
    bad_value = ("sigma0", -1.0)


class TestDE(CalibratorMixin):
    method = "de"
    options = dict(max_generations=250, popsize=6)
    quick = dict(max_generations=10, popsize=3)
    train_um, held_out_um = 10.0, 20.0
    bad_value = ("strategy", "best9bin")


class TestNGAThenLM(CalibratorMixin):
    method = "nga+lm"
    options = dict(max_generations=200)
    quick = dict(max_generations=20)
    train_um, held_out_um = 0.01, 0.1
    bad_value = ("digits", 0)


class TestCMAESThenLM(CalibratorMixin):
    method = "cmaes+lm"
    options = dict(max_generations=100)
    quick = dict(max_generations=20)
    train_um, held_out_um = 0.01, 0.1
    bad_value = ("population", 1)


# ---------------------------------------------------------------- the population objective
def test_population_objective_equals_problem_residuals():
    """f of each individual == RMS of the Problem's residuals at its packed unknowns."""
    rng = np.random.default_rng(0)
    nominal = nominal_parameters("rpy")
    s = sphere_touches("rpy", nominal, CENTRES, RADIUS, 12, rng, joint_ranges())
    labels = np.array(list(s.data.labels) + ["P"] * 6, dtype=object)
    pts = sphere_touches("rpy", nominal, CENTRES[:1] + 0.05, 0.0, 6, rng, joint_ranges())
    data = ProbeData(labels, np.vstack([s.data.joints, pts.data.joints]))
    for fit_radius in (False, True):
        art = ArtifactSet({"S0": RADIUS, "S1": RADIUS * 1.01},
                          (("S0", "S1", 0.4),), ("P",), fit_radius)
        p = Problem(get_model("rpy"), data, art, nominal)
        obj = PopulationObjective(p)
        x = nominal[p.free] + 1e-4 * rng.normal(size=(5, p.n_free))
        f, U = obj.solve(x)
        for fi, u in zip(f, U, strict=True):
            r = p.raw_residuals(u)
            assert abs(fi - np.sqrt(np.mean(r**2))) < 1e-15
            start = p.initial(p.split(u)[0])
            r0 = p.raw_residuals(start)  # geometry.fit_sphere centres are not better
            assert np.sum(r[: len(p.sphere_rows)] ** 2) <= np.sum(
                r0[: len(p.sphere_rows)] ** 2) * (1 + 1e-9) + 1e-24


# ----------------------------------------------------------------------- GA operators
def test_decimal_single_point_crossover_cuts_the_digit_string():
    from armcal.calib.solvers.ga import _Operators

    ops = _Operators(np.random.default_rng(0), 3, "decimal", 4, "single_point", "digit", "gene")
    a = np.array([[1111, 2222, 3333]], dtype=np.int64)
    b = np.array([[5555, 6666, 7777]], dtype=np.int64)
    for _ in range(50):
        out = ops.crossover(np.vstack([a, b]), np.array([1.0]))
        c1, c2 = out
        s1 = "".join(f"{g:04d}" for g in c1)
        s2 = "".join(f"{g:04d}" for g in c2)
        sa, sb = "111122223333", "555566667777"
        cut = next(i for i in range(12) if s1[i] != sa[i])
        assert 1 <= cut <= 11
        assert s1 == sa[:cut] + sb[cut:] and s2 == sb[:cut] + sa[cut:]


def test_digit_mutation_changes_one_digit_per_mutated_gene():
    from armcal.calib.solvers.ga import _Operators

    ops = _Operators(np.random.default_rng(1), 4, "decimal", 6, "uniform", "digit", "gene")
    g = np.full((200, 4), 123456, dtype=np.int64)
    out = ops.mutate(g, np.full(200, 0.5))
    changed = out != g
    assert 0.4 < changed.mean() < 0.6  # Pm per gene
    for v in out[changed]:
        assert sum(x != y for x, y in zip(f"{v:06d}", "123456", strict=True)) == 1


def test_srinivas_patnaik_rates():
    from armcal.calib.solvers.ga import _sp_rate

    F = np.array([0.0, 1.0, 2.0, 3.0, 4.0])  # Fmax 4, Favg 2
    pc = _sp_rate(F, 4.0, 2.0, 1.0, 1.0, "high")
    np.testing.assert_allclose(pc, [1.0, 1.0, 1.0, 0.5, 0.0])
    pm = _sp_rate(F, 4.0, 2.0, 0.5, 0.5, "high")
    np.testing.assert_allclose(pm, [0.5, 0.5, 0.5, 0.25, 0.0])
    assert np.all(_sp_rate(F, 2.0, 2.0, 1.0, 0.5, "high") == 0.5)
    assert np.all(_sp_rate(F, 2.0, 2.0, 1.0, 0.5, "zero") == 0.0)


@pytest.mark.parametrize("elitism,sizes", [("append", {40, 41}), ("replace_worst", {40})])
def test_de_jong_elitism_population_size(case, elitism, sizes):
    r = calibrate(case["problem"], "ga", seed=2, max_generations=60, elitism=elitism)
    got = {e["population_size"] for e in r.history}
    assert got <= sizes
    pb = [e["population_best_um"] for e in r.history]
    assert all(b <= a for a, b in zip(pb, pb[1:], strict=False))


def test_ga_options_recorded_and_choices_checked(case):
    r = calibrate(case["problem"], "nga", seed=1, max_generations=3, mutation_unit="individual",
                  crossover="arithmetic", selection="tournament", coding="real",
                  mutation="uniform")
    o = r.extra["options"]
    assert o["mutation_unit"] == "individual" and o["coding"] == "real"
    with pytest.raises(ArmcalError, match="crossover"):
        calibrate(case["problem"], "nga", crossover="two_point")
    with pytest.raises(ArmcalError, match="mutation"):
        calibrate(case["problem"], "nga", coding="real", mutation="digit")
    with pytest.raises(ArmcalError, match="half_width"):
        calibrate(case["problem"], "nga", half_width={"angel": 1e-3})


def test_target_stops_the_ga(case):
    r = calibrate(case["problem"], "nga", seed=1, target_um=200.0)
    assert r.status == "target_reached" and r.rms_um <= 200.0 and r.iterations < 1000


def test_hybrid_history_continues_into_lm(case):
    r = calibrate(case["problem"], "cmaes+lm", seed=1, max_generations=15)
    stages = [e["stage"] for e in r.history]
    assert stages[0] == "global" and stages[-1] == "lm"
    assert r.extra["global_iterations"] == 15
    f = [e["rms_um"] for e in r.history]
    assert all(b <= a for a, b in zip(f, f[1:], strict=False))
    assert [e["iteration"] for e in r.history] == list(range(1, len(r.history) + 1))
    r = calibrate(case["problem"], "nga+lm", seed=1, max_iterations=5, loss="soft_l1")
    assert r.extra["global_iterations"] == 5 and r.status == "converged"
    with pytest.raises(ArmcalError, match="lm_options"):
        calibrate(case["problem"], "cmaes+lm", lm_options=3)


def test_pm_min_floors_the_mutation_rate(case):
    """pm_min = 0 is the paper's formula; a floor bounds every slot's rate from below."""
    a = calibrate(case["problem"], "nga", seed=4, max_generations=30)
    b = calibrate(case["problem"], "nga", seed=4, max_generations=30, pm_min=0.05)
    c = calibrate(case["problem"], "nga", seed=4, max_generations=5, pm_min=1.0)
    assert a.extra["options"]["pm_min"] == 0.0 and b.extra["options"]["pm_min"] == 0.05
    assert min(e["pm_mean"] for e in b.history[1:]) >= 0.05
    assert all(e["pm_mean"] == 1.0 for e in c.history[1:])
    assert [e["rms_um"] for e in a.history] != [e["rms_um"] for e in b.history]
    with pytest.raises(ArmcalError, match="pm_min"):
        calibrate(case["problem"], "nga", pm_min=1.5)


def test_every_calibrator_says_why_it_stopped(case):
    """fit_status / converged (docs/calibration.md, "Why a fit stopped"): caps are not
    convergence, the methods' own rules are; a hybrid reports its LM stage's."""
    from armcal.calib.solvers.result import FIT_STATUSES

    p = case["problem"]
    lm = calibrate(p, "lm")
    assert lm.converged and lm.fit_status.startswith("converged_")
    capped = calibrate(p, "lm", max_iterations=1)
    assert capped.fit_status == "iteration_cap" and not capped.converged
    ga = calibrate(p, "nga", seed=1, max_generations=5, target_um=0.001)
    assert ga.fit_status == "generation_cap" and not ga.converged and ga.rms_um > 0.001
    hit = calibrate(p, "nga", seed=1, target_um=200.0)
    assert hit.fit_status == "target_reached" and hit.converged
    cm = calibrate(p, "cmaes", seed=1, max_generations=3)
    assert cm.fit_status == "generation_cap"
    de = calibrate(p, "de", seed=1, max_generations=3)
    assert de.fit_status == "generation_cap"
    hy = calibrate(p, "cmaes+lm", seed=1, max_generations=3)
    assert hy.fit_status == lm.fit_status and hy.extra["global_fit_status"] == "generation_cap"
    for r in (lm, capped, ga, hit, cm, de, hy):
        assert r.fit_status in FIT_STATUSES
