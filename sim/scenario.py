"""Scenario loading (re-exported from :mod:`scenarios.config`)."""

from scenarios.config import Scenario, load_scenario, scenario_from_dict

__all__ = ["Scenario", "load_scenario", "scenario_from_dict"]
