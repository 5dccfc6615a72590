"""The bundled example dataset (``scenarios/data/example_*``; regenerate it from the checkout
with ``python -m tools.make_example``).

Kinematic-only synthetic data (:mod:`armcal.sim.synthetic`): the paper arm with seeded RPY errors
(0.05 deg angles, 0.05 mm lengths, 1 sigma), four sphere placements x 40 touches, probe-centre
radius 12.5 mm, encoder noise 1 arcsec and 1 um on the column. Writes into scenarios/data/:
example_probes.csv (measured joints + true joints), example_truth.json (the true RPY
parameters and centres), example_heldout.csv (exact joints of 200 random configurations
with their true tips, for held-out checks).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from armcal.calib import get_model
from armcal.calib.io.atomic import atomic_write_text
from armcal.calib.io.calibration import Calibration
from armcal.calib.io.joints import write_joints_csv
from armcal.calib.io.jsonfile import dumps
from armcal.calib.io.probes import write_probe_csv
from armcal.calib.units import joints_to_file
from armcal.models import joint_ranges, nominal_parameters
from armcal.scenarios.schema import SCENARIO_DIR

from .synthetic import DEFAULT_CENTRES, perturb, sphere_touches

DATA = SCENARIO_DIR / "data"
SEED = 20161
RADIUS = 0.0125


def write_example(out: Path = DATA, seed: int = SEED) -> None:
    """Write the three example files into ``out`` (see the module docstring)."""
    rng = np.random.default_rng(seed)
    model = get_model("rpy")
    truth = perturb("rpy", nominal_parameters("rpy"), rng)
    s = sphere_touches("rpy", truth, DEFAULT_CENTRES, RADIUS, 40, rng, joint_ranges())
    tj = joints_to_file(s.true_joints)
    extra = {"true_d0_mm": tj[:, 0], "true_theta1_rad": tj[:, 1],
             "true_theta2_rad": tj[:, 2], "true_theta3_rad": tj[:, 3]}
    write_probe_csv(out / "example_probes.csv", s.data, extra)
    labels = s.data.label_names()
    cal = Calibration(model, truth, {lab: c for lab, c in zip(labels, s.centres, strict=True)},
                      {lab: RADIUS for lab in labels},
                      provenance={"generator": "python -m tools.make_example",
                                  "seed": seed})
    d = cal.to_dict()
    d["rpy_exact"] = True
    atomic_write_text(out / "example_truth.json", dumps(d))
    jr = joint_ranges()
    q = rng.uniform(jr[:, 0], jr[:, 1], size=(200, 4))
    write_joints_csv(out / "example_heldout.csv", q, model.tips(truth, q))
