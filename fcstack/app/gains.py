"""``fcstack gains check``: a gain set's linearized margins from its files (the analysis is
``fcstack.control.analysis``; the same stability test guards parameter changes in flight)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.analysis import Delays, GainsReport, check_gains


def gains_check(gains: str | Path, vehicle: str | Path | None = None, scenario: str | Path | None = None) -> GainsReport:
    """The report for a gains file (or built-in name), with the vehicle file and, if given, the sensor delays
    and control rate of a scenario (otherwise no delays, 250 Hz). Bad files raise ``ConfigError``."""
    v, g = load_vehicle(vehicle), load_gains(gains)
    delays, hz = Delays(), 250
    if scenario is not None:
        sc = load_scenario(scenario)
        delays = Delays(sc.delay_position_s, sc.delay_velocity_s, sc.delay_attitude_s, sc.delay_rate_s)
        hz = sc.control_hz
    return check_gains(v, g, delays, hz)


def report_dict(r: GainsReport) -> dict:
    """The report as plain data (for JSON)."""
    return {**dataclasses.asdict(r), "stable": r.stable}
