"""Simulator speed: touches per second on the compliant arm, one process, one thread.

Baseline of the same run: the previous path, the planner's candidate filter in numpy
(:func:`numpy_candidates`: link points from ``NominalArm.points``, then
``Obstacles.distance`` over all of them) instead of the compiled
:func:`armcal.sim.collision.arm_clear` (the same decisions bit for bit, so the same touches).
"""

from __future__ import annotations

import time

import numpy as np

from armcal.sim.planner import ik_candidates


def numpy_candidates(arm, target, normal, obstacles, rng, *, n_heights, max_shank, clearance,
                     stylus_clearance, column_margin, joint_margin, shank_axis=None,
                     dense=False):
    """The planner's candidates as they were computed before (numpy throughout)."""
    q = ik_candidates(arm, target, rng, n_heights=n_heights, column_margin=column_margin,
                      joint_margin=joint_margin, dense=dense)
    if not len(q):
        return q
    pts, rad, kind, tip, u = arm.points(q)
    axis = normal if shank_axis is None else shank_axis
    ok = (-u @ axis) >= np.cos(max_shank)
    q, pts = q[ok], pts[ok]
    if not len(q):
        return q
    dist = obstacles.distance(pts) - rad
    need = np.where(kind == 3, stylus_clearance, clearance)
    return q[np.all(dist >= need, axis=1)]


def _touches_per_s(prober, tasks, min_seconds: float) -> float:
    for t in tasks[:10]:  # warm-up (JIT)
        prober.run(t)
    n, t0 = 0, time.perf_counter()
    while True:
        for t in tasks:
            prober.run(t)
        n += len(tasks)
        dt = time.perf_counter() - t0
        if dt >= min_seconds:
            return n / dt


def chain_prober(name: str):
    """(prober, touches) of a built-in scenario of an arm file (the chain simulator)."""
    from armcal.scenarios.schema import load_scenario
    from armcal.sim.chain.probing import ChainProber
    from armcal.sim.chain.world import build_chain_world
    from armcal.sim.probing import touch_tasks

    world = build_chain_world(load_scenario(name))
    return ChainProber(world), touch_tasks(world)


def run(min_seconds: float = 1.0) -> dict:
    from armcal.scenarios.schema import load_scenario
    from armcal.sim import probing
    from armcal.sim.world import build_world

    world = build_world(load_scenario("compliant"))
    prober = probing.Prober(world)
    tasks = probing.touch_tasks(world)
    arm7, tasks7 = chain_prober("aacmm7-realistic")  # 7 axes, every out-of-span effect on
    arm7i, tasks7i = chain_prober("aacmm7")  # 7 axes, in-span errors
    compiled = probing.candidates
    best, base, best7, best7i = 0.0, 0.0, 0.0, 0.0
    try:
        for _ in range(2):  # alternate, best of two each (shared machine)
            best = max(best, _touches_per_s(prober, tasks, min_seconds))
            best7 = max(best7, _touches_per_s(arm7, tasks7, min_seconds))
            best7i = max(best7i, _touches_per_s(arm7i, tasks7i, min_seconds))
            probing.candidates = numpy_candidates
            base = max(base, _touches_per_s(prober, tasks, min_seconds))
            probing.candidates = compiled
    finally:
        probing.candidates = compiled
    return {"touches_per_s": best, "touches_per_s_numpy_planner": base,
            "touches_speedup_vs_numpy_planner": best / base, "touches_threads": 1,
            "touches_per_s_aacmm7": best7, "touches_aacmm7_vs_paper_arm": best7 / best,
            "touches_per_s_aacmm7_inspan": best7i}


if __name__ == "__main__":
    import json

    print(json.dumps(run()))
