"""mrpp-mj application layer: scenarios, reports, figures and the command line."""

from mrpp_mj.scenario import Scenario, SimulationSpec, load_scenario, parse_scenario

__version__ = "0.1.0"

__all__ = ["Scenario", "SimulationSpec", "__version__", "load_scenario", "parse_scenario"]
