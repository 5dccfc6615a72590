"""The known loads of an elastostatic model: the arm's mass model, gravity, the probing force.

These are *inputs* of a calibration (a real arm's data sheet or CAD; in suites the nominal
arm's values), carried in the calibration file's ``"loads"`` object::

    "loads": {"mass_kg": [m0, m1, m2, m3],
              "com_mm": [[x, y, z], ... 4 links],     # at q = 0, base frame
              "gravity_m_s2": [gx, gy, gz],           # base frame
              "probe_force_n": F}                     # trigger force magnitude

Link j is the rigid body moved by joint j (link 0: the column carriage; links 1..3: the arm's
links, link 3 carrying the probe). The centre of mass is given with the arm at q = 0 (all
joint readings zero) in the base frame of the calibration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ArmcalError

N_LINKS = 4


@dataclass(frozen=True)
class Loads:
    """mass (4,) [kg]; com (4, 3) [m] at q = 0, base frame; gravity (3,) [m/s^2], base frame;
    probe_force [N] magnitude of the trigger force (along the artifact's outward normal).
    A general arm's (:func:`loads_of_arm`): one mass and centre of mass per joint's link."""

    mass: np.ndarray
    com: np.ndarray
    gravity: np.ndarray
    probe_force: float = 0.0

    def __post_init__(self):
        m = np.array(self.mass, dtype=float).reshape(-1)
        c = np.array(self.com, dtype=float)
        g = np.array(self.gravity, dtype=float).reshape(-1)
        n = max(len(m), 1)
        if c.shape != (n, 3) or g.shape != (3,) or m.ndim != 1:
            raise ArmcalError(f"loads: expected as many centres of mass (x, y, z) as masses "
                              f"and a gravity 3-vector, got shapes {m.shape}, {c.shape}, "
                              f"{g.shape}")
        if not (np.all(np.isfinite(m)) and np.all(m >= 0) and np.all(np.isfinite(c))
                and np.all(np.isfinite(g))):
            raise ArmcalError("loads: masses must be finite and >= 0, centres of mass and "
                              "gravity finite")
        f = float(self.probe_force)
        if not (math.isfinite(f) and f >= 0):
            raise ArmcalError(f"loads: probe_force_n must be a finite number >= 0, got {f!r}")
        for a in (m, c, g):
            a.setflags(write=False)
        object.__setattr__(self, "mass", m)
        object.__setattr__(self, "com", c)
        object.__setattr__(self, "gravity", g)
        object.__setattr__(self, "probe_force", f)

    def with_probe_force(self, force: float) -> Loads:
        return Loads(self.mass, self.com, self.gravity, force)

    def with_mass_factors(self, factors) -> Loads:
        """Masses multiplied per link by ``factors`` (4,) (centres of mass kept): for
        sensitivity studies of a wrong mass model."""
        f = np.asarray(factors, dtype=float)
        return Loads(self.mass * f, self.com, self.gravity, self.probe_force)

    def to_json(self) -> dict:
        return {
            "mass_kg": [float(v) for v in self.mass],
            "com_mm": [[float(v * 1e3) for v in c] for c in self.com],
            "gravity_m_s2": [float(v) for v in self.gravity],
            "probe_force_n": float(self.probe_force),
        }


def _numbers(v, n: int, where: str) -> list[float]:
    ok = isinstance(v, list) and len(v) == n and all(
        isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in v)
    if not ok:
        raise ArmcalError(f"{where}: expected {n} finite numbers, got {v!r}")
    return [float(x) for x in v]


def loads_of_arm(arm, probe_force: float = 0.0) -> Loads:
    """The loads of a general arm (:class:`calib.kinematics.arm.ArmDescription`) whose every
    link has a mass: masses, centres of mass at q = 0 in the base frame (its nominal
    geometry), its gravity. ArmcalError when a link has no mass."""
    if not arm.has_masses:
        raise ArmcalError(f"{arm.source}: the compliance term needs every link's mass; this "
                          "arm file has none for some (use the elastic term, whose lumped "
                          "form needs no masses)")
    R, o, _ = arm.joint_frames(np.zeros((1, arm.n_joints)))
    com = np.array([R[j, 0] @ js.com + o[j, 0] for j, js in enumerate(arm.joints)])
    return Loads(np.array([js.mass for js in arm.joints]), com, arm.gravity, probe_force)


def loads_from_json(d: object, source: str, n_links: int = N_LINKS) -> Loads:
    """Parse a ``loads`` object (``n_links`` masses: 4 for the 1P3R arm, one per joint for a
    general arm); ArmcalError naming the field otherwise."""
    keys = {"mass_kg", "com_mm", "gravity_m_s2", "probe_force_n"}
    if not isinstance(d, dict):
        raise ArmcalError(f"{source}: loads: expected an object with {sorted(keys)}")
    missing, extra = keys - set(d), set(d) - keys
    if missing or extra:
        raise ArmcalError(f"{source}: loads: expected exactly the keys {sorted(keys)}"
                          + (f"; missing {sorted(missing)}" if missing else "")
                          + (f"; unknown {sorted(extra)}" if extra else ""))
    mass = _numbers(d["mass_kg"], n_links, f"{source}: loads.mass_kg")
    com = d["com_mm"]
    if not isinstance(com, list) or len(com) != n_links:
        raise ArmcalError(f"{source}: loads.com_mm: expected {n_links} [x, y, z] centres of "
                          "mass")
    com = [_numbers(c, 3, f"{source}: loads.com_mm[{i}]") for i, c in enumerate(com)]
    g = _numbers(d["gravity_m_s2"], 3, f"{source}: loads.gravity_m_s2")
    f = _numbers([d["probe_force_n"]], 1, f"{source}: loads.probe_force_n")[0]
    if any(m < 0 for m in mass) or f < 0:
        raise ArmcalError(f"{source}: loads: masses and probe_force_n must be >= 0")
    return Loads(np.array(mass), np.array(com) * 1e-3, np.array(g), f)
