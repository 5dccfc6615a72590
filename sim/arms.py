"""Any arm: the paper's 1P3R arm has its own simulator (:mod:`armcal.sim.world`,
:mod:`armcal.sim.probing`), every arm read from a file the chain simulator
(:mod:`armcal.sim.chain`). These entry points choose by the scenario's ``arm``."""

from __future__ import annotations

from armcal.scenarios.schema import Scenario

from .chain.probing import simulate_chain
from .chain.world import ChainWorld, build_chain_world, is_paper_arm
from .probing import SimResult
from .probing import simulate_scenario as simulate_paper_arm
from .world import World
from .world import build_world as build_paper_world


def build_world(scenario: Scenario, seed: int | None = None) -> World | ChainWorld:
    """The drawn true arm of ``scenario`` (``seed`` overrides ``scenario.seed``)."""
    if is_paper_arm(scenario):
        return build_paper_world(scenario, seed)
    return build_chain_world(scenario, seed)


def simulate_scenario(scenario: Scenario, seed: int | None = None, workers: int | None = None,
                      progress: bool = False) -> SimResult:
    """Simulate every touch of ``scenario``; results are identical for any ``workers``."""
    if is_paper_arm(scenario):
        return simulate_paper_arm(scenario, seed, workers, progress)
    return simulate_chain(scenario, seed, workers, progress)
