"""Scenarios: validated data describing a study."""

from quadtrack.scenario.paper import (
    InitialState,
    MetricSettings,
    Scenario,
    SimulationSettings,
    paper_scenario,
    parse_override,
)

__all__ = [
    "InitialState",
    "MetricSettings",
    "Scenario",
    "SimulationSettings",
    "paper_scenario",
    "parse_override",
]
