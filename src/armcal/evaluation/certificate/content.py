"""What a certificate says (``CERT.json``, ``docs/certificate.md``): the arm, the data, the
model, the fit and its convergence, identifiability, the predicted point uncertainty over
the arm's workspace, the ISO figures with their expanded uncertainty and the conformance
decision (ISO 14253-1) -- all read from the calibration file or computed here, nothing
typed in."""

from __future__ import annotations

from armcal.calib.errors import ArmcalError

from .decision import NO_SPEC, decide

SCHEMA_VERSION = 1
#: fit statuses that mean the fit converged (``calib.solvers``)
CONVERGED = ("converged", "target_reached")


def _arm(cal) -> dict:
    arm = cal.model.base.arm
    if arm is None:
        return {"name": "1P3R paper arm (built-in)", "source": "built-in", "joints":
                list(cal.model.joint_kinds)}
    return {**arm.identity(), "joints": list(cal.model.joint_kinds)}


def _data(cal) -> dict:
    prov = cal.provenance
    arts = ([{"label": k, "kind": "sphere", "radius_mm": cal.radii[k] * 1e3}
             for k in sorted(cal.centres)] +
            [{"label": k, "kind": "fixed point"} for k in sorted(cal.points)] +
            [{"label": k, "kind": "external instrument"} for k in sorted(cal.registrations)])
    return {"input": prov.get("input"), "input_sha256": prov.get("input_sha256"),
            "artifacts_file": prov.get("artifacts"), "n_touches": cal.fit.get("n_touches"),
            "artifacts": arts}


def _model(cal) -> dict:
    m = cal.model
    free = cal.fit.get("free") or list(m.names)
    return {"name": m.name, "n_parameters": int(m.n_params), "n_free": len(free),
            "terms": [t if isinstance(t, str) else getattr(t, "name", str(t))
                      for t in (m.terms or [])]}


def _fit(cal) -> dict:
    f = cal.fit
    status = f.get("status")
    converged = f["converged"] if isinstance(f.get("converged"), bool) else status in CONVERGED
    return {"method": f.get("method"), "status": status, "fit_status": f.get("fit_status"),
            "converged": converged, "message": f.get("message"), "rms_um": f.get("rms_um"),
            "iterations": f.get("iterations"), "rank": f.get("rank"),
            "n_unknowns": f.get("n_unknowns"), "loss": f.get("loss")}


def _warnings(cert: dict) -> list[str]:
    out = []
    fit = cert["fit"]
    if not fit["converged"]:
        out.append(f"THE FIT DID NOT CONVERGE (status {fit['status']!r}: {fit['message']}): "
                   "the parameters, and every figure below, are not those of a minimum")
    if (cert["frame"] or {}).get("undetermined_workspace_motions", 0):
        out.append("the data leave part of the arm's shape over the workspace undetermined "
                   "(beyond a rigid motion): the point uncertainty does not include it")
    return out


def build_certificate(cal, calibration: dict, iso: dict | None, spec, created: str,
                      version: str) -> dict:
    """The certificate of ``cal`` (a read calibration file; ``calibration`` {"file",
    "sha256"}), with ``iso`` (:func:`iso_with_uncertainty`'s output, or None) and ``spec``
    (:class:`Spec` or None)."""
    pu = cal.extra.get("point_uncertainty_um")
    if not isinstance(pu, dict) or not {"rms", "p95"} <= set(pu):
        raise ArmcalError(f"{calibration['file']}: no point_uncertainty_um (a calibration "
                          "written without a covariance, or by an older armcal): calibrate "
                          "again with armcal calibrate")
    cert = {"schema": "armcal-certificate", "schema_version": SCHEMA_VERSION,
            "created": created, "armcal_version": version, "calibration": calibration,
            "arm": _arm(cal), "data": _data(cal), "model": _model(cal), "fit": _fit(cal),
            "frame": cal.extra.get("frame"), "identifiability": cal.extra.get("identifiability"),
            "point_uncertainty_um": pu, "iso": None}
    figures = {"point_p95": (pu["p95"], 0.0)}
    if iso is not None:
        cert["iso"] = {k: v for k, v in iso.items() if k != "details"}
        cert["iso"]["skipped"] = iso["details"]["skipped"]
        figures.update({k: (v["value_um"], v["U_um"]) for k, v in iso["figures"].items()})
    cert["decision"] = decide(figures, spec)
    if cert["decision"] != NO_SPEC and not cert["fit"]["converged"]:
        cert["decision"]["note"] = "the fit did not converge: the decision is not reliable"
    cert["warnings"] = _warnings(cert)
    return cert
