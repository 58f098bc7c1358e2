"""Scenarios: validated data describing a study."""

from quadtrack.scenario.builtin import BUILTIN_SCENARIOS, load_scenario
from quadtrack.scenario.paper import (
    InitialState,
    MetricSettings,
    Scenario,
    SimulationSettings,
    paper_scenario,
    parse_override,
)
from quadtrack.scenario.realism import ActuationSettings, MismatchSettings, PlantSettings

__all__ = [
    "BUILTIN_SCENARIOS",
    "ActuationSettings",
    "InitialState",
    "MetricSettings",
    "MismatchSettings",
    "PlantSettings",
    "Scenario",
    "SimulationSettings",
    "load_scenario",
    "paper_scenario",
    "parse_override",
]
