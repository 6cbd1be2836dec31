"""Parameter files (vehicle, gains, trajectory, scenario): TOML in, ``fcstack.core.params`` dataclasses out."""

from fcstack.config.dump import gains_toml
from fcstack.config.errors import ConfigError
from fcstack.config.load import (
    GAINS_NAMES,
    SCENARIO_NAMES,
    TRAJECTORY_KINDS,
    load_gains,
    load_scenario,
    load_trajectory,
    load_vehicle,
    parse_trajectory,
)

__all__ = ["GAINS_NAMES", "SCENARIO_NAMES", "TRAJECTORY_KINDS", "ConfigError", "gains_toml", "load_gains", "load_scenario", "load_trajectory",
           "load_vehicle", "parse_trajectory"]
