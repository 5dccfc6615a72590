"""``SPEC.toml``: the maximum permissible errors (MPE) a certificate decides conformance
against (``docs/formats.md``, "Specification file").

::

    name = "ACME arm, class 2"   # optional, printed on the certificate
    coverage_factor = 2          # optional: k of the expanded uncertainty U = k u (1..3)
    [mpe_um]                     # at least one; each a number > 0 [um]
    psize = 10                   # |PSize| (ISO 10360-12 PSize.Sph.1x25)
    pform = 15                   # PForm
    euni = 25                    # the largest |length error| (ball bar)
    ldia = 20                    # LDia (one sphere in 5 articulations)
    spat_2sigma = 12             # single-point articulation 2 sigma (ASME B89.4.22)
    spat_max = 20                # single-point articulation delta_max
    point_p95 = 30               # the predicted point uncertainty's p95 (no measurement: no
                                 # guard band)

Any other key, a value that is not a positive finite number, or an empty ``[mpe_um]`` is
refused with one line naming the file and the field.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass

from armcal.calib.errors import ArmcalError
from armcal.calib.io.inputs import read_text

#: the figures a specification may bound, with what they are (the certificate's labels)
FIGURES = {
    "psize": "PSize: size error of the 25-point sphere (ISO 10360-12)",
    "pform": "PForm: form error of the 25-point sphere (ISO 10360-12)",
    "euni": "largest length error of the ball bar (ISO 10360-12 EUni-style)",
    "ldia": "LDia: one sphere in 5 articulations (ISO 10360-12)",
    "spat_2sigma": "single-point articulation, 2 sigma (ASME B89.4.22)",
    "spat_max": "single-point articulation, largest deviation (ASME B89.4.22)",
    "point_p95": "predicted point uncertainty over the workspace, p95",
}
TOP_KEYS = {"name", "coverage_factor", "mpe_um"}
DEFAULT_K = 2.0


@dataclass(frozen=True)
class Spec:
    """A specification: ``mpe_um`` {figure: MPE [um]}, the coverage factor ``k``."""

    name: str
    mpe_um: dict
    k: float
    source: str


def _positive(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0


def spec_from_dict(d: dict, source: str) -> Spec:
    """Check a parsed SPEC.toml (module docstring); ArmcalError naming the field."""
    unknown = sorted(set(d) - TOP_KEYS)
    if unknown:
        raise ArmcalError(f"{source}: unknown key {unknown[0]!r}: expected {sorted(TOP_KEYS)}")
    name = d.get("name", "")
    if not isinstance(name, str):
        raise ArmcalError(f"{source}: name: expected a string")
    k = d.get("coverage_factor", DEFAULT_K)
    if not _positive(k) or not 1.0 <= k <= 3.0:
        raise ArmcalError(f"{source}: coverage_factor: expected a number from 1 to 3, got {k!r}")
    mpe = d.get("mpe_um")
    if not isinstance(mpe, dict) or not mpe:
        raise ArmcalError(f"{source}: [mpe_um]: expected a table with at least one of "
                          f"{', '.join(FIGURES)}")
    for key, v in mpe.items():
        if key not in FIGURES:
            raise ArmcalError(f"{source}: mpe_um.{key}: unknown figure; expected one of "
                              f"{', '.join(FIGURES)}")
        if not _positive(v):
            raise ArmcalError(f"{source}: mpe_um.{key}: expected a number > 0 [um], got {v!r}")
    return Spec(name, {k2: float(v) for k2, v in mpe.items()}, float(k), source)


def read_spec(path) -> Spec:
    """Read and check SPEC.toml."""
    text = read_text(path, "TOML")
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ArmcalError(f"{path}: not valid TOML: {e}") from None
    return spec_from_dict(d, str(path))
