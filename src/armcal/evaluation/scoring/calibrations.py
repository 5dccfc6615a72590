"""``DIR/calibrations/<case_id>.json``: the calibration file of every case of a suite run.

The same file ``armcal calibrate`` writes (``docs/formats.md``, "Calibration file"):
parameters, artifacts, fit, covariance, frame, identifiability and the point uncertainty,
so any case can be certified (``armcal certificate``), predicted (``armcal predict``) or
exported (``armcal export-model``). Written atomically by the case's worker; the run's
checksums.jsonl vouches for it (``docs/integrity.md``); a resumed run keeps the files of the
cases it does not run again. Its provenance names the dataset and the case, never the run's
folder (results must not depend on where the run was written).
"""

from __future__ import annotations

from pathlib import Path

from armcal.calib.errors import ArmcalError

FOLDER = "calibrations"


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("armcal")
    except metadata.PackageNotFoundError:  # pragma: no cover - not installed
        return "0+unknown"


def calibration_path(directory, case_id: str) -> Path:
    """``DIR/calibrations/<case_id>.json``."""
    if not case_id or "/" in case_id or case_id.startswith("."):
        raise ArmcalError(f"case id {case_id!r}: not usable as a file name")
    return Path(directory) / FOLDER / f"{case_id}.json"


def write_case_calibration(directory, case, res, problem, dataset_name: str) -> Path:
    """Write the calibration of ``case`` (its result ``res`` of ``problem``, solved) into
    the run folder ``directory``; returns the path."""
    from armcal.calib.analysis.summary import calibration_from_result
    from armcal.calib.io.calibration import write_calibration
    from armcal.models import joint_ranges

    arm = problem.model.base.arm
    ranges = joint_ranges() if arm is None else arm.ranges
    prov = {"armcal_version": _version(), "input": dataset_name, "case_id": case.case_id,
            "suite_case": case.head(), "nominal": "the suite's nominal for the model"}
    cal = calibration_from_result(res, problem, ranges, prov,
                                  loss=case.calibrate.get("loss", "linear"))
    path = calibration_path(directory, case.case_id)
    write_calibration(path, cal)
    return path
