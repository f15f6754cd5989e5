"""Scenario files: schema ``mrpp-mj/scenario/1``."""

from mrpp_mj.scenario.schema import (
    SCENARIO_SCHEMA,
    Fault,
    MonitorSpec,
    Scenario,
    SimulationSpec,
    load_scenario,
    parse_scenario,
)

__all__ = [
    "SCENARIO_SCHEMA",
    "Fault",
    "MonitorSpec",
    "Scenario",
    "SimulationSpec",
    "load_scenario",
    "parse_scenario",
]
