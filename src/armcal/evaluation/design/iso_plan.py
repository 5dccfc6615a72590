"""Where to place ISO 10360-12 / ASME B89.4.22 test artifacts for a real arm
(``armcal iso-plan``; ``docs/certificate.md``, "Planning the ISO test").

Kinematics only (the arm's nominal model, any serial arm): the rules followed are those of
the suites' ISO layout (``docs/suites.md``, "ISO verification layout"), made for any arm:

- **measuring volume**: the nominal probe centre over 4000 workspace configurations (the
  workspace sampler, seed 0): reach ``rho_max`` (largest distance from the base z axis) and
  the 5-95 % height range; three radial zones at 35, 60 and 85 % of the reach (B89.4.22's
  near, mid and far zones: tests spread over the whole volume, not at one spot);
- **PSize / PForm** (ISO 10360-12): two spheres (12.5 mm radius), near and far zone, 25
  points each spread over the hemisphere facing the arm's base;
- **LDia 5x5** (ISO 10360-12): one sphere, mid zone, 5 points in each of 5 articulations
  (configurations as far apart in joint space as the arm allows);
- **EUni** (ISO 10360-12 length / B89.4.22 effective diameter): a ball bar of half the reach
  (rounded down to 50 mm, 9.525 mm balls) in 7 orientations: radial, tangential, vertical
  and the four body diagonals, centred in the mid zone at its own azimuth, 5 points per ball;
- **SPAT** (B89.4.22 single-point articulation): a cone seat in each zone, probed in 12
  articulations (farthest-point spread over the configurations that reach it);
- every artifact's probe-centre sphere keeps :data:`CLEARANCE` from every other; a candidate
  is the first azimuth (15 degree steps) and height (50, 30, 70 % of the range) where every
  planned touch is reachable.

**Reachable** means: inverse kinematics (damped least squares from random starts) puts the
nominal probe centre on the touch target within :data:`IK_TOL` with every joint inside its
range (the sampler's 5 % margin). Not checked: collisions of the arm or stylus with the
artifacts and the stylus's approach direction (the operator checks them on site).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armcal.calib.analysis.floor import WORKSPACE_MARGIN, workspace_joints
from armcal.calib.errors import ArmcalError

CLEARANCE = 0.050  # [m] between the probe-centre spheres of two artifacts
SPHERE_RADIUS = 0.0125
BALL_RADIUS = 0.009525
ZONES = {"near": 0.35, "mid": 0.60, "far": 0.85}
HEIGHTS = (0.5, 0.3, 0.7)
AZIMUTH_STEP_DEG = 15.0
IK_TOL = 1e-8  # [m]
IK_STARTS, IK_ITERATIONS = 48, 30
SPAT_ARTICULATIONS, LDIA_ARTICULATIONS = 12, 5
_D = 1 / np.sqrt(3)
BAR_DIRECTIONS = {"radial": None, "tangential": None, "vertical": (0, 0, 1),
                  "diagonal 1": (_D, _D, _D), "diagonal 2": (_D, -_D, _D),
                  "diagonal 3": (-_D, _D, _D), "diagonal 4": (-_D, -_D, _D)}


@dataclass(frozen=True)
class Arm:
    """The nominal kinematics a plan uses: ``model`` (a calib model), ``params`` (P,),
    ``ranges`` (n_joints, 2) SI, ``name``."""

    model: object
    params: np.ndarray
    ranges: np.ndarray
    name: str

    def inner_ranges(self) -> np.ndarray:
        r = np.asarray(self.ranges, float)
        w = WORKSPACE_MARGIN * (r[:, 1] - r[:, 0])
        return np.stack([r[:, 0] + w, r[:, 1] - w], axis=1)


def measuring_volume(arm: Arm) -> dict:
    """{"reach_m", "z_lo_m", "z_hi_m"}: the nominal probe centre's volume (module doc)."""
    q = workspace_joints(arm.ranges, 4000, np.random.default_rng(0))
    tips = arm.model.tips(arm.params, q)
    z = np.percentile(tips[:, 2], [5, 95])
    return {"reach_m": float(np.hypot(tips[:, 0], tips[:, 1]).max()),
            "z_lo_m": float(z[0]), "z_hi_m": float(z[1])}


def solve(arm: Arm, targets: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Damped least squares from ``q0`` (N, n) to ``targets`` (N, 3) [m]: (joints (N, n),
    reached (N,) bool: within IK_TOL and inside the inner ranges)."""
    r = arm.inner_ranges()
    q = np.clip(np.array(q0, float), r[:, 0], r[:, 1])
    for _ in range(IK_ITERATIONS):
        tips, J = arm.model.jacobian_joints(arm.params, q)
        e = targets - tips
        JJt = np.einsum("nik,njk->nij", J, J) + 1e-10 * np.eye(3)
        dq = np.einsum("nki,nk->ni", J, np.linalg.solve(JJt, e[..., None])[..., 0])
        q = np.clip(q + dq, r[:, 0], r[:, 1])
    err = np.linalg.norm(targets - arm.model.tips(arm.params, q), axis=1)
    return q, err < IK_TOL


def configurations(arm: Arm, target: np.ndarray, rng) -> np.ndarray:
    """(k, n) distinct joint configurations that put the probe centre on ``target``."""
    r = arm.inner_ranges()
    q0 = rng.uniform(r[:, 0], r[:, 1], (IK_STARTS, len(r)))
    q, ok = solve(arm, np.repeat(target[None], IK_STARTS, 0), q0)
    return q[ok]


def spread(qs: np.ndarray, k: int, ranges: np.ndarray) -> np.ndarray | None:
    """``k`` of the configurations ``qs`` farthest apart (greedy farthest-point in joint
    space, each joint scaled by its range), or None when fewer than ``k`` are distinct."""
    x = qs / (ranges[:, 1] - ranges[:, 0])
    pick = [0]
    d = np.linalg.norm(x - x[0], axis=1)
    while len(pick) < k:
        i = int(np.argmax(d))
        if d[i] < 0.05:
            return None
        pick.append(i)
        d = np.minimum(d, np.linalg.norm(x - x[i], axis=1))
    return qs[pick]


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def cap_normals(centre: np.ndarray, rings: tuple[tuple[float, int], ...]) -> np.ndarray:
    """Unit normals: the pole (facing the base's z axis, 45 degrees up) and rings of
    (polar angle [deg], count) around it."""
    h = np.array([-centre[0], -centre[1], 0.0])
    pole = _unit((h / (np.linalg.norm(h) or 1.0)) + [0.0, 0.0, 1.0])
    a = _unit(np.cross(pole, [0.0, 0.0, 1.0]) if abs(pole[2]) < 0.99 else [1.0, 0.0, 0.0])
    b = np.cross(pole, a)
    out = [pole]
    for polar, n in rings:
        t, phi = np.radians(polar), 2 * np.pi * np.arange(n) / n
        out += list(np.cos(t) * pole + np.sin(t) * (np.cos(phi)[:, None] * a
                                                     + np.sin(phi)[:, None] * b))
    return np.array(out)


SPHERE_RINGS = ((30.0, 8), (60.0, 16))  # 25 points over the hemisphere facing the base
BALL_RINGS = ((45.0, 4),)  # 5 points per ball of the bar
LDIA_RINGS = ((30.0, 4),)  # 5 points per articulation


def reach_all(arm: Arm, targets: np.ndarray, rng, q0: np.ndarray | None = None):
    """(joints (N, n)) reaching every target, or None if one is out of reach; from ``q0``
    (N, n) when given (the same articulation), else from random starts."""
    if q0 is not None:
        q, ok = solve(arm, targets, q0)
        return q if ok.all() else None
    r = arm.inner_ranges()
    q = np.zeros((len(targets), len(r)))
    todo = np.arange(len(targets))
    for _ in range(6):
        q1, ok = solve(arm, targets[todo], rng.uniform(r[:, 0], r[:, 1], (len(todo), len(r))))
        q[todo[ok]] = q1[ok]
        todo = todo[~ok]
        if not len(todo):
            return q
    return None


def _touches(label: str, centre, radius: float, normals, joints) -> list[dict]:
    return [{"label": label, "target_mm": list(map(float, (centre + radius * n) * 1e3)),
             "joints": list(map(float, q))} for n, q in zip(normals, joints, strict=True)]


def plan_sphere(arm, label, centre, r_probe, rng):
    n = cap_normals(centre, SPHERE_RINGS)
    q = reach_all(arm, centre + (SPHERE_RADIUS + r_probe) * n, rng)
    return None if q is None else _touches(label, centre, SPHERE_RADIUS + r_probe, n, q)


def plan_ldia(arm, label, centre, r_probe, rng):
    n = cap_normals(centre, LDIA_RINGS)
    rad = SPHERE_RADIUS + r_probe
    arts = spread(configurations(arm, centre + rad * n[0], rng), LDIA_ARTICULATIONS,
                  arm.ranges)
    if arts is None:
        return None
    out = []
    for k, q0 in enumerate(arts):
        q = reach_all(arm, centre + rad * n, rng, np.repeat(q0[None], len(n), 0))
        if q is None:
            return None
        out += _touches(f"{label}.a{k}", centre, rad, n, q)
    return out


def plan_seat(arm, label, point, r_probe, rng):
    qs = spread(configurations(arm, point, rng), SPAT_ARTICULATIONS, arm.ranges)
    return None if qs is None else _touches(label, point, 0.0, np.zeros((len(qs), 3)), qs)


def plan_bar(arm, label, centre, direction, length, r_probe, rng):
    out = []
    for end, s in (("a", -0.5), ("b", 0.5)):
        c = centre + s * length * direction
        n = cap_normals(c, BALL_RINGS)
        q = reach_all(arm, c + (BALL_RADIUS + r_probe) * n, rng)
        if q is None:
            return None
        out += _touches(f"{label}.{end}", c, BALL_RADIUS + r_probe, n, q)
    return out


#: (test, label, zone, first azimuth [deg]) of the artifacts that stay in place
SLOTS = (("psize_pform", "psA", "near", 0.0), ("psize_pform", "psB", "far", 180.0),
         ("ldia", "ldia", "mid", 90.0), ("spat", "spat-near", "near", 225.0),
         ("spat", "spat-mid", "mid", 315.0), ("spat", "spat-far", "far", 45.0))
PLANNERS = {"psize_pform": plan_sphere, "ldia": plan_ldia, "spat": plan_seat}


def position(volume: dict, zone: str, height: float, azimuth_deg: float) -> np.ndarray:
    rho, a = ZONES[zone] * volume["reach_m"], np.radians(azimuth_deg)
    z = volume["z_lo_m"] + height * (volume["z_hi_m"] - volume["z_lo_m"])
    return np.array([rho * np.cos(a), rho * np.sin(a), z])


def _clear(c: np.ndarray, radius: float, placed: list) -> bool:
    return all(np.linalg.norm(c - p) - radius - r >= CLEARANCE for p, r in placed)


def _candidates(volume, zone, azimuth0):
    for k in range(int(360 / AZIMUTH_STEP_DEG)):
        for h in HEIGHTS:
            az = (azimuth0 + k * AZIMUTH_STEP_DEG) % 360
            yield az, h, position(volume, zone, h, az)


def _place(arm, volume, slot, r_probe, placed, rng):
    test, label, zone, az0 = slot
    radius = 0.0 if test == "spat" else SPHERE_RADIUS + r_probe
    for az, h, c in _candidates(volume, zone, az0):
        if not _clear(c, radius, placed):
            continue
        touches = PLANNERS[test](arm, label, c, r_probe, rng)
        if touches is not None:
            placed.append((c, radius))
            return {"label": label, "test": test, "zone": zone, "azimuth_deg": az,
                    "height_fraction": h, "centre_mm": list(map(float, c * 1e3)),
                    "probe_centre_radius_mm": radius * 1e3}, touches
    return None, []


def bar_length(volume: dict) -> float:
    """Half the reach, rounded down to 50 mm (at least 100 mm) [m]."""
    return max(0.1, np.floor(volume["reach_m"] / 2 / 0.05) * 0.05)


def _bar_direction(name: str, az: float) -> np.ndarray:
    a = np.radians(az)
    fixed = BAR_DIRECTIONS[name]
    if fixed is not None:
        return np.asarray(fixed, float)
    radial = np.array([np.cos(a), np.sin(a), 0.0])
    return radial if name == "radial" else np.array([-np.sin(a), np.cos(a), 0.0])


def _place_bar(arm, volume, k, name, length, r_probe, placed, rng):
    rad = BALL_RADIUS + r_probe
    for az, h, c in _candidates(volume, "mid", k * 360.0 / len(BAR_DIRECTIONS)):
        d = _bar_direction(name, az)
        ends = [c - 0.5 * length * d, c + 0.5 * length * d]
        if not all(_clear(e, rad, placed) for e in ends):
            continue
        touches = plan_bar(arm, f"bar{k}", c, d, length, r_probe, rng)
        if touches is not None:
            return {"label": f"bar{k}", "orientation": name, "direction": list(map(float, d)),
                    "centre_mm": list(map(float, c * 1e3)), "azimuth_deg": az,
                    "height_fraction": h, "a_mm": list(map(float, ends[0] * 1e3)),
                    "b_mm": list(map(float, ends[1] * 1e3))}, touches
    return None, []


def plan_iso(arm: Arm, probe_radius: float, seed: int = 0) -> dict:
    """The ISO test plan of ``arm`` (module docstring) for a probe ball of ``probe_radius``
    [m]: artifacts, the ball bar's positions, every touch with the joints that reach it, and
    what could not be placed."""
    rng = np.random.default_rng(seed)
    volume = measuring_volume(arm)
    placed: list = []
    artifacts, touches, missing = [], [], []
    for slot in SLOTS:
        art, t = _place(arm, volume, slot, probe_radius, placed, rng)
        (artifacts.append(art) if art else missing.append(slot[1]))
        touches += t
    length = bar_length(volume)
    bars = []
    for k, name in enumerate(BAR_DIRECTIONS):
        bar, t = _place_bar(arm, volume, k, name, length, probe_radius, placed, rng)
        (bars.append(bar) if bar else missing.append(f"bar{k} ({name})"))
        touches += t
    if not artifacts and not bars:
        raise ArmcalError(f"{arm.name}: no ISO test artifact can be placed: nothing in its "
                          "measuring volume is reachable")
    return {"arm": arm.name, "rules": "docs/certificate.md, 'Planning the ISO test'",
            "measuring_volume_mm": {k.replace("_m", "_mm"): v * 1e3 for k, v in volume.items()},
            "zones": dict(ZONES), "clearance_mm": CLEARANCE * 1e3,
            "probe_radius_mm": probe_radius * 1e3, "seed": seed, "artifacts": artifacts,
            "ball_bar": {"length_mm": length * 1e3, "ball_radius_mm": BALL_RADIUS * 1e3,
                         "positions": bars},
            "not_placed": missing, "n_touches": len(touches), "touches": touches}


def iso_artifacts(plan: dict) -> dict:
    """The artifacts file ``armcal iso`` (and ``certificate --iso``) reads for the planned
    touches: probe-centre radii, the bar's lengths, the seats, the LDia articulations."""
    spheres, points, arts = {}, [], {}
    for a in plan["artifacts"]:
        if a["test"] == "spat":
            points.append(a["label"])
        elif a["test"] == "ldia":
            labs = [f"{a['label']}.a{k}" for k in range(LDIA_ARTICULATIONS)]
            spheres.update({lab: {"radius_mm": a["probe_centre_radius_mm"]} for lab in labs})
            arts[a["label"]] = labs
        else:
            spheres[a["label"]] = {"radius_mm": a["probe_centre_radius_mm"]}
    bb = plan["ball_bar"]
    r = bb["ball_radius_mm"] + plan["probe_radius_mm"]
    for b in bb["positions"]:
        spheres.update({f"{b['label']}.{e}": {"radius_mm": r} for e in "ab"})
    lengths = [{"a": f"{b['label']}.a", "b": f"{b['label']}.b", "length_mm": bb["length_mm"]}
               for b in bb["positions"]]
    return {"spheres": spheres, "lengths": lengths, "points": points, "articulations": arts}
