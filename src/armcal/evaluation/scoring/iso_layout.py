"""Where a dataset's ISO verification tests go: away from its calibration, in other
articulations.

The rule (``docs/suites.md``, "ISO verification layout") in short:

- the *measuring volume* is that of the nominal arm's probe centre over the workspace
  sampler: reach ``rho_max`` (largest distance from the column axis) and the 5-95 % height
  range; three radial zones (B89.4.22's near / mid / far) at 35, 60 and 85 % of the reach;
- every test artifact is placed at the first candidate (zone, height, azimuth in 15 deg steps
  from its slot's own start) whose probe-centre sphere keeps :data:`CLEARANCE` from every
  calibration artifact's (sphere, ball-bar or ball-plate ball, cone seat) and every other test
  artifact's, and whose planned touches are all feasible;
- every touch is made in an explicit articulation (IK branch and column height,
  :func:`armcal.sim.probing.touch_articulated`) chosen here, never by the calibration planner.

Tests (ISO 10360-12 names; sizes in its ranges):

- PSize / PForm: two Ø25 mm spheres (near and far zone), the 25-point pattern, each touch in
  a random feasible articulation;
- LDia 5x5: one Ø25 mm sphere (mid zone), 5 articulations (distinct branch and column height)
  x 5 points around that articulation's stylus direction;
- EUni: a ball bar of half the reach (rounded to 50 mm; balls Ø19.05 mm) in 7 positions
  (radial, tangential, vertical and the four diagonals), 25 points per ball;
- SPAT (B89.4.22): cone seats in the near, mid and far zone, each probed in
  :data:`SPAT_ARTICULATIONS` articulations spread over every feasible IK branch (elbow and
  wrist) and over the column height, both elbows and both wrists required.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from armcal.calib.analysis.floor import workspace_joints
from armcal.scenarios.schema import Scenario

#: least distance between the probe-centre spheres of a test and of any other artifact [m]
CLEARANCE = 0.050
SPHERE_RADIUS_MM = 12.5  # PSize / LDia sphere: ISO 10360-12 allows 10..51 mm diameter
BALL_RADIUS_MM = 9.525  # ball bar: 3/4 in balls
SEAT_HALF_ANGLE_DEG = 25.0  # cone seat: the stylus may tilt 65 deg from its axis
SPAT_ARTICULATIONS = 12
ZONES = {"near": 0.35, "mid": 0.60, "far": 0.85}  # fraction of the reach
HEIGHTS = (0.5, 0.3, 0.7)  # fraction of the height range, in preference order
AZIMUTH_STEP_DEG = 15.0
D0_GRID = 25  # column heights tried per target


@dataclass(frozen=True)
class Volume:
    """The nominal probe centre's measuring volume: ``reach`` [m] from the column axis,
    heights ``z_lo``..``z_hi`` [m] (5-95 %)."""

    reach: float
    z_lo: float
    z_hi: float

    def position(self, zone: str, height: float, azimuth_deg: float) -> np.ndarray:
        rho, a = ZONES[zone] * self.reach, np.radians(azimuth_deg)
        return np.array([rho * np.cos(a), rho * np.sin(a),
                         self.z_lo + height * (self.z_hi - self.z_lo)])


def measuring_volume(world) -> Volume:
    q = workspace_joints(world.arm.joint_ranges, 4000, np.random.default_rng(0))
    tips = world.nominal_arm().points(q)[3]
    z = np.percentile(tips[:, 2], [5, 95])
    return Volume(float(np.hypot(tips[:, 0], tips[:, 1]).max()), float(z[0]), float(z[1]))


@dataclass(frozen=True)
class PlannedTouch:
    """One test touch: probe-centre ``target`` (3,) [m], outward ``normal`` (3,), in IK
    ``branch`` at nominal column height ``d0`` [m]."""

    label: str
    kind: str  # sphere | point
    target: np.ndarray
    normal: np.ndarray
    branch: int
    d0: float


@dataclass
class Group:
    """One test artifact placement and its planned touches, in artifacts-JSON terms."""

    name: str
    artifacts: list  # ArtifactConfig dicts (obstacles and visuals of the group's world)
    occupied: list  # [(probe-centre position (3,), radius)]
    touches: list = field(default_factory=list)
    spheres: dict = field(default_factory=dict)  # label -> {"radius_mm": probe-centre radius}
    lengths: list = field(default_factory=list)
    points: list = field(default_factory=list)
    articulations: dict = field(default_factory=dict)


def occupied_by(world) -> list:
    """[(probe-centre position (3,) [m], probe-centre radius [m])] of every calibration
    artifact of ``world`` (spheres and balls of bars and plates; cone seats radius 0)."""
    rb = world.probe.ball_radius
    out = [(s.centre, s.radius + rb) for s in world.layout.spheres]
    return out + [(p.point, 0.0) for p in world.layout.points]


def clear_of(group_occupied: list, occupied: list) -> bool:
    return all(np.linalg.norm(c - o) >= r + ro + CLEARANCE
               for c, r in group_occupied for o, ro in occupied)


def _heights(world) -> np.ndarray:
    r = world.arm.joint_ranges[0]
    return np.linspace(r[0], r[1], D0_GRID)


def shank_directions(world, target) -> tuple[np.ndarray, np.ndarray]:
    """Feasible articulations reaching ``target`` whatever the stylus angle: (mask (K, 4) over
    column heights x branches, outward stylus directions (K, 4, 3))."""
    from armcal.sim.probing import articulations

    q = articulations(world, target, np.array([0.0, 0.0, 1.0]), _heights(world), np.pi)
    ok = ~np.isnan(q).any(-1)
    u = world.nominal_arm().points(np.where(ok[..., None], q, 0.0))[4]
    return ok, -u


def mean_shank(world, target) -> np.ndarray | None:
    """Unit mean of the per-branch mean outward stylus directions at ``target`` (each
    feasible branch weighs the same), None if unreachable."""
    poles = candidate_poles(world, target)
    return poles[0] if poles else None


def candidate_poles(world, target) -> list[np.ndarray]:
    """Directions to face a test artifact at ``target`` towards, best first: the mean of
    the per-branch mean outward stylus directions (each feasible branch weighs the same),
    then each branch's own mean, most feasible heights first."""
    ok, s = shank_directions(world, target)
    count = ok.sum(0)
    means = [s[ok[:, b], b].mean(0) for b in np.argsort(-count, kind="stable") if count[b]]
    means = [v / np.linalg.norm(v) for v in means]
    m = np.mean(means, axis=0) if means else np.zeros(3)
    first = [m / np.linalg.norm(m)] if np.linalg.norm(m) > 1e-6 else []
    return first + means


def random_articulation(world, target, normal, rng, max_shank) -> tuple[int, float] | None:
    """A random feasible (branch, column height) for one touch, None if there is none."""
    from armcal.sim.probing import articulations

    d0 = _heights(world)
    ok = ~np.isnan(articulations(world, target, normal, d0, max_shank)).any(-1)
    k, b = np.nonzero(ok)
    if not len(k):
        return None
    i = rng.integers(len(k))
    return int(b[i]), float(d0[k[i]])


# ----------------------------------------------------------------------------- planners
@dataclass
class Context:
    """What every planner needs: the scenario and seed (to build each test's world), a world
    with no artifacts (the table only), the volume and the occupied places."""

    scenario: Scenario
    seed: int
    bare: object  # armcal.sim.World without artifacts
    volume: Volume
    occupied: list
    max_shank: float

    @property
    def rb(self) -> float:
        return self.bare.probe.ball_radius

    def world(self, artifacts: list):
        """The world of one ISO test: this scenario's arm with ``artifacts`` (tables)."""
        from armcal.sim import build_world

        sc = self.scenario.replace({"artifacts": artifacts, "name": f"{self.scenario.name}-iso"},
                                   f"ISO test {artifacts[0]['name']}")
        return build_world(sc, self.seed)


def _cap_touches(ctx, world, label, centre, radius, pole, cap_deg, rng,
                 fill: bool = False) -> list | None:
    """25 ISO-pattern touches on the cap around ``pole``, each in a random feasible
    articulation; ``fill``: a pattern point no articulation reaches is replaced by a random
    reachable point of the cap (used where only the centre matters: ball-bar balls). None
    if 25 touches are not reachable."""
    from armcal.sim.plans import cap_normals

    out = []
    normals = list(cap_normals("iso25", 25, pole, np.radians(cap_deg)))
    spare = list(cap_normals("random", 50, pole, np.radians(cap_deg), rng)) if fill else []
    while normals and len(out) < 25:
        n = normals.pop(0)
        art = random_articulation(world, centre + radius * n, n, rng, ctx.max_shank)
        if art is not None:
            out.append(PlannedTouch(label, "sphere", centre + radius * n, n, *art))
        elif spare:
            normals.append(spare.pop(0))
        else:
            return None
    return out if len(out) == 25 else None


def plan_sphere(ctx: Context, name: str, centre: np.ndarray, rng) -> Group | None:
    """PSize / PForm: a Ø25 mm sphere, 25 points on a 60 deg cap facing the arm."""
    rp = SPHERE_RADIUS_MM * 1e-3 + ctx.rb
    g = Group(name, [], [(centre, rp)])
    if not clear_of(g.occupied, ctx.occupied):
        return None
    for pole in candidate_poles(ctx.bare, centre):
        g.artifacts = [{"name": name, "center_mm": list(centre * 1e3),
                        "radius_mm": SPHERE_RADIUS_MM, "pole": list(pole), "cap_deg": 60.0,
                        "plan": "iso25"}]
        g.touches = _cap_touches(ctx, ctx.world(g.artifacts), name, centre, rp, pole, 60.0,
                                 rng)
        if g.touches:
            g.spheres = {name: {"radius_mm": rp * 1e3}}
            return g
    return None


def _spread(n: int, k: int) -> list[int]:
    """k indices spread over range(n): middle first, then outwards."""
    order = sorted(range(n), key=lambda i: abs(i - (n - 1) / 2))
    picks = np.linspace(0, n - 1, min(k, n)).round().astype(int)
    return sorted(set(picks.tolist()), key=order.index)


def _round_robin(ok: np.ndarray, k: int) -> list[tuple[int, int]]:
    """Up to k (height index, branch) pairs from a feasibility mask (K, 4): branches in turn,
    column heights spread within each branch."""
    per = {b: [np.flatnonzero(ok[:, b])[i] for i in _spread(int(ok[:, b].sum()), k)]
           for b in range(4) if ok[:, b].any()}
    out = []
    while len(out) < k and any(per.values()):
        for b in list(per):
            if per[b] and len(out) < k:
                out.append((int(per[b].pop(0)), b))
    return out


def _ring(axis: np.ndarray, polar_deg: float, n: int) -> np.ndarray:
    """(n, 3) unit vectors at ``polar_deg`` from ``axis``, evenly around it."""
    from armcal.models.meshes import rotation_z_to

    t, a = np.radians(polar_deg), 2 * np.pi * np.arange(n) / n
    local = np.stack([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.full(n, np.cos(t))], -1)
    return local @ rotation_z_to(axis).T


def plan_ldia(ctx: Context, name: str, centre: np.ndarray, rng) -> Group | None:
    """LDia 5x5: one Ø25 mm sphere, 5 articulations x 5 points (the stylus direction of the
    articulation and 4 points 30 deg around it)."""
    from armcal.sim.probing import articulations

    rp = SPHERE_RADIUS_MM * 1e-3 + ctx.rb
    g = Group(name, [], [(centre, rp)])
    if not clear_of(g.occupied, ctx.occupied):
        return None
    ok, shank = shank_directions(ctx.bare, centre)
    pole = mean_shank(ctx.bare, centre)
    if pole is None:
        return None
    g.artifacts = [{"name": name, "center_mm": list(centre * 1e3), "radius_mm": SPHERE_RADIUS_MM,
                    "pole": list(pole), "cap_deg": 60.0, "plan": "random", "n_points": 5}]
    world, d0s = ctx.world(g.artifacts), _heights(ctx.bare)
    labels = []
    for k, b in _round_robin(ok, 4 * ok.shape[0]):
        s = shank[k, b]
        normals = np.vstack([s, _ring(s, 30.0, 4)])
        targets = centre + rp * normals
        if all(not np.isnan(articulations(world, t, n, [d0s[k]], ctx.max_shank)[0, b]).any()
               for t, n in zip(targets, normals, strict=True)):
            lab = f"{name}.a{len(labels)}"
            labels.append(lab)
            g.touches += [PlannedTouch(lab, "sphere", t, n, b, float(d0s[k]))
                          for t, n in zip(targets, normals, strict=True)]
            if len(labels) == 5:
                break
    if len(labels) < 5 or len({t.branch for t in g.touches}) < 2:
        return None
    g.spheres = {lab: {"radius_mm": rp * 1e3} for lab in labels}
    g.articulations = {name: labels}
    return g


def plan_spat(ctx: Context, name: str, point: np.ndarray, rng) -> Group | None:
    """SPAT: a cone seat whose axis is the mean stylus direction of the branches that reach
    it; :data:`SPAT_ARTICULATIONS` articulations over its feasible branches and heights,
    both elbows and both wrists among them."""
    from armcal.sim.probing import articulations

    g = Group(name, [], [(point, 0.0)])
    if not clear_of(g.occupied, ctx.occupied):
        return None
    axis = mean_shank(ctx.bare, point)
    if axis is None:
        return None
    g.artifacts = [{"type": "cone", "name": name, "center_mm": list(point * 1e3),
                    "pole": list(axis), "half_angle_deg": SEAT_HALF_ANGLE_DEG,
                    "n_points": SPAT_ARTICULATIONS}]
    world, d0s = ctx.world(g.artifacts), _heights(ctx.bare)
    shank = min(ctx.max_shank, np.radians(90.0 - SEAT_HALF_ANGLE_DEG))
    ok = ~np.isnan(articulations(world, point, axis, d0s, shank)).any(-1)
    picks = _round_robin(ok, SPAT_ARTICULATIONS)
    branches = {b for _, b in picks}
    if len(picks) < 10 or {b // 2 for b in branches} != {0, 1} or \
            {b % 2 for b in branches} != {0, 1}:
        return None
    g.touches = [PlannedTouch(name, "point", point, axis, b, float(d0s[k])) for k, b in picks]
    g.points = [name]
    return g


def bar_length(volume: Volume) -> float:
    """EUni test length [m]: half the reach, rounded to 50 mm."""
    return max(0.05, round(volume.reach / 2 / 0.05) * 0.05)


def plan_bar(ctx: Context, name: str, centre: np.ndarray, direction: np.ndarray,
             rng) -> Group | None:
    """EUni: a ball bar at ``centre`` along ``direction``; 25 points on a 40 deg cap of each
    ball, facing the arm and away from the bar."""
    L, rp = bar_length(ctx.volume), BALL_RADIUS_MM * 1e-3 + ctx.rb
    ends = [(centre - L / 2 * direction, direction), (centre + L / 2 * direction, -direction)]
    g = Group(name, [], [(c, rp) for c, _ in ends])
    if not clear_of(g.occupied, ctx.occupied):
        return None
    world = None
    for end, (c, inward) in zip("ab", ends, strict=True):
        for pole in candidate_poles(ctx.bare, c):
            pole = pole - max(float(pole @ inward), 0.0) * inward  # not towards the bar
            pole /= np.linalg.norm(pole)
            if world is None:
                g.artifacts = [{"type": "ball_bar", "name": name,
                                "center_mm": list(centre * 1e3), "direction": list(direction),
                                "length_mm": L * 1e3, "radius_mm": BALL_RADIUS_MM,
                                "pole": list(pole), "cap_deg": 40.0, "plan": "iso25"}]
                world = ctx.world(g.artifacts)
            touches = _cap_touches(ctx, world, f"{name}.{end}", c, rp, pole, 40.0, rng,
                                   fill=True)
            if touches is not None:
                break
        else:
            return None
        g.touches += touches
        g.spheres[f"{name}.{end}"] = {"radius_mm": rp * 1e3}
    g.lengths = [{"a": f"{name}.a", "b": f"{name}.b", "length_mm": L * 1e3}]
    return g


# ------------------------------------------------------------------------------ slots
_D = 1 / np.sqrt(3)
#: (test, name, zone, start azimuth [deg], bar direction in (radial, tangential, vertical))
SLOTS = (
    ("psize", "psA", "near", 0.0, None),
    ("psize", "psB", "far", 180.0, None),
    ("ldia", "ldia", "mid", 90.0, None),
    ("spat", "spat-near", "near", 45.0, None),
    ("spat", "spat-mid", "mid", 165.0, None),
    ("spat", "spat-far", "far", 285.0, None),
    ("euni", "bar0", "far", 20.0, (0.0, 1.0, 0.0)),
    ("euni", "bar1", "mid", 70.0, (1.0, 0.0, 0.0)),
    ("euni", "bar2", "near", 120.0, (0.0, 0.0, 1.0)),
    ("euni", "bar3", "mid", 170.0, (_D, _D, _D)),
    ("euni", "bar4", "mid", 220.0, (_D, -_D, _D)),
    ("euni", "bar5", "near", 270.0, (-_D, _D, _D)),
    ("euni", "bar6", "mid", 320.0, (-_D, -_D, _D)),
)


def _bar_direction(local, centre) -> np.ndarray:
    er = np.array([centre[0], centre[1], 0.0]) / np.hypot(centre[0], centre[1])
    et = np.array([-er[1], er[0], 0.0])
    d = local[0] * er + local[1] * et + local[2] * np.array([0.0, 0.0, 1.0])
    return d / np.linalg.norm(d)


def candidates(ctx: Context, slot, rng):
    """Planned groups of ``slot`` in order of preference (heights in :data:`HEIGHTS`
    order, azimuths in 15 deg steps from the slot's start): the first that simulates wins."""
    test, name, zone, start, local = slot
    for h in HEIGHTS:
        for k in range(int(360 / AZIMUTH_STEP_DEG)):
            c = ctx.volume.position(zone, h, start + k * AZIMUTH_STEP_DEG)
            if test == "psize":
                g = plan_sphere(ctx, name, c, rng)
            elif test == "ldia":
                g = plan_ldia(ctx, name, c, rng)
            elif test == "spat":
                g = plan_spat(ctx, name, c, rng)
            else:
                g = plan_bar(ctx, name, c, _bar_direction(local, c), rng)
            if g is not None:
                yield g


def context(scenario: Scenario, seed: int):
    """The planning context of a dataset: its calibration world's artifacts are occupied."""
    from dataclasses import replace

    from armcal.models.artifacts import Layout, Obstacles
    from armcal.sim import build_world

    world = build_world(scenario, seed)
    lay = world.layout
    bare = replace(world, layout=Layout((), (), (), Obstacles(
        np.zeros((0, 4)), np.zeros((0, 7)), lay.obstacles.table_z), ()))
    shank = np.radians(world.scenario.probe.max_shank_angle_deg)
    return Context(scenario, world.seed, bare, measuring_volume(world), occupied_by(world),
                   shank), occupied_by(world)


# --------------------------------------------------------------------------- simulation
def _stream(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))


def simulate_group(ctx: Context, g: Group, slot_index: int):
    """The touches of a planned group on the true arm: TouchRecords (ArmcalError if the
    true arm cannot make one)."""
    from armcal.sim.probing import Prober, touch_articulated

    prober = Prober(ctx.world(g.artifacts))
    shank = ctx.max_shank if g.points == [] else min(
        ctx.max_shank, np.radians(90.0 - SEAT_HALF_ANGLE_DEG))
    return [touch_articulated(prober, t.target, t.normal, t.branch, t.d0,
                              _stream(ctx.seed, 78, slot_index, i), t.label, t.kind, i, shank)
            for i, t in enumerate(g.touches)]


def iso_touches(scenario: Scenario, seed: int):
    """Plan and simulate every ISO test of a dataset (same scenario and seed as its
    calibration: the same true arm). Returns (ProbeData, artifacts JSON dict, {test: why it
    was skipped}, layout JSON dict)."""
    from armcal.calib.errors import ArmcalError
    from armcal.calib.io.data import ProbeData

    ctx, calibration = context(scenario, seed)
    labels, joints, errors, groups = [], [], {}, []
    arts = {"spheres": {}, "lengths": [], "points": [], "articulations": {}}
    for i, slot in enumerate(SLOTS):
        rng = _stream(ctx.seed, 81, i)
        for g in candidates(ctx, slot, rng):
            try:
                records = simulate_group(ctx, g, i)
            except ArmcalError:
                continue
            break
        else:
            errors[slot[1]] = (f"no {slot[2]}-zone position {CLEARANCE * 1e3:.0f} mm clear "
                               "of the other artifacts is reachable")
            continue
        ctx.occupied += g.occupied
        groups.append(g)
        labels += [r.label for r in records]
        joints += [r.measured for r in records]
        arts["spheres"].update(g.spheres)
        arts["lengths"] += g.lengths
        arts["points"] += g.points
        arts["articulations"].update(g.articulations)
    if not joints:
        raise ArmcalError(f"no ISO test position is reachable: {errors}")
    data = ProbeData(np.array(labels, dtype=object), np.array(joints), "<iso>")
    return data, arts, errors, layout_json(ctx, groups, calibration)


def articulation_gap(iso_joints: np.ndarray, calibration_joints: np.ndarray) -> float:
    """Least, over test touches, of the largest joint-angle difference (theta1..3) to the
    nearest calibration touch [deg]: how far the tests' articulations are from any the
    calibration used. Joints (N, 4), (M, 4) SI."""
    d = np.abs(iso_joints[:, None, 1:] - calibration_joints[None, :, 1:]).max(-1)
    return float(np.degrees(d.min()))


def layout_json(ctx: Context, groups: list, calibration: list) -> dict:
    """Where the tests went and how far every test touch stays from the calibration."""
    targets = np.array([t.target for g in groups for t in g.touches])
    gap = min((float(np.min(np.linalg.norm(targets - c, axis=1))) - r
               for c, r in calibration), default=float("inf"))
    return {
        "rule": "docs/suites.md#iso-verification-layout",
        "clearance_mm": CLEARANCE * 1e3,
        "reach_mm": ctx.volume.reach * 1e3,
        "height_range_mm": [ctx.volume.z_lo * 1e3, ctx.volume.z_hi * 1e3],
        "closest_touch_to_calibration_mm": gap * 1e3,
        "tests": {g.name: {"artifacts": g.artifacts, "touches": len(g.touches),
                           "branches": sorted({t.branch for t in g.touches}),
                           "column_heights_mm": sorted({round(t.d0 * 1e3, 1)
                                                        for t in g.touches})}
                  for g in groups},
    }
