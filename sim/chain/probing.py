"""Probing an arm read from a file: the solve of each touch and whole-scenario runs.

The touches are the 1P3R arm's (:func:`armcal.sim.probing.touch_tasks`: the artifacts' plans,
in file order); each is solved as there -- the planner's posture on the nominal arm
(:mod:`armcal.sim.chain.planner`), then the true, loaded, compliant arm in MuJoCo from it
(:mod:`armcal.sim.chain.statics`) -- and read by the arm's encoders. Records are
:class:`armcal.sim.probing.TouchRecord` with one entry per joint (``travel``: the first
prismatic joint's true travel, 0 without one).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import time

import numpy as np

from armcal.calib.errors import ArmcalError
from armcal.scenarios.schema import Scenario

from ..probing import (
    SimResult,
    TouchRecord,
    TouchTask,
    session_readings,
    touch_tasks,
    touch_with_ball_form,
)
from ..statics import NotConverged
from ..world import stream
from .planner import candidates
from .statics import ChainSolver
from .world import ChainWorld, build_chain_world

#: postures searched (each a new search) the true arm's IK is tried from before a touch fails
TRIES = 4


class ChainProber:
    """Solves touches of one world (one MjData: one per process)."""

    def __init__(self, world: ChainWorld):
        self.world = world
        self.solver = ChainSolver(world.spec().compile(), world.arm.joint_names)
        self.nominal = world.nominal_arm()
        self.scales = world.travel_scales
        kinds = world.arm.joint_kinds
        self._travel = kinds.index("prismatic") if "prismatic" in kinds else -1
        if world.thermal is not None:
            self.set_temperature(world.thermal.offset)

    def set_temperature(self, dt: float) -> None:
        """Expand the true arm's links to ``dt`` [K] above the reference (models.thermal):
        every body offset by its link's factor, a prismatic joint's travel per reading by
        the factor of the link it slides on."""
        s = self.world.thermal.scales(dt)
        self.solver.set_length_scales(s)
        self.scales = self.world.travel_scales * np.where(
            np.array(self.world.arm.joint_kinds) == "prismatic", s[:-1], 1.0)

    def solve(self, task: TouchTask, q0):
        """The true arm's equilibrium touching the task's target (a round ball's centre)
        with the probe force along its normal; a ball form error moves the target by the
        ball's radius error in the contact direction (models.ballform)."""
        return touch_with_ball_form(self.solver, self.world.ball_form, task.target,
                                    self.world.force * task.normal, task.normal, task.kind,
                                    task.half_angle, q0)

    def search(self, task: TouchTask, rng: np.random.Generator) -> np.ndarray:
        """Feasible nominal postures (K, n) for the task (the planner's rules)."""
        pl = self.world.scenario.planner
        return candidates(self.nominal, task.target, task.normal, self.world.layout.obstacles,
                          rng, n_starts=pl.candidates, max_shank=task.max_shank,
                          clearance=pl.clearance_mm * 1e-3, stylus_clearance=0.2e-3,
                          column_margin=pl.column_margin_mm * 1e-3,
                          joint_margin=np.radians(pl.joint_margin_deg))

    def run(self, task: TouchTask) -> TouchRecord:
        w = self.world
        rng = stream(w.seed, 2, task.placement, task.touch)
        where = (f"{w.scenario.source}: placement {task.label!r} touch {task.touch} "
                 f"(normal {np.round(task.normal, 3).tolist()})")
        force = w.force * task.normal
        if w.thermal is not None:
            self.set_temperature(task.temperature)
        for _ in range(TRIES):
            cands = self.search(task, rng)
            if not len(cands):
                raise ArmcalError(f"{where}: unreachable: no collision-free posture of "
                                  f"{w.arm.name} with the stylus within "
                                  f"{np.degrees(task.max_shank):.0f} deg of the normal; move "
                                  "the artifact or shrink its cap")
            try:
                eq = self.solve(task, cands[0] * self.scales)
                break
            except NotConverged:
                continue
        else:
            raise ArmcalError(f"{where}: the true arm's IK did not converge")
        return self.record(task, eq, force, rng)

    def record(self, task: TouchTask, eq, force, rng) -> TouchRecord:
        """The touch's record: readings of its true joints with draws from ``rng``."""
        w = self.world
        joints_true = eq.joints / self.scales
        noise = w.encoders.draw_noise((), rng)
        measured = w.encoders.read_with(joints_true, noise)
        rigid = self.solver.rigid_tip(eq.joints)
        travel = float(eq.joints[self._travel]) if self._travel >= 0 else 0.0
        approach = (self.solver.approach(eq.joints, eq.compliance, task.normal) / self.scales
                    if w.play is not None else None)
        return TouchRecord(task.index, task.label, task.kind, measured, joints_true, travel,
                           eq.tip, eq.tip - rigid, force, task.normal, eq.iterations,
                           eq.compliance.copy(), noise, approach, task.time)


class ChainSimResult(SimResult):
    """A simulated dataset of an arm read from a file: its truth is the chain's."""

    def truth(self) -> dict:
        from .truth import chain_truth_dict

        return chain_truth_dict(self.world)


# ------------------------------------------------------------------------------ parallel
_PROBER: ChainProber | None = None


def _init_worker(scenario_dict, source, seed):
    for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[v] = "1"
    from armcal.scenarios.schema import scenario_from_dict

    global _PROBER
    _PROBER = ChainProber(build_chain_world(scenario_from_dict(scenario_dict, source), seed))


def _run_chunk(tasks):
    out = []
    for t in tasks:
        try:
            out.append(_PROBER.run(t))
        except ArmcalError as e:
            return ("error", str(e))
    return ("ok", out)


def _run_pool(world: ChainWorld, tasks: list, workers: int, bar) -> list[TouchRecord]:
    size = max(1, min(32, len(tasks) // (4 * workers)))
    chunks = [tasks[i:i + size] for i in range(0, len(tasks), size)]
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    sc = world.scenario
    records: list[TouchRecord] = []
    with ctx.Pool(workers, _init_worker, (sc.to_dict(), sc.source, world.seed)) as pool:
        for status, out in pool.imap(_run_chunk, chunks):
            if status == "error":
                raise ArmcalError(out)
            records.extend(out)
            if bar:
                bar.update(len(out))
    return records


def simulate_chain(scenario: Scenario, seed: int | None = None, workers: int | None = None,
                   progress: bool = False) -> ChainSimResult:
    """Simulate every touch of ``scenario`` (an arm file). Identical for any ``workers``."""
    t0 = time.perf_counter()
    world = build_chain_world(scenario, seed)
    tasks = touch_tasks(world)
    workers = scenario.workers if workers is None else int(workers)
    workers = max(1, min(workers, len(tasks)))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), file=sys.stderr, desc=f"simulate {scenario.name}",
                   unit="touch", leave=False)
    if workers == 1:
        prober = ChainProber(world)
        records = []
        for t in tasks:
            records.append(prober.run(t))
            if bar:
                bar.update()
    else:
        records = _run_pool(world, tasks, workers, bar)
    if bar:
        bar.close()
    records = session_readings(world, records)
    return ChainSimResult(world, tuple(records), time.perf_counter() - t0)
