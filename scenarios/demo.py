"""The main job (``make run`` / ``armcal demo``): calibrate the bundled example and check it.

The bundled example (``scenarios/data``, made by ``python -m scenarios.make_example``) is a
kinematic-only synthetic arm with known RPY errors; the demo calibrates it with every model
by Levenberg-Marquardt, predicts 200 held-out configurations and scores them against the known
true tips after the best rigid alignment.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

from calib import get_model
from calib.artifacts import ArtifactSet
from calib.calibrators import calibrate
from calib.geometry import aligned_errors
from calib.identify import analyse
from calib.io import Calibration, read_probe_csv, write_calibration
from calib.residuals import Problem
from models import nominal_parameters

DATA = Path(__file__).with_name("data")


def _heldout():
    with open(DATA / "example_heldout.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    q = np.array([[float(r["d0_mm"]) / 1e3, float(r["theta1_rad"]), float(r["theta2_rad"]),
                   float(r["theta3_rad"])] for r in rows])
    tips = np.array([[float(r[k]) / 1e3 for k in ("true_x_mm", "true_y_mm", "true_z_mm")]
                     for r in rows])
    return q, tips


def run_demo(out: str) -> int:
    out_dir = Path(out)
    data = read_probe_csv(DATA / "example_probes.csv")
    q_h, true_h = _heldout()
    arts = ArtifactSet.uniform_spheres(data.label_names(), 12.5)
    print(f"armcal demo: {len(data)} touches on {len(data.label_names())} spheres "
          f"(bundled example, known truth); held-out: {len(q_h)} configurations")
    print(f"{'model':6s} {'method':6s} {'f [um]':>9s} {'held-out RMS [um]':>18s} "
          f"{'max [um]':>9s} {'floor [um]':>10s} {'rank':>7s} {'iter':>5s}")
    nominal_err = aligned_errors(get_model("rpy").tips(nominal_parameters("rpy"), q_h), true_h)
    print(f"{'(nominal, uncalibrated)':24s} {np.sqrt(np.mean(nominal_err**2)) * 1e6:12.2f}")
    for name in ("rpy", "rpy+", "dh", "mdh", "poe"):
        model = get_model(name)
        prob = Problem(model, data, arts, nominal_parameters(name))
        res = calibrate(prob, "lm", max_iterations=200)
        err = aligned_errors(model.tips(res.params, q_h), true_h)
        floor = analyse(prob, res.u, touch_sigma=res.rms, eval_joints=q_h).floor_um
        print(f"{name:6s} {'lm':6s} {res.rms_um:9.3f} {np.sqrt(np.mean(err**2)) * 1e6:18.3f} "
              f"{err.max() * 1e6:9.3f} {floor:10.3f} {res.rank:3d}/{res.n_unknowns:<3d} "
              f"{res.iterations:5d}")
        write_calibration(out_dir / f"{name}.json", Calibration(
            model, res.params, res.centres, res.radii, res.points,
            {"method": res.method, "status": res.status, "rms_um": res.rms_um,
             "iterations": res.iterations, "history": res.history},
            {"input": str(DATA / "example_probes.csv")}, res.covariance))
    print(f"calibration files written to {out_dir}/", file=sys.stderr)
    return 0
