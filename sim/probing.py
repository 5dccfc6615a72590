"""Probing: touch tasks per placement, the solve of each touch, and whole-scenario runs."""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import time
from dataclasses import dataclass, replace

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.models.hysteresis import touch_paths
from armcal.models.thermal import time_stamps
from armcal.scenarios.schema import Scenario

from . import plans
from .planner import candidates
from .postures import Posture, posture_configuration
from .statics import ArmSolver, NotConverged
from .world import World, build_world, probe_forces, stream


@dataclass(frozen=True)
class TouchTask:
    """One intended touch. target: probe-centre position (3,) [m]; normal: outward unit
    surface normal (3,) (the reaction force on the probe is force * normal)."""

    index: int
    placement: int
    touch: int  # index within the placement
    label: str
    kind: str  # "sphere" | "point"
    target: np.ndarray
    normal: np.ndarray
    max_shank: float  # [rad]
    posture: Posture | None = None  # plan = "explicit": the configuration to use
    time: float = 0.0  # time stamp in the session [s] (models.thermal.time_stamps)
    half_angle: float = 0.0  # cone seat half-angle [rad] (kind "point")
    temperature: float = 0.0  # above the nominal's reference [K] (models.thermal)


def touch_tasks(world: World) -> list[TouchTask]:
    """Every touch of the scenario in order (placements in file order, then the closing check
    of section ``session``: :func:`closing_tasks`), with its time stamp
    (scenario section ``thermal``: ``touch_seconds``, ``placement_seconds``) and, with a
    thermal drift, the arm's temperature then."""
    tasks: list[TouchTask] = []
    lay, sc = world.layout, world.scenario
    rb = world.probe.ball_radius
    max_shank = np.radians(sc.probe.max_shank_angle_deg)
    groups = [(s.label, s) for s in lay.spheres] + [(p.label, p) for p in lay.points]
    for p_idx, (label, t) in enumerate(groups):
        postures = None
        if _explicit(sc, t):
            normals, targets, kind, shank, postures = explicit_group(sc, t, rb, max_shank)
        elif hasattr(t, "radius"):
            normals = plans.cap_normals(
                t.plan, t.n_points, t.pole, t.cap, stream(world.seed, 3, p_idx)
            )
            targets = t.centre + (t.radius + rb) * normals
            kind, shank = "sphere", max_shank
        else:
            normals = np.tile(t.axis, (t.n_points, 1))
            targets = np.tile(t.point, (t.n_points, 1))
            kind, shank = "point", min(max_shank, np.pi / 2 - t.half_angle)
        half = getattr(t, "half_angle", 0.0)
        for j in range(len(normals)):
            tasks.append(TouchTask(len(tasks), p_idx, j, label, kind, targets[j], normals[j],
                                   shank, None if postures is None else postures[j],
                                   half_angle=half))
    tasks += closing_tasks(world, len(groups), len(tasks), max_shank)
    th = sc.thermal
    times = time_stamps(np.array([t.placement for t in tasks]), th.touch_seconds,
                        th.placement_seconds)
    temps = (world.thermal.delta_t(times) if world.thermal is not None
             else np.zeros(len(times)))
    return [replace(t, time=float(x), temperature=float(dt))
            for t, x, dt in zip(tasks, times, temps, strict=True)]


def closing_tasks(world: World, placement: int, start: int, max_shank: float) -> list[TouchTask]:
    """The closing check (scenario section ``session``): ``closing_points`` random touches of
    the sphere ``closing_check`` over its own pole and cap, as placement ``placement`` (after
    every artifact's) with task indices from ``start``, under the sphere's label (one centre
    for both visits); [] without a closing check."""
    sc = world.scenario
    art = sc.closing_artifact()
    if art is None:
        return []
    t = next(s for s in world.layout.spheres if s.label == art.name)
    n = sc.session.closing_points
    normals = plans.cap_normals("random", n, t.pole, t.cap, stream(world.seed, 3, placement))
    targets = t.centre + (t.radius + world.probe.ball_radius) * normals
    return [TouchTask(start + j, placement, j, t.label, "sphere", targets[j], normals[j],
                      max_shank) for j in range(n)]


@dataclass(frozen=True)
class TouchRecord:
    """The outcome of one touch (SI). joints_true: ideal (error-free) readings;
    measured: encoder readings; tip: true probe centre; deflection: tip minus the rigid arm's
    probe centre at the same joints; force: reaction on the probe [N]."""

    index: int
    label: str
    kind: str
    measured: np.ndarray
    joints_true: np.ndarray
    travel: float
    tip: np.ndarray
    deflection: np.ndarray
    force: np.ndarray
    normal: np.ndarray
    iterations: int
    compliance: np.ndarray  # (nc,) compliance dof values at equilibrium
    # for readings made after the session is known (joint play): the readers' standard
    # normal draws (4,), the joint change per metre of probe travel along the inward normal
    # (4,), the time stamp [s]
    noise: np.ndarray | None = None
    approach: np.ndarray | None = None
    time: float = 0.0


def touch_with_ball_form(solver, form, target, force, normal, kind: str, half_angle: float, q0):
    """The equilibrium of ``solver`` (the paper arm's or a chain arm's statics) touching
    ``target`` (the probe-centre position of a round ball) under ``force`` (3,) [N] from
    joints ``q0``; a ball form error ``form`` (None: a round ball) moves the target by the
    ball's radius error in the contact direction (models.ballform), found by iterating on
    the contact's direction in the ball's frame."""
    eq = solver.touch(target, force, q0)
    if form is None:
        return eq
    shift = np.zeros(3)
    for _ in range(3):  # the contact direction in the ball's frame hardly moves
        rot = solver.site_rotation(eq.joints, eq.compliance)
        new = (form.sphere_shift(rot, normal) if kind == "sphere"
               else form.seat_shift(rot, normal, half_angle))
        if np.max(np.abs(new - shift)) < 1e-13:
            break
        shift = new
        eq = solver.touch(target + shift, force, eq.joints)
    return eq

class Prober:
    """Solves touches of one world (one MjData: one per process)."""

    def __init__(self, world: World):
        self.world = world
        self.solver = ArmSolver(world.spec().compile())
        self.nominal = world.nominal_arm()
        self.scale = 1.0 + world.geometry.scale
        if world.thermal is not None:
            self.set_temperature(world.thermal.offset)

    def set_temperature(self, dt: float) -> None:
        """Expand the true arm's links to ``dt`` [K] above the reference (models.thermal):
        body offsets and the column's travel per scale reading."""
        s = self.world.thermal.scales(dt)
        self.solver.set_length_scales(s)
        self.scale = (1.0 + self.world.geometry.scale) * s[0]

    def solve(self, target, normal, kind: str, q0, half_angle: float = 0.0, force=None):
        """The true arm's equilibrium touching ``target`` (probe-centre position of a round
        ball) under ``force`` (3,) [N] (default: the probe force along ``normal``); a ball
        form error moves the target by the ball's radius error in the contact direction
        (models.ballform)."""
        force = self.world.force * normal if force is None else force
        return touch_with_ball_form(self.solver, self.world.ball_form, target, force, normal,
                                    kind, half_angle, q0)

    def record(self, index, label, kind, eq, normal, rng, time: float = 0.0,
               force=None) -> TouchRecord:
        """The touch's record: readings of its true joints with draws from ``rng``; ``force``
        (3,) [N] the touch's probe force (default: along ``normal``)."""
        w = self.world
        force = w.force * normal if force is None else force
        joints_true = eq.joints.copy()
        joints_true[0] = eq.joints[0] / self.scale
        noise = w.encoders.draw_noise((), rng)
        measured = w.encoders.read_with(joints_true, noise)
        rigid = self.solver.rigid_tip(eq.joints)
        approach = self.solver.approach(eq.joints, eq.compliance, normal)
        return TouchRecord(index, label, kind, measured, joints_true, float(eq.joints[0]),
                           eq.tip, eq.tip - rigid, force, normal, eq.iterations,
                           eq.compliance.copy(), noise, approach, time)

    def run(self, task: TouchTask) -> TouchRecord:
        w, pl = self.world, self.world.scenario.planner
        rng = stream(w.seed, 2, task.placement, task.touch)
        search = dict(
            n_heights=pl.candidates,
            max_shank=task.max_shank,
            clearance=pl.clearance_mm * 1e-3,
            stylus_clearance=0.2e-3,
            column_margin=pl.column_margin_mm * 1e-3,
            joint_margin=np.radians(pl.joint_margin_deg),
        )
        where = (
            f"{w.scenario.source}: placement {task.label!r} touch {task.touch} "
            f"(normal {np.round(task.normal, 3).tolist()})"
        )
        args = (self.nominal, task.target, task.normal, w.layout.obstacles, rng)
        if task.posture is not None:
            cands = explicit_candidate(args[:4], task.posture, search, where)
        else:
            cands = candidates(*args, **search)
        if not len(cands):  # marginal target: search the column height densely
            cands = candidates(*args, **search, dense=True)
        if not len(cands):
            raise ArmcalError(
                f"{where}: unreachable: no collision-free configuration with the "
                f"stylus within {np.degrees(task.max_shank):.0f} deg of the "
                "normal; move the artifact or shrink its cap"
            )
        force = probe_forces(w, task.normal, stream(w.seed, 4, task.placement, task.touch))[0]
        if w.thermal is not None:
            self.set_temperature(task.temperature)
        order = rng.permutation(len(cands))
        for k in order[:4]:
            q0 = cands[k].copy()
            q0[0] *= self.scale  # nominal d0 as true travel
            try:
                eq = self.solve(task.target, task.normal, task.kind, q0, task.half_angle, force)
                break
            except NotConverged:
                continue
        else:
            raise ArmcalError(f"{where}: the true arm's IK did not converge")
        return self.record(task.index, task.label, task.kind, eq, task.normal, rng, task.time,
                           force)


# ------------------------------------------------------------------- explicit plans (plan)
def _explicit(scenario: Scenario, target) -> bool:
    return any(a.name == target.placement and a.plan == "explicit" for a in scenario.artifacts)


def explicit_group(scenario: Scenario, target, ball_radius: float, max_shank: float):
    """The explicit touches on one sphere or cone label of ``scenario`` (``target``: a layout
    SphereTarget / PointTarget), in file order: (normals (K, 3), probe-centre targets (K, 3),
    kind, largest shank angle [rad], postures (K,))."""
    art = next(a for a in scenario.artifacts if a.name == target.placement)
    part = target.label[len(art.name) + 1:] if target.label != art.name else ""
    mine = [t for t in art.touches if t.sphere == part]
    postures = [Posture(t.d0_mm * 1e-3, t.elbow, t.wrist) for t in mine]
    if hasattr(target, "radius"):
        normals = np.array([t.direction for t in mine], float).reshape(-1, 3)
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        targets = target.centre + (target.radius + ball_radius) * normals
        return normals, targets, "sphere", max_shank, postures
    normals = np.tile(target.axis, (len(mine), 1))
    targets = np.tile(target.point, (len(mine), 1))
    return normals, targets, "point", min(max_shank, np.pi / 2 - target.half_angle), postures


def explicit_candidate(args, posture: Posture, search: dict, where: str) -> np.ndarray:
    """(1, 4) the nominal configuration of an explicit posture; ArmcalError if infeasible."""
    q = posture_configuration(*args, posture, **search)
    if q is None:
        raise ArmcalError(
            f"{where}: the posture d0 = {posture.d0 * 1e3:.3f} mm, elbow {posture.elbow:+d}, "
            f"wrist {posture.wrist:+d} is not feasible (reach, joint limits, stylus angle or "
            "collision)"
        )
    return q[None, :]


# ------------------------------------------------------------------------------ parallel
_PROBER: Prober | None = None


def _init_worker(scenario: Scenario, seed: int) -> None:
    """Pool worker: one BLAS thread, and the prober of the scenario's world (the frozen
    scenario arrives pickled as it is: nothing is re-read)."""
    for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[v] = "1"
    global _PROBER
    _PROBER = Prober(build_world(scenario, seed))


def _run_chunk(tasks):
    out = []
    for t in tasks:
        try:
            out.append(_PROBER.run(t))
        except ArmcalError as e:
            return ("error", str(e))
    return ("ok", out)


@dataclass(frozen=True)
class SimResult:
    """A simulated dataset in memory (SI); see :func:`simulate_scenario`."""

    world: World
    touches: tuple[TouchRecord, ...]
    seconds: float

    @property
    def labels(self) -> np.ndarray:
        return np.array([t.label for t in self.touches], dtype=object)

    def _stack(self, attr):
        return np.array([getattr(t, attr) for t in self.touches], dtype=float)

    @property
    def measured(self) -> np.ndarray:
        """(N, 4) encoder readings (d0 [m], theta [rad])."""
        return self._stack("measured")

    @property
    def joints_true(self) -> np.ndarray:
        return self._stack("joints_true")

    @property
    def tips(self) -> np.ndarray:
        return self._stack("tip")

    @property
    def deflections(self) -> np.ndarray:
        return self._stack("deflection")

    @property
    def times(self) -> np.ndarray | None:
        """(N,) the touches' time stamps [s] when the dataset file records them (a thermal
        drift is on: :func:`sim.dataset.dataset_bytes`), else None."""
        if getattr(self.world, "thermal", None) is None:
            return None
        return self._stack("time")

    def probes(self):
        from armcal.calib.io.data import ProbeData

        return ProbeData(self.labels, self.measured,
                         f"{self.world.scenario.source}: simulated touches", time_s=self.times)

    def truth(self) -> dict:
        from .truth import truth_dict

        return truth_dict(self.world)


def simulate_scenario(
    scenario: Scenario, seed: int | None = None, workers: int | None = None, progress: bool = False
) -> SimResult:
    """Simulate every touch of ``scenario``. Results are identical for any ``workers``."""
    t0 = time.perf_counter()
    world = build_world(scenario, seed)
    tasks = touch_tasks(world)
    workers = scenario.workers if workers is None else int(workers)
    workers = max(1, min(workers, len(tasks)))
    bar = None
    if progress and sys.stderr.isatty():  # a bar on a terminal; a log gets only the lines
        from tqdm import tqdm

        bar = tqdm(
            total=len(tasks),
            file=sys.stderr,
            desc=f"simulate {scenario.name}",
            unit="touch",
            leave=False,
        )
    records: list[TouchRecord] = []
    if workers == 1:
        prober = Prober(world)
        for t in tasks:
            records.append(prober.run(t))
            if bar:
                bar.update()
    else:
        size = max(1, min(32, len(tasks) // (4 * workers)))
        chunks = [tasks[i : i + size] for i in range(0, len(tasks), size)]
        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
        with ctx.Pool(
            workers, _init_worker, (scenario, world.seed)
        ) as pool:
            for status, out in pool.imap(_run_chunk, chunks):
                if status == "error":
                    raise ArmcalError(out)
                records.extend(out)
                if bar:
                    bar.update(len(out))
    if bar:
        bar.close()
    records = session_readings(world, records)
    return SimResult(world, tuple(records), time.perf_counter() - t0)


def session_readings(world: World, records: list[TouchRecord]) -> list[TouchRecord]:
    """The readings of consecutive touches with joint play (models.hysteresis): each joint's
    encoder reads its shaft, which the moves into the touches (the previous touch's retract
    along its normal, the approach along this one's inward normal) have left up to half the
    play off the link. Without play the records are returned as they are."""
    play = world.play
    if play is None or not records:
        return list(records)
    q = np.array([r.joints_true for r in records])
    a = np.array([r.approach for r in records])
    offsets = play.offsets(touch_paths(q, a, play.approach))
    noise = np.array([r.noise for r in records])
    measured = world.encoders.read_with(q + offsets, noise)
    return [replace(r, measured=m) for r, m in zip(records, measured, strict=True)]


# ------------------------------------------------------------------- articulated touches
#: the IK branches of :meth:`NominalArm.ik`, index 2 * wrist + elbow: wrist 0 is theta3 >= 0,
#: elbow 0 the first elbow solution
BRANCHES = ("wrist +, elbow +", "wrist +, elbow -", "wrist -, elbow +", "wrist -, elbow -")


def articulations(world: World, target, normal, d0, max_shank: float) -> np.ndarray:
    """Nominal joints (K, 4, 4) reaching probe-centre ``target`` (3,) [m] at nominal column
    heights ``d0`` (K,) [m] in each IK branch (:data:`BRANCHES`), NaN where that articulation
    breaks the planner's rules: joint ranges and margins, the theta3 and elbow
    singularities, the stylus within ``max_shank`` [rad] of the outward ``normal`` (3,),
    every link and the stylus clear of the world's obstacles."""
    arm, pl = world.nominal_arm(), world.scenario.planner
    d0 = np.atleast_1d(np.asarray(d0, float))
    q = arm.ik(np.asarray(target, float), d0)  # (K, 4 branches, 4)
    cm, jm = pl.column_margin_mm * 1e-3, np.radians(pl.joint_margin_deg)
    r = arm.ranges
    with np.errstate(invalid="ignore"):
        ok = ~np.isnan(q).any(-1)
        ok &= (d0[:, None] >= r[0, 0] + cm) & (d0[:, None] <= r[0, 1] - cm)
        ok &= np.all((q[..., 1:] > r[1:, 0] + jm) & (q[..., 1:] < r[1:, 1] - jm), -1)
        ok &= np.abs(np.sin(q[..., 3])) > 0.1
    idx = np.nonzero(ok)
    pts, rad, kind, _, u = arm.points(q[idx])
    good = (-u @ np.asarray(normal, float)) >= np.cos(max_shank)
    dist = world.layout.obstacles.distance(pts[good]) - rad
    need = np.where(kind == 3, 0.2e-3, pl.clearance_mm * 1e-3)
    good[good] = np.all(dist >= need, axis=-1)
    ok[idx] = good
    q[~ok] = np.nan
    return q


def touch_articulated(prober: Prober, target, normal, branch: int, d0: float,
                      rng: np.random.Generator, label: str, kind: str = "sphere",
                      index: int = 0, max_shank: float | None = None) -> TouchRecord:
    """One touch of ``target`` (3,) [m] (outward surface ``normal`` (3,)) by the true,
    loaded arm in a requested articulation: IK ``branch`` (:data:`BRANCHES`) at nominal
    column height ``d0`` [m]; readings drawn from ``rng``. ``max_shank`` [rad] defaults to
    the scenario's. Raises ArmcalError when the articulation is not feasible
    (:func:`articulations`) or the true arm leaves it."""
    w = prober.world
    if max_shank is None:
        max_shank = np.radians(w.scenario.probe.max_shank_angle_deg)
    target, normal = np.asarray(target, float), np.asarray(normal, float)
    q0 = articulations(w, target, normal, [d0], max_shank)[0, branch]
    where = (f"{w.scenario.source}: {label!r} touch {index}: {BRANCHES[branch]} at "
             f"d0 = {d0 * 1e3:.1f} mm")
    if np.isnan(q0).any():
        raise ArmcalError(f"{where}: this articulation does not reach "
                          f"{np.round(target * 1e3, 1).tolist()} mm")
    start = q0.copy()
    start[0] *= prober.scale  # nominal d0 as true travel
    try:
        force = probe_forces(w, normal, rng)[0]
        eq = prober.solve(target, normal, kind, start, _half_angle(w, label), force)
    except NotConverged:
        raise ArmcalError(f"{where}: the true arm's IK did not converge") from None
    if np.max(np.abs(eq.joints[1:] - q0[1:])) > 0.1:
        raise ArmcalError(f"{where}: the true arm's IK left the requested branch")
    return prober.record(index, label, kind, eq, normal, rng, force=force)


def _half_angle(world: World, label: str) -> float:
    """Half-angle [rad] of the cone seat ``label`` of the world's layout (0 if none)."""
    return next((p.half_angle for p in world.layout.points if p.label == label), 0.0)
