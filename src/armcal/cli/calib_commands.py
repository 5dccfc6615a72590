"""`armcal calibrate | predict | identify`: files in, files out, through calib."""

from __future__ import annotations

import datetime as _dt
import math
import sys
import time
from pathlib import Path

import numpy as np

from armcal import __version__
from armcal.calib import get_model
from armcal.calib.analysis.identify import analyse
from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import file_sha256
from armcal.calib.io.calibration import Calibration, read_calibration, write_calibration
from armcal.calib.io.data import ProbeData
from armcal.calib.io.probes import read_probe_csv
from armcal.calib.kinematics.parameters import select
from armcal.calib.problem.artifacts import ArtifactSet, read_artifacts
from armcal.calib.problem.residuals import Problem
from armcal.calib.solvers.calibrators import calibrate
from armcal.calib.solvers.lm import LOSSES
from armcal.calib.solvers.result import CalibrationResult
from armcal.calib.units import ARCSEC
from armcal.cli.arms import arm_of
from armcal.cli.checks import check_outputs
from armcal.models import joint_ranges, nominal_parameters


def load_probes(path: str, arm=None) -> ProbeData:
    """Probe CSV (the joint columns of ``arm``, default the 1P3R arm's) or MCAP dataset
    (measured joints; a dataset of an arm file needs that arm as ``arm``)."""
    p = Path(path)
    if not p.exists():
        raise ArmcalError(f"{path}: no such file")
    if p.suffix.lower() == ".mcap":
        from armcal.sim.dataset import read_dataset

        ds = read_dataset(path)
        rec = ds.arm
        if (rec is None) != (arm is None):
            raise ArmcalError(f"{path}: a dataset of the simulated 1P3R arm needs no --arm"
                              if rec is None else
                              f"{path}: a dataset of the arm {rec.get('name')!r}: give --arm "
                              f"{rec.get('source')} (and --tool-link {rec.get('tool_link')})")
        if arm is not None and (rec.get("sha256") != arm.sha256
                                or tuple(rec["columns"]) != arm.columns):
            raise ArmcalError(f"{path}: simulated with the arm {rec.get('name')!r} "
                              f"({rec.get('source')}), not with --arm {arm.source}")
        return ds.probes
    return read_probe_csv(path, arm)


def arm_ranges(arm) -> np.ndarray:
    """Joint ranges (n, 2) SI of ``arm`` (None: the paper arm's)."""
    return joint_ranges() if arm is None else arm.ranges


def artifact_set(args, data: ProbeData) -> ArtifactSet:
    if args.sphere_radius_mm is None and args.artifacts is None and \
            str(args.probes).lower().endswith(".mcap"):
        from armcal.calib.problem.artifacts import artifacts_from_dict
        from armcal.sim.dataset import read_dataset

        # a simulated dataset knows what was probed
        return artifacts_from_dict(read_dataset(args.probes).truth["artifacts_input"],
                                   f"{args.probes}: truth artifacts", args.fit_radius)
    if (args.sphere_radius_mm is None) == (args.artifacts is None):
        raise ArmcalError("give exactly one of --sphere-radius-mm R or --artifacts ARTIFACTS.json")
    if args.artifacts is not None:
        return read_artifacts(args.artifacts, fit_radius=args.fit_radius)
    return ArtifactSet.uniform_spheres(data.label_names(), args.sphere_radius_mm,
                                       args.fit_radius)


def nominal_for(model_name: str, nominal_path: str | None, probe_force_n=None,
                probes: str | None = None, arm=None):
    """(model with its loads, start parameters, source) for a model spec: a calibration file
    of any model (geometry converted if needed, terms copied by name, its ``loads``) or the
    paper arm (Table 1 and its mass model). A compliance term needs the probe force:
    ``--probe-force-n``, else the file's ``loads.probe_force_n``, else an MCAP dataset's."""
    from armcal.calib.problem.start import start_parameters

    model = get_model(model_name, arm)
    cal = read_calibration(nominal_path, arm) if nominal_path is not None else None
    base_default = (nominal_parameters(model.base.name) if arm is None
                    else model.base.nominal_params)
    x, rms = start_parameters(model, cal, base_default, arm_ranges(arm))
    if cal is not None and rms > 1e-6:
        print(f"armcal: warning: {model.base.name} reproduces the {cal.model.base.name} "
              f"nominal of {nominal_path} only to {rms * 1e6:.3g} um RMS", file=sys.stderr)
    paper = "paper Table 1 (models/data/paper_arm.toml)"
    source = ((paper if arm is None else f"{arm.source} (nominal)") if cal is None else
              str(nominal_path) + ("" if cal.model.base.name == model.base.name else
                                   f" ({cal.model.base.name} converted to {model.base.name})"))
    loads = cal.loads if cal is not None else None
    if model.compliance and loads is None and arm is not None:
        from armcal.calib.terms.loads import loads_of_arm

        loads = loads_of_arm(arm)
        source += f"; loads: the link masses of {arm.source}"
    elif model.compliance and loads is None:
        from armcal.models.loads import nominal_loads  # MuJoCo: imported only when needed

        loads = nominal_loads()
        source += "; loads: the paper arm's mass model (models/loads.py)"
    if loads is not None and probe_force_n is not None:
        if not (math.isfinite(probe_force_n) and probe_force_n >= 0):
            raise ArmcalError(f"--probe-force-n: expected a force >= 0 N, got {probe_force_n}")
        loads = loads.with_probe_force(probe_force_n)
    elif model.compliance and (cal is None or cal.loads is None):
        if probes is None or not str(probes).lower().endswith(".mcap"):
            raise ArmcalError(f"model {model.name}: the compliance term needs the probe's "
                              "trigger force: give --probe-force-n F (0 for none) or a "
                              "--nominal whose loads carry probe_force_n")
        from armcal.sim.dataset import read_dataset

        force = read_dataset(probes).scenario["probe"]["force_n"]  # what the user probed with
        loads = loads.with_probe_force(force)
    return model.with_loads(loads), x, source, loads


def free_mask(model, free: str | None, fix: str | None) -> np.ndarray:
    if free is not None and fix is not None:
        raise ArmcalError("give at most one of --free and --fix")
    if free is not None:
        return select(model.parameters, free)
    return ~select(model.parameters, fix)


def build_problem(args) -> tuple[Problem, ProbeData, str]:
    arm = args.arm_description = arm_of(args, quiet=False)
    data = load_probes(args.probes, arm)
    arts = artifact_set(args, data)
    model, x0, source, loads = nominal_for(args.model, args.nominal,
                                           getattr(args, "probe_force_n", None), args.probes,
                                           arm)
    args.loads = loads
    free = free_mask(model, args.free, args.fix)
    joint_sigma = _noise(args, "encoder_noise_arcsec", arm)
    return Problem(model, data, arts, x0, free, joint_sigma=joint_sigma), data, source


def _noise(args, option: str, arm=None) -> np.ndarray | None:
    """Reading noise (n_joints,) ([m] prismatic, [rad] revolute; the 1P3R arm: d0, theta)
    from ``--<option>`` (angles) and --scale-noise-um (prismatic joints)."""
    if not getattr(args, option, None):
        return None
    a = getattr(args, option) * ARCSEC
    kinds = ("prismatic", "revolute", "revolute", "revolute") if arm is None else \
        arm.joint_kinds
    return np.array([args.scale_noise_um * 1e-6 if k == "prismatic" else a for k in kinds])


def diagnostic_noise(args) -> tuple[np.ndarray | None, str]:
    """(reading noise (n_joints,) or None, where it came from) for the diagnostics and the
    floor: --reading-noise-arcsec, else --encoder-noise-arcsec, else an MCAP dataset's
    encoders."""
    arm = getattr(args, "arm_description", None)
    sigma = _noise(args, "reading_noise_arcsec", arm)
    if sigma is not None:
        return sigma, "--reading-noise-arcsec"
    if args.encoder_noise_arcsec:
        return _noise(args, "encoder_noise_arcsec", arm), "--encoder-noise-arcsec"
    if str(args.probes).lower().endswith(".mcap") and getattr(args, "noise_um", None) is None:
        from armcal.evaluation.scoring.heldout import reading_sigma_of
        from armcal.sim.dataset import read_dataset

        return reading_sigma_of(read_dataset(args.probes).scenario_config()), \
            "the dataset's encoders"
    return None, "not stated"


def run_diagnostics(args, problem: Problem, u: np.ndarray, method: str = "lm",
                    options: dict | None = None):
    """The fit's diagnostics (``--diagnostics``), or None when off."""
    from armcal.calib.analysis.diagnostics import diagnose

    if args.diagnostics == "off":
        return None
    sigma, _ = diagnostic_noise(args)
    refit = None
    if args.diagnostics == "exact":
        def refit(sub, u0):
            return calibrate(sub, method, u0, seed=getattr(args, "seed", 0),
                             **(options or {})).u
    return diagnose(problem, u, sigma, refit=refit,
                    level=getattr(args, "diagnostics_level", 0.05))


def diagnostics_json(args, diag) -> dict:
    """The calibration file's ``diagnostics`` object."""
    return {**diag.to_json(), "noise_source": diagnostic_noise(args)[1]}


def print_warnings(diag) -> None:
    for w in diag.warnings:
        print(f"warning: {w}", file=sys.stderr)


def result_to_calibration(res: CalibrationResult, problem: Problem, args, nominal_src: str,
                          extra_fit: dict | None = None) -> Calibration:
    from armcal.calib.analysis.summary import calibration_from_result

    prov = {
        "armcal_version": __version__,
        "input": str(args.probes),
        "input_sha256": file_sha256(args.probes),
        "command": " ".join(sys.argv),
        "nominal": nominal_src,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
    if getattr(args, "artifacts", None):
        prov["artifacts"] = str(args.artifacts)
        prov["artifacts_sha256"] = file_sha256(args.artifacts)
    ranges = arm_ranges(getattr(args, "arm_description", None))
    return calibration_from_result(res, problem, ranges, prov,
                                   loss=getattr(args, "loss", "linear"),
                                   loads=getattr(args, "loads", None), extra_fit=extra_fit)


def parse_options(items: list[str]) -> dict:
    """``KEY=VALUE`` strings -> dict; VALUE is parsed as JSON when it is JSON."""
    import json

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ArmcalError(f"--option {item!r}: expected KEY=VALUE")
        try:
            out[key.strip()] = json.loads(value)
        except RecursionError:
            raise ArmcalError(f"--option {key.strip()}: value nested too deeply") from None
        except ValueError:
            out[key.strip()] = value
    return out


def cmd_calibrate(args) -> int:
    if args.loss not in LOSSES:
        raise ArmcalError(f"--loss: expected one of {', '.join(LOSSES)}, got {args.loss!r}")
    check_outputs({"PROBES": args.probes, "--artifacts": args.artifacts,
                   "--nominal": args.nominal, "--arm": args.arm}, {"--out": args.out})
    problem, data, nominal_src = build_problem(args)
    started = time.perf_counter()
    verbose = not args.quiet

    def progress(h):
        if verbose and (h["iteration"] % max(1, args.progress_every) == 0):
            print(f"  iteration {h['iteration']:5d}  f = {h['rms_um']:.4f} um", file=sys.stderr)

    options = parse_options(args.option)
    if args.max_iterations is not None:
        options["max_iterations"] = args.max_iterations
    if args.loss != "linear":
        options["loss"] = args.loss
        options["f_scale"] = args.loss_scale_um * 1e-6
    extra = None
    if getattr(args, "weights", "unit") == "per-artifact":
        from armcal.calib.solvers.variance import calibrate_per_artifact

        res, sigmas, outer = calibrate_per_artifact(problem, args.method, seed=args.seed,
                                                    callback=progress, **options)
        problem = res.problem
        extra = {"weights": "per-artifact", "variance_iterations": outer,
                 "artifact_sigma_um": {k: v * 1e6 for k, v in sigmas.items()}}
    else:
        res = calibrate(problem, args.method, seed=args.seed, callback=progress, **options)
    cal = result_to_calibration(res, problem, args, nominal_src, extra)
    diag = run_diagnostics(args, problem, res.u, args.method, options)
    if diag is not None:
        cal.extra["diagnostics"] = diagnostics_json(args, diag)
    write_calibration(args.out, cal)
    if verbose:
        what = f"{len(problem.sphere_labels)} spheres"
        if problem.point_labels or problem.external_labels:
            what += (f", {len(problem.point_labels)} fixed points, "
                     f"{len(problem.length_values)} lengths, {len(problem.external_labels)} "
                     "external instruments")
        how = "converged" if res.converged else f"NOT converged: {res.fit_status}"
        print(f"armcal calibrate: {problem.model.name}/{res.method} on {len(data)} touches, "
              f"{what}: f = {res.rms_um:.4f} um "
              f"({how}, {res.iterations} iterations, "
              f"{time.perf_counter() - started:.2f} s); rank {res.rank}/{res.n_unknowns}"
              f" -> {args.out}", file=sys.stderr)
    if not res.converged:
        print(f"armcal calibrate: warning: the fit did not converge ({res.fit_status}: "
              f"{res.message}); its parameters are those of an unfinished fit (raise "
              "--max-iterations, or see docs/calibration.md, 'Why a fit stopped')",
              file=sys.stderr)
    if verbose:
        if problem.model.base.name == "dh" and res.status == "max_iterations" and \
                problem.model.arm is None:
            print("armcal calibrate: note: DH is singular where consecutive axes are parallel "
                  "(joints 1-2 of this arm; the column and joint 1 are coaxial): a small tilt "
                  "needs a huge d, so the fit crawls. `--model mdh` (Hayati) or `rpy` do not "
                  "have this problem.", file=sys.stderr)
        for line in calibration_lines(cal):
            print(f"armcal calibrate: {line}", file=sys.stderr)
        if diag is not None:
            print_warnings(diag)
    return 0


def calibration_lines(cal: Calibration) -> list[str]:
    """What a calibration determines, in lines: the point uncertainty over the workspace,
    the frame of its tips, the identifiable combinations (never per-parameter sigmas)."""
    out = []
    pu = cal.extra.get("point_uncertainty_um")
    frame = cal.extra.get("frame", {})
    if pu:
        rn = pu["reading_noise"]
        noise = ", ".join(f"{rn[k]:.3g} {u}" for k, u in (("revolute_arcsec", "arcsec"),
                                                         ("prismatic_um", "um")) if k in rn)
        out.append(f"point uncertainty over the workspace: rms {pu['rms']:.3g} um, p95 "
                   f"{pu['p95']:.3g} um (calibration {pu['parameters_rms']:.3g} um rms, "
                   f"reading noise {noise}, {rn['source']})")
    if frame:
        out.append(f"tips are in the calibration frame, defined up to "
                   f"{frame['defined_up_to']}; uncertainties are "
                   f"{frame['uncertainty'].split(':')[0]} (docs/calibration.md, 'The "
                   "calibration frame')")
    ident = cal.extra.get("identifiability", {})
    if ident.get("combinations") is not None and ident["rank"] < ident["n_unknowns"]:
        n_free = len(cal.fit.get("free", [])) or cal.model.n_params
        out.append(f"the data determine {len(ident['combinations'])} combinations of the "
                   f"{n_free} free parameters (a parameter's own sigma means nothing where "
                   f"it is not identifiable); {ident['n_unknowns'] - ident['rank']} "
                   "direction(s) held at nominal: `armcal identify` lists them")
    return out


def identify_combinations(problem: Problem, joint_sigma, touch_sigma):
    """The identifiable combinations at the start values, with their sigmas from the given
    noise (zeros without one); None for a problem too large for the dense analysis."""
    from armcal.calib.analysis.combinations import identifiable_combinations
    from armcal.calib.analysis.floor import param_covariance
    from armcal.calib.problem.linearise import ANALYSE_BLOCK_MIN_UNKNOWNS

    if problem.n_unknowns >= ANALYSE_BLOCK_MIN_UNKNOWNS:
        return None
    u = problem.initial()
    cov = np.zeros((problem.model.n_params,) * 2)
    if joint_sigma is not None or touch_sigma is not None:
        idx = np.flatnonzero(problem.free)
        cov[np.ix_(idx, idx)] = param_covariance(problem, u, joint_sigma, touch_sigma)
    return identifiable_combinations(problem, u, cov)


def _floor_inputs(args, problem: Problem):
    """(reading noise (4,) or None, where it came from, evaluation joints, their name)."""
    from armcal.calib.analysis.floor import WORKSPACE_POINTS, WORKSPACE_SEED, workspace_joints

    arm = getattr(args, "arm_description", None)
    sigma, source = diagnostic_noise(args)
    if args.floor_at == "touches":
        return sigma, source, problem.data.joints, "touches"
    q = workspace_joints(arm_ranges(arm), WORKSPACE_POINTS,
                         np.random.default_rng(WORKSPACE_SEED))
    return sigma, source, q, "workspace"


def cmd_identify(args) -> int:
    import json

    problem, data, _ = build_problem(args)
    sigma = None if args.noise_um is None else args.noise_um * 1e-6
    joint_sigma, source, q, at = _floor_inputs(args, problem)
    if sigma is not None and joint_sigma is not None:
        raise ArmcalError(f"--noise-um and {source}: give one noise model for the floor")
    rep = analyse(problem, touch_sigma=sigma, joint_sigma=joint_sigma, eval_joints=q,
                  floor_at=at)
    diag = None
    if args.diagnostics != "off":  # the diagnostics need a fit: the default LM
        diag = run_diagnostics(args, problem, calibrate(problem, "lm").u)
    combos = identify_combinations(problem, joint_sigma, sigma)
    if args.json:
        d = rep.to_json()
        d.setdefault("floor_at", at)  # reported even when no noise gives a floor
        if combos is not None:
            d["combinations"] = [c.to_json() for c in combos]
        if diag is not None:
            d["diagnostics"] = diagnostics_json(args, diag)
        sys.stdout.write(json.dumps(d, indent=1) + "\n")
        return 0
    print(f"model {problem.model.name}: {problem.n_residuals} residuals, "
          f"{rep.n_unknowns} unknowns, rank {rep.rank}")
    print(f"condition number (retained) {rep.condition_number:.4g}; "
          + ", ".join(f"{k} {v:.4g}" for k, v in rep.observability.items()))
    print("structurally zero columns: " + (", ".join(rep.structurally_zero) or "none"))
    print(f"base (identifiable) set ({len(rep.base)}): " + ", ".join(rep.base))
    print(f"not in the base set ({len(rep.unidentifiable)}): "
          + ", ".join(rep.unidentifiable))
    for d in rep.null_directions:
        print("  null direction: " + d)
    if combos is not None:
        known = sigma is not None or joint_sigma is not None
        print(f"identifiable combinations ({len(combos)}; what the data determine, where a "
              "parameter alone is not identifiable" + ("" if known else "; sigma needs a "
                                                       "noise: --reading-noise-arcsec") + "):")
        for c in combos:
            print(f"  {c.expression()}" + (f": sigma {c.sigma:.3g} {c.unit}" if known else ""))
    if rep.floor is not None:
        f = rep.floor
        reading = ("reading term not computed (needs the reading noise: "
                   "--reading-noise-arcsec)" if f.reading_um is None
                   else f"reading {f.reading_um:.4g} um")
        where = "touched" if f.at == "touches" else f.at
        print(f"floor at {f.n_points} {where} configurations: {f.total_um:.4g} um RMS "
              f"(parameter {f.param_um:.4g} um, {reading}; noise: "
              f"{source if joint_sigma is not None else 'per-residual sigma'}; "
              "docs/calibration.md, 'The floor')")
    if diag is not None:
        print(f"diagnostics of an lm fit ({diag.mode} leave-one-artifact-out, level "
              f"{diag.level:g} per family; docs/calibration.md, 'Model adequacy'): "
              + ("no warning" if not diag.warnings else f"{len(diag.warnings)} warning(s)"))
        for w in diag.warnings:
            print(f"warning: {w}")
    return 0
