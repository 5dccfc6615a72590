"""Small clean inputs of every kind armcal reads, for the integrity and fuzz tests.

Every builder writes into a folder and returns the path; the datasets are simulated (tiny:
two spheres x 12 touches of the rigid scenario, ~0.2 s).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

EXAMPLE = Path(__file__).resolve().parents[1] / "scenarios" / "data"
SPHERE_RADIUS_MM = 12.5


def tiny_scenario_dict() -> dict:
    from armcal.scenarios.schema import load_scenario

    d = load_scenario("rigid").to_dict()
    d["artifacts"] = [dict(a, plan="random", n_points=12) for a in d["artifacts"][:2]]
    return d


def tiny_result():
    from armcal.scenarios.schema import scenario_from_dict
    from armcal.sim import simulate_scenario

    return simulate_scenario(scenario_from_dict(tiny_scenario_dict(), "tiny"), 3, workers=1)


def write_inputs(d: Path) -> dict[str, Path]:
    """{kind: path} of one clean file of every kind, in folder ``d``."""
    from armcal.calib.io.joints import write_joints_csv
    from armcal.cli import main
    from armcal.sim.dataset import dataset_bytes

    d.mkdir(parents=True, exist_ok=True)
    f = {"probes": d / "probes.csv", "artifacts": d / "arts.json", "cal": d / "cal.json",
         "joints": d / "joints.csv", "mcap": d / "tiny.mcap", "scenario": d / "tiny.toml",
         "suite": d / "suite.toml"}
    shutil.copy(EXAMPLE / "example_probes.csv", f["probes"])
    f["artifacts"].write_text(json.dumps(
        {"spheres": {f"S{k}": {"radius_mm": SPHERE_RADIUS_MM} for k in range(4)}}) + "\n")
    code = main(["calibrate", str(f["probes"]), "--model", "rpy", "--artifacts",
                 str(f["artifacts"]), "--out", str(f["cal"]), "--quiet"])
    assert code == 0
    q = np.random.default_rng(1).uniform([0.1, -1, -1, 0.5], [0.3, 1, 1, 2], size=(6, 4))
    write_joints_csv(f["joints"], q)
    f["mcap"].write_bytes(dataset_bytes(tiny_result(), foxglove=False))
    f["scenario"].write_text(SCENARIO_TOML)
    f["suite"].write_text(SUITE_TOML)
    return f


SCENARIO_TOML = """\
name = "tiny"
seed = 3

[errors]
mode = "random"
angle_deg = 0.03
length_mm = 0.1

[[artifacts]]
name = "S1"
center_mm = [300.0, 0.0, 100.0]
pole = [-0.93, 0.0, 0.37]
cap_deg = 65.0
plan = "random"
n_points = 12
"""

SUITE_TOML = """\
name = "tiny"
base = "rigid"
seeds = [1, 2]
models = ["rpy"]
methods = ["lm"]

[grid]
"encoder.read_noise_arcsec" = [0.2, 1.0]

[calibrate]
max_iterations = 50

[score]
heldout = 20
iso = false
"""


def as_run_folder(d: Path, records: list[dict]) -> None:
    """Make folder ``d`` a run folder of ``records`` as `armcal suite run` leaves one: a
    format-3 suite.json whose cases are the records' (its suite_hash in every line of
    results.jsonl) and checksums.jsonl for every file already in its subfolders."""
    from armcal.evaluation.runs.checksums import NAME, describe
    from armcal.evaluation.runs.results import with_suite_hash

    keys = ("case_id", "dataset_key", "seed", "model", "method", "variant", "axes")
    cases = [{k: r.get(k) for k in keys} for r in records]
    manifest = with_suite_hash({"format": 3, "suite": d.name, "description": "",
                                "base_scenario": {}, "variants": {}, "variant_bases": {},
                                "calibrate": {}, "score": {}, "cases": cases})
    d.mkdir(parents=True, exist_ok=True)
    (d / "suite.json").write_text(json.dumps(manifest) + "\n")
    (d / "results.jsonl").write_text("".join(
        json.dumps({**r, "suite_hash": manifest["suite_hash"]}) + "\n" for r in records))
    files = [p.absolute() for p in sorted(d.glob("*/*")) if p.is_file()]
    (d / NAME).write_text("".join(json.dumps({"file": k, **v}) + "\n"
                                  for k, v in describe(d, files).items()))
