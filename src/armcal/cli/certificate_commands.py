"""`armcal certificate CAL.json --out CERT.html [--json CERT.json] [--mpe SPEC.toml]
[--iso PROBES [--iso-artifacts A.json]]` (docs/certificate.md)."""

from __future__ import annotations

import datetime as _dt
import sys
from pathlib import Path

from armcal import __version__
from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import atomic_write_text, file_sha256
from armcal.calib.io.calibration import read_calibration
from armcal.calib.io.jsonfile import dumps

from .checks import check_outputs


def iso_artifacts_path(probes: str) -> str:
    """The artifacts file next to ISO test touches: ``KEY.iso.csv`` -> ``KEY.iso-artifacts
    .json`` (what a suite run writes), else ``X.csv`` -> ``X.artifacts.json``."""
    p = Path(probes)
    stem = p.name[: -len(p.suffix)] if p.suffix else p.name
    return str(p.with_name(stem + ("-artifacts.json" if stem.endswith(".iso") else
                                   ".artifacts.json")))


def _iso(args, cal, arm, k: float):
    from types import SimpleNamespace

    from armcal.evaluation.certificate.iso_uncertainty import iso_with_uncertainty

    from .calib_commands import artifact_set, load_probes

    arts_path = args.iso_artifacts
    if arts_path is None and not str(args.iso).lower().endswith(".mcap"):
        arts_path = iso_artifacts_path(args.iso)  # an MCAP dataset records its artifacts
        if not Path(arts_path).is_file():
            raise ArmcalError(f"{args.iso}: no artifacts file {arts_path}: give "
                              "--iso-artifacts A.json")
    data = load_probes(args.iso, arm)
    arts = artifact_set(SimpleNamespace(probes=args.iso, artifacts=arts_path,
                                        sphere_radius_mm=None, fit_radius=False), data)
    unknown = [lab for lab in data.label_names() if lab not in arts.labels]
    if unknown:
        raise ArmcalError(f"{args.iso}: label(s) {unknown} not described in {arts.source}")
    return iso_with_uncertainty(cal, data, arts, k)


def cmd_certificate(args) -> int:
    from armcal.evaluation.certificate.content import build_certificate
    from armcal.evaluation.certificate.page import render_certificate
    from armcal.evaluation.certificate.spec import DEFAULT_K, read_spec

    from .arms import arm_for_calibration

    check_outputs({"CAL.json": args.calibration, "--mpe": args.mpe, "--iso": args.iso,
                   "--iso-artifacts": args.iso_artifacts, "--arm": args.arm},
                  {"--out": args.out, "--json": args.json})
    arm = arm_for_calibration(args, args.calibration)
    cal = read_calibration(args.calibration, arm)
    spec = read_spec(args.mpe) if args.mpe else None
    iso = _iso(args, cal, arm, spec.k if spec else DEFAULT_K) if args.iso else None
    created = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    cert = build_certificate(cal, {"file": str(args.calibration),
                                   "sha256": file_sha256(args.calibration)},
                             iso, spec, created, __version__)
    atomic_write_text(args.out, render_certificate(cert))
    if args.json:
        atomic_write_text(args.json, dumps(cert))
    pu, d = cert["point_uncertainty_um"], cert["decision"]
    decision = d if isinstance(d, str) else d["overall"]
    for w in cert["warnings"]:
        print(f"armcal certificate: WARNING: {w}", file=sys.stderr)
    print(f"armcal certificate: {args.calibration}: point uncertainty over the workspace rms "
          f"{pu['rms']:.3g} um, p95 {pu['p95']:.3g} um; decision: {decision} -> {args.out}",
          file=sys.stderr)
    return 0
