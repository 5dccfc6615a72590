"""`armcal simulate | export`: scenario -> MCAP dataset -> probe CSV and truth JSON."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import atomic_write_text
from armcal.calib.io.data import ProbeData
from armcal.calib.io.jsonfile import dumps
from armcal.calib.io.probes import write_probe_csv
from armcal.cli.checks import check_outputs
from armcal.scenarios.schema import SCENARIO_DIR, load_scenario
from armcal.sim import simulate_scenario
from armcal.sim.dataset import ArmColumns, read_dataset, write_dataset


def simulate(
    scenario_path: str,
    out_path: str,
    seed: int | None = None,
    workers: int | None = None,
    progress: bool = True,
) -> dict:
    """Simulate ``scenario_path`` into the MCAP dataset ``out_path``; returns a summary."""
    t0 = time.perf_counter()
    sc = load_scenario(scenario_path)
    result = simulate_scenario(sc, seed, workers=workers, progress=progress)
    write_dataset(out_path, result)
    lay = result.world.layout
    return {
        "scenario": sc.name,
        "seed": result.world.seed,
        "out": str(out_path),
        "n_touches": len(result.touches),
        "placements": [s.label for s in lay.spheres] + [p.label for p in lay.points],
        "rpy_exact": result.world.rpy_exact,
        "max_deflection_um": float(np.max(np.linalg.norm(result.deflections, axis=1)) * 1e6),
        "simulate_seconds": result.seconds,
        "seconds": time.perf_counter() - t0,
    }


def _socket_pairs(ds, path: str) -> dict:
    """{position: (its socket a's label, socket b's)} of a dataset's socket-pair artifacts."""
    pairs = {}
    for a in ds.scenario_config().artifacts:
        if a.type == "socket_pair":
            pairs[a.name] = (f"{a.name}.a", f"{a.name}.b")
    if not pairs or ds.arm is None or any(c.endswith("_mm") for c in ds.columns):
        raise ArmcalError(f"{path}: --mukca needs a dataset of a revolute arm file probing "
                          "socket_pair artifacts (a ball-in-socket campaign, e.g. scenario "
                          "panda)")
    return pairs


def export(mcap_path: str, csv_path: str | None = None, truth_path: str | None = None,
           artifacts_path: str | None = None, mukca_dir: str | None = None) -> int:
    """Export a dataset's probes to the probe CSV (the arm's joint columns, plus the true
    joints ``true_<column>`` and tip [mm]), its truth and the artifacts JSON to calibrate
    it with. Returns the number of touches."""
    ds = read_dataset(mcap_path)
    if csv_path:
        cols = ArmColumns.of(ds)
        true = ds.joints_true * cols.file_per_si
        extra = {f"true_{c}": true[:, i] for i, c in enumerate(cols.columns)}
        extra.update({
            "true_x_mm": ds.tips[:, 0] * 1e3,
            "true_y_mm": ds.tips[:, 1] * 1e3,
            "true_z_mm": ds.tips[:, 2] * 1e3,
            "deflection_um": np.linalg.norm(ds.deflections, axis=1) * 1e6,
        })
        write_probe_csv(csv_path, ds.probes, extra, None if ds.arm is None else cols)
    if truth_path:
        atomic_write_text(truth_path, dumps(ds.truth))
    if artifacts_path:
        atomic_write_text(artifacts_path, dumps(ds.truth["artifacts_input"]))
    if mukca_dir:
        from armcal.calib.io.mukca import write_mukca_unit

        write_mukca_unit(mukca_dir, ProbeData(ds.labels, ds.measured, mcap_path),
                         _socket_pairs(ds, mcap_path))
    return len(ds.labels)


def _scenario_path(name: str) -> str:
    """The file a scenario argument names (a bare name is a built-in scenario)."""
    p = Path(name)
    if not p.is_file() and not p.suffix and (SCENARIO_DIR / f"{p}.toml").exists():
        return str(SCENARIO_DIR / f"{p}.toml")
    return name


def cmd_simulate(args) -> int:
    check_outputs({"SCENARIO": _scenario_path(args.scenario)}, {"--out": args.out})
    s = simulate(args.scenario, args.out, args.seed, workers=args.workers)
    print(f"armcal simulate: {s['scenario']} seed {s['seed']}: {s['n_touches']} touches "
          f"on {', '.join(s['placements'])}; rpy_exact={s['rpy_exact']}; max deflection "
          f"{s['max_deflection_um']:.2f} um; {s['seconds']:.1f} s -> {s['out']}",
          file=sys.stderr)
    return 0


def cmd_export(args) -> int:
    if not (args.csv or args.truth or args.artifacts or args.mukca):
        raise ArmcalError("export: give --csv, --truth, --artifacts and/or --mukca")
    check_outputs({"DATASET": args.dataset}, {"--csv": args.csv, "--truth": args.truth,
                                              "--artifacts": args.artifacts})
    n = export(args.dataset, args.csv, args.truth, args.artifacts, args.mukca)
    wrote = [f"{what} {path}" for what, path in (
        ("probes", args.csv), ("truth", args.truth), ("artifacts", args.artifacts),
        ("MUKCa unit", args.mukca)) if path]
    print(f"armcal export: {args.dataset}: {n} touches -> {', '.join(wrote)}",
          file=sys.stderr)
    return 0
