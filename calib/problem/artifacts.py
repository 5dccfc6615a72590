"""What the probed artifacts are: spheres, calibrated lengths, fixed points.

The artifacts JSON (docs/formats.md)::

    {"spheres": {LABEL: {"radius_mm": r}},
     "lengths": [{"a": LABEL, "b": LABEL, "length_mm": L, "sigma_um": s}],  # sigma optional
     "points": [LABEL, ...],
     "external": [LABEL, ...],                 # optional: instruments measuring the probe
     "articulations": {GROUP: [LABEL, ...]}}   # optional: one sphere in several poses

``articulations`` (an armcal extension) groups sphere labels that are the same physical
sphere touched in different arm articulations (ISO 10360-12 LDia); calibration treats every
label as its own placement.

Sphere radii are those of the sphere on which the probe-ball *centre* lies (artifact radius +
probe-ball radius). A length is between two sphere centres, two fixed points (ball-in-socket
data: the distance between two sockets) or one of each. An ``external`` label names an
instrument (laser tracker, CMM, motion capture) that measured the probe position of each of
its touches in its own frame (the probe CSV's ``meas_*_mm`` columns); its registration to
the arm's base (6 DOF) is solved with the arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import ArmcalError, finite_number
from ..io.jsonfile import read_json

#: largest sphere radius or calibrated length [m] (10 m: beyond any arm)
MAX_SIZE = 10.0


@dataclass(frozen=True)
class ArtifactSet:
    """spheres: {label: radius [m]}; lengths: ((a, b, L [m]), ...); points: (label, ...).

    fit_radius: fit one radius shared by all spheres (the given radii are the start).
    """

    spheres: dict = field(default_factory=dict)
    lengths: tuple = ()
    points: tuple = ()
    fit_radius: bool = False
    source: str = "<artifacts>"
    articulations: dict = field(default_factory=dict)  # {group: [sphere labels]} (LDia)
    externals: tuple = ()  # instrument labels (external measurements)
    length_sigmas: tuple = ()  # per length: its standard deviation [m] or None (empty: none)

    def __post_init__(self):
        for lab, r in self.spheres.items():
            if not (isinstance(r, float | int) and math.isfinite(r) and 0 < r <= MAX_SIZE):
                raise ArmcalError(f"{self.source}: spheres.{lab}.radius_mm must be > 0 and "
                                  f"<= {MAX_SIZE * 1e3:g}")
        for a, b, length in self.lengths:
            for lab in (a, b):
                if lab not in self.spheres and lab not in self.points:
                    raise ArmcalError(
                        f"{self.source}: length {a}-{b}: {lab!r} is not a sphere or point label"
                    )
            if a == b or not (math.isfinite(length) and 0 < length <= MAX_SIZE):
                raise ArmcalError(f"{self.source}: length {a}-{b} must join two artifacts, "
                                  "L > 0")
        if self.length_sigmas and len(self.length_sigmas) != len(self.lengths):
            raise ArmcalError(f"{self.source}: one sigma per length expected")
        for s in self.length_sigmas:
            if s is not None and not (math.isfinite(s) and s > 0):
                raise ArmcalError(f"{self.source}: a length's sigma_um must be > 0")
        clash = set(self.externals) & (set(self.spheres) | set(self.points))
        if clash:
            raise ArmcalError(f"{self.source}: label(s) {sorted(clash)} both external and an "
                              "artifact")
        for g, labs in self.articulations.items():
            bad = [lab for lab in labs if lab not in self.spheres]
            if bad:
                raise ArmcalError(f"{self.source}: articulations.{g}: {bad} are not spheres")
        both = set(self.spheres) & set(self.points)
        if both:
            raise ArmcalError(f"{self.source}: label(s) {sorted(both)} both sphere and point")

    @property
    def labels(self) -> set:
        return set(self.spheres) | set(self.points) | set(self.externals)

    def length_sigma(self, k: int) -> float | None:
        """The standard deviation [m] of length k, None when not given."""
        return self.length_sigmas[k] if self.length_sigmas else None

    @classmethod
    def uniform_spheres(cls, labels, radius_mm: float, fit_radius: bool = False):
        """Every label a sphere of the same probe-centre radius (``--sphere-radius-mm``)."""
        if not (math.isfinite(radius_mm) and radius_mm > 0):
            raise ArmcalError(f"--sphere-radius-mm: expected a radius > 0 mm, got {radius_mm}")
        return cls({lab: radius_mm / 1e3 for lab in labels}, (), (), fit_radius,
                   "--sphere-radius-mm")

    def to_json(self) -> dict:
        lengths = []
        for k, (a, b, L) in enumerate(self.lengths):
            s = self.length_sigma(k)
            lengths.append({"a": a, "b": b, "length_mm": L * 1e3,
                            **({"sigma_um": s * 1e6} if s is not None else {})})
        return {
            "spheres": {k: {"radius_mm": v * 1e3} for k, v in self.spheres.items()},
            "lengths": lengths,
            "points": list(self.points),
            **({"external": list(self.externals)} if self.externals else {}),
            **({"articulations": self.articulations} if self.articulations else {}),
        }


def artifacts_from_dict(d, source: str, fit_radius: bool = False) -> ArtifactSet:
    if not isinstance(d, dict):
        raise ArmcalError(f"{source}: expected a JSON object with spheres/lengths/points")
    unknown = set(d) - {"spheres", "lengths", "points", "articulations", "external"}
    if unknown:
        raise ArmcalError(f"{source}: unknown key(s) {sorted(unknown)}; "
                          "expected spheres, lengths, points, external, articulations")
    spheres = {}
    sp = d.get("spheres", {})
    if not isinstance(sp, dict):
        raise ArmcalError(f"{source}: 'spheres' must be an object {{LABEL: {{radius_mm: r}}}}")
    for lab, obj in sp.items():
        if not isinstance(obj, dict) or "radius_mm" not in obj:
            raise ArmcalError(f"{source}: spheres.{lab}: expected {{\"radius_mm\": r}}")
        spheres[lab] = finite_number(obj["radius_mm"], f"{source}: spheres.{lab}.radius_mm") / 1e3
    lengths, sigmas = [], []
    ls = d.get("lengths", [])
    if not isinstance(ls, list):
        raise ArmcalError(f"{source}: 'lengths' must be a list")
    for i, obj in enumerate(ls):
        if not isinstance(obj, dict) or not {"a", "b", "length_mm"} <= set(obj) or \
                set(obj) - {"a", "b", "length_mm", "sigma_um"}:
            raise ArmcalError(f"{source}: lengths[{i}]: expected {{a, b, length_mm}} and "
                              "optionally sigma_um")
        lengths.append((str(obj["a"]), str(obj["b"]),
                        finite_number(obj["length_mm"], f"{source}: lengths[{i}].length_mm") / 1e3))
        sigmas.append(finite_number(obj["sigma_um"], f"{source}: lengths[{i}].sigma_um") * 1e-6
                      if "sigma_um" in obj else None)
    pts = d.get("points", [])
    if not isinstance(pts, list) or not all(isinstance(p, str) for p in pts):
        raise ArmcalError(f"{source}: 'points' must be a list of labels")
    ext = d.get("external", [])
    if not isinstance(ext, list) or not all(isinstance(p, str) for p in ext):
        raise ArmcalError(f"{source}: 'external' must be a list of instrument labels")
    if not spheres and not pts and not ext:
        raise ArmcalError(f"{source}: no spheres, points or external measurements: nothing "
                          "to calibrate against")
    arts = d.get("articulations", {})
    if not isinstance(arts, dict) or not all(
            isinstance(v, list) and all(isinstance(x, str) for x in v) for v in arts.values()):
        raise ArmcalError(f"{source}: 'articulations' must be {{GROUP: [sphere labels]}}")
    return ArtifactSet(spheres, tuple(lengths), tuple(pts), fit_radius, source, dict(arts),
                       tuple(ext), tuple(sigmas) if any(s is not None for s in sigmas) else ())


def read_artifacts(path, fit_radius: bool = False) -> ArtifactSet:
    return artifacts_from_dict(read_json(path), str(path), fit_radius)
