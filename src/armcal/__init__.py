"""armcal: simulation-and-validation harness for the calibration of 1P3R articulated arms.

Packages (data flows one way; see docs/architecture.md)::

    armcal.scenarios   scenario schema (leaf) and the built-in scenario and suite files
    armcal.calib       kinematic models, residuals, calibrators, identifiability (pure math)
    armcal.models      the arm and artifacts as data -> mujoco.MjSpec
    armcal.sim         probing simulators and datasets (MCAP)
    armcal.evaluation  suites, runner, scoring against truth, ISO figures, reports, the paper
    armcal.cli         the `armcal` command (the one place that parses arguments and prints)
"""

from __future__ import annotations


def __getattr__(name: str):
    """``armcal.__version__``, read from the installed metadata on first use (importing
    ``importlib.metadata`` costs ~0.1 s of every command's start-up otherwise)."""
    if name != "__version__":
        raise AttributeError(f"module 'armcal' has no attribute {name!r}")
    from importlib import metadata

    try:
        version = metadata.version("armcal")
    except metadata.PackageNotFoundError:  # pragma: no cover - not installed
        version = "0+unknown"
    globals()["__version__"] = version
    return version
