"""Any serial arm (issue 21): compiled FK of a 7-joint chain, LM on one real Panda unit
beside scipy's least_squares, and `armcal calibrate` of that unit from the command line.

- ``fk7_tips_per_s``: tips per second of the compiled FK, the MUKCa Panda's ``rpy`` model
  (7 revolute joints), 10^5 random configurations, one parameter set, one thread; beside it
  ``fk7_numpy_twin_tips_per_s``, the numpy twin that one-shot commands run (the same bits).
- ``lm_panda_seconds`` / ``lm_panda_scipy_seconds``: one real unit (MUKCa ``panda_2``: 559
  postures, 18 sockets, 9 lengths of 50 mm), ``rpy`` from the nominal URDF, the redundant
  parameters fixed (:func:`armcal.calib.analysis.identify.base_parameter_mask`), socket
  centres unknowns; armcal's LM and ``scipy.optimize.least_squares(method="lm")`` on the
  same residuals with the same analytic Jacobian; ``lm_panda_cost_rel_diff`` their final
  costs' relative difference (aim <= 1e-9).
- ``calibrate_panda_cli_seconds``: wall time of ``armcal calibrate`` of that unit in a fresh
  process (numba cache warm), median of 3.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from armcal.calib import get_model
from armcal.calib.analysis.identify import base_parameter_mask
from armcal.calib.io.mukca import read_mukca_unit
from armcal.calib.problem.artifacts import artifacts_from_dict
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.calibrators import calibrate
from armcal.models.arms import load_arm

from .timing import best_seconds, fk_backend


def mukca_dir() -> Path:
    return Path(str(resources.files("armcal.scenarios.data").joinpath("mukca")))


def panda_problem(unit: str = "panda_2"):
    """(arm, the Problem of one MUKCa unit with the rpy model, every parameter free)."""
    root = mukca_dir()
    arm = load_arm(root / "urdf" / "panda.urdf", "ball_link")
    data, arts, _ = read_mukca_unit(root / "data" / unit, arm.n_joints)
    model = get_model("rpy", arm)
    return arm, Problem(model, data, artifacts_from_dict(arts, unit), model.nominal_params)


def _lm_figures() -> dict:
    arm, full = panda_problem()
    free = base_parameter_mask(full)
    p = Problem(full.model, full.data, full.artifacts, full.nominal, free)
    t_lm = best_seconds(lambda: calibrate(p, "lm", max_iterations=200), repeat=3)
    ours = calibrate(p, "lm", max_iterations=200)
    cost = 0.5 * float(np.sum(p.residuals(ours.u) ** 2))

    def scipy_fit():
        return least_squares(p.residuals, p.initial(), jac=lambda u: p.jacobian(u)[1],
                             method="lm", x_scale=p.column_scales, ftol=1e-15, xtol=1e-15,
                             gtol=1e-15, max_nfev=2000)

    t_sp = best_seconds(scipy_fit, repeat=3)
    theirs = scipy_fit()
    return {"lm_panda_seconds": t_lm, "lm_panda_scipy_seconds": t_sp,
            "lm_panda_cost_rel_diff": abs(cost - theirs.cost) / theirs.cost,
            "lm_panda_free_parameters": int(free.sum()),
            "lm_panda_rms_um": ours.rms_um}


def _fk7() -> dict:
    arm, p = panda_problem()
    m = p.model
    q = np.random.default_rng(0).uniform(arm.ranges[:, 0], arm.ranges[:, 1], (100_000, 7))
    out = {}
    for key, backend in (("fk7_tips_per_s", "numba"), ("fk7_numpy_twin_tips_per_s", "numpy")):
        with fk_backend(backend):
            out[key] = 1e5 / best_seconds(lambda: m.tips(m.nominal_params, q), repeat=7)
    return out


def _cli_seconds() -> float:
    root = mukca_dir()
    urdf = root / "urdf" / "panda.urdf"
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    env.pop("ARMCAL_FK", None)  # as a user runs it: the FK backend chosen by the command
    armcal = [sys.executable, "-m", "armcal"]
    with tempfile.TemporaryDirectory() as d:
        probes, arts, cal = (str(Path(d) / n) for n in ("p.csv", "a.json", "cal.json"))
        subprocess.run([*armcal, "import", "mukca", str(root / "data" / "panda_2"), "--arm",
                        str(urdf), "--tool-link", "ball_link", "--out", probes, "--artifacts",
                        arts], check=True, env=env, capture_output=True)
        cmd = [*armcal, "calibrate", probes, "--arm", str(urdf), "--tool-link", "ball_link",
               "--model", "rpy", "--artifacts", arts, "--out", cal, "--quiet"]
        subprocess.run(cmd, check=True, env=env, capture_output=True)  # warm the caches
        times = []
        for _ in range(3):
            t = time.perf_counter()
            subprocess.run(cmd, check=True, env=env, capture_output=True)
            times.append(time.perf_counter() - t)
    return statistics.median(times)


def run() -> dict:
    return {**_fk7(), **_lm_figures(),
            "calibrate_panda_cli_seconds": _cli_seconds()}
