"""Identifiability: ranks on cases with a known answer, and an independent SVD."""

from __future__ import annotations

import numpy as np
import pytest

from armcal.calib import get_model
from armcal.calib.analysis.identify import analyse
from armcal.calib.problem.artifacts import ArtifactSet
from armcal.calib.problem.residuals import Problem
from armcal.models import joint_ranges, nominal_parameters
from armcal.sim.synthetic import DEFAULT_CENTRES, sphere_touches


def _problem(spheres, fit_radius=False, model="rpy", seed=0):
    x0 = nominal_parameters(model)
    s = sphere_touches(model, x0, DEFAULT_CENTRES[:spheres], 0.0125, 40,
                       np.random.default_rng(seed), joint_ranges())
    arts = ArtifactSet.uniform_spheres(s.data.label_names(), 12.5, fit_radius)
    return Problem(get_model(model), s.data, arts, x0)


@pytest.mark.parametrize("spheres,fit,rank,unknowns", [
    (1, False, 12, 27), (1, True, 13, 28), (2, False, 15, 30), (3, True, 19, 34),
    (4, False, 21, 36),
])
def test_rank_matches_digest_table(spheres, fit, rank, unknowns):
    rep = analyse(_problem(spheres, fit))
    assert (rep.rank, rep.n_unknowns) == (rank, unknowns)
    assert "beta_3" in rep.structurally_zero
    assert len(rep.base) == rank and len(rep.unidentifiable) == unknowns - rank
    assert len(rep.null_directions) == unknowns - rank


def test_rank_matches_independent_finite_difference_svd():
    p = _problem(4)
    u0 = p.initial()
    h = 1e-2  # in column units (0.01 mrad, 0.01 mm)
    cols = []
    for k, s in enumerate(p.column_scales):
        e = np.zeros(p.n_unknowns)
        e[k] = h * s
        cols.append((p.residuals(u0 + e) - p.residuals(u0 - e)) / (2 * h))
    sv = np.linalg.svd(np.array(cols).T, compute_uv=False)
    assert analyse(p).rank == int(np.sum(sv > 1e-7 * sv[0]))


def test_constructed_full_rank_case():
    """Only a few well-excited parameters free: everything identifiable."""
    m = get_model("rpy")
    p = _problem(4)
    free = np.zeros(m.n_params, bool)
    free[[m.index(n) for n in ("dx_1", "dz_3", "gamma_1")]] = True
    q = Problem(m, p.data, p.artifacts, p.nominal, free)
    rep = analyse(q)
    assert rep.rank == rep.n_unknowns == 3 + 12
    assert rep.unidentifiable == [] and rep.null_directions == []


def test_duplicated_parameter_is_reported_unidentifiable():
    """alpha_0 and alpha_1 both rotate about the column axis at nominal: one combination."""
    m = get_model("rpy")
    p = _problem(4)
    free = np.zeros(m.n_params, bool)
    free[[m.index(n) for n in ("alpha_0", "alpha_1", "dx_1")]] = True
    rep = analyse(Problem(m, p.data, p.artifacts, p.nominal, free))
    assert rep.rank == rep.n_unknowns - 2  # the common rotation and the base rotation
    assert any("alpha_0" in d and "alpha_1" in d for d in rep.null_directions)


def test_floor_scales_with_noise_and_touches():
    p1 = _problem(4)
    a = analyse(p1, touch_sigma=1e-6).floor_um
    b = analyse(p1, touch_sigma=2e-6).floor_um
    assert b == pytest.approx(2 * a, rel=1e-9)
    assert a < analyse(_problem(2), touch_sigma=1e-6).floor_um


def test_calibrate_and_identify_report_one_rank(tmp_path, capsys):
    """One rank for one file (issue 19): calibrate's rank is identify's, for a geometric
    model and for one with error terms (whose fit adds prior rows and holds groups)."""
    import json

    from armcal.cli import main
    from armcal.scenarios.schema import load_scenario
    from armcal.sim import simulate_scenario, write_dataset

    sc = load_scenario("complete")
    mcap = tmp_path / "c.mcap"
    write_dataset(str(mcap), simulate_scenario(sc, 3, workers=1))
    for spec in ("rpy+", "rpy+:compliance,encoder2"):
        cal = tmp_path / "cal.json"
        assert main(["calibrate", str(mcap), "--model", spec, "--out", str(cal),
                     "--quiet"]) == 0
        capsys.readouterr()
        assert main(["identify", str(mcap), "--model", spec, "--json"]) == 0
        ident = json.loads(capsys.readouterr().out)
        fit = json.loads(cal.read_text())["fit"]
        assert (fit["rank"], fit["n_unknowns"]) == (ident["rank"], ident["n_unknowns"]), spec
        cal.unlink()


def test_the_rank_rule_cuts_at_rcond_times_the_largest():
    """The rule of docs/calibration.md on a Jacobian of known singular values (column units):
    a direction at 1e-6 of the largest counts, one at 1e-8 does not (RCOND = 1e-7), and the
    retained right singular vectors are the first ones."""
    from types import SimpleNamespace

    from armcal.calib.linalg.subspace import RCOND, scaled_svd

    assert RCOND == 1e-7
    rng = np.random.default_rng(3)
    U = np.linalg.qr(rng.standard_normal((12, 5)))[0]
    V = np.linalg.qr(rng.standard_normal((5, 5)))[0]
    s = np.array([2.0, 0.3, 2e-6, 2e-8, 0.0])
    scales = np.array([1e-3, 1e-3, 1e-3, 1.0, 1e-3])
    J = (U * s) @ V.T / scales  # scaled_svd works on J * column_scales
    _, S, Vt, keep = scaled_svd(SimpleNamespace(column_scales=scales), J)
    assert keep.tolist() == [True, True, True, False, False]
    assert np.allclose(np.abs(Vt[:3] @ V[:, :3]), np.eye(3), atol=1e-6)
