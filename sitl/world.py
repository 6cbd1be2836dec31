"""The simulated world behind the board: plant, disturbance pulses and the navigation unit.

``advance(command)`` runs one control period of physics (fixed-step RK4 at the physics rate, the
command held: zero-order hold); ``sample()`` is the navigation sample for the current tick. A scenario
with a ``[ground]`` gets ground contact (``sitl.ground``); its touchdowns and lift-offs are kept in
``contact_events`` (sim time, kind, speeds) for the board to report and for tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fcstack.core.params import Scenario, Vehicle
from fcstack.core.quat import quat_from_euler
from fcstack.core.types import NavSample, PlantState
from sitl import batch_kernel
from sitl.ground import ContactEvent, GroundContact
from sitl.plant import Plant
from sitl.sensors import NavSensor


@dataclass(frozen=True, slots=True)
class WorldContact:
    """A contact event at simulated time ``t_s``."""

    t_s: float
    event: ContactEvent


def initial_state(vehicle: Vehicle, scenario: Scenario) -> PlantState:
    q = quat_from_euler(*scenario.init_euler_rad)
    if scenario.init_motors == "hover":
        om = vehicle.hover_omega_rad_s
    elif scenario.init_motors == "thrust":
        om = math.sqrt(scenario.trajectory.params["thrust_n"] / (4.0 * vehicle.kt))
    else:
        om = 0.0
    return PlantState(scenario.init_pos_ned_m, scenario.init_vel_ned_m_s, q, scenario.init_omega_body_rad_s,
                      (om, om, om, om), (0.0, 0.0, 0.0, 0.0))


_NO_EXTERNAL = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


class World:
    def __init__(self, vehicle: Vehicle, scenario: Scenario, boot_ms: int = 0, nav_rng=None):
        self.plant = Plant(vehicle)
        self.contact = None if scenario.ground is None else GroundContact(
            self.plant, scenario.ground.z_ned_m, vehicle.contact.friction_coeff)
        self.contact_events: list[WorldContact] = []  # since the board last took them
        self.scenario = scenario
        self._x = initial_state(vehicle, scenario).to_array()  # the integrator's flat layout
        self.sensor = NavSensor(scenario, self.state, nav_rng)
        self.period_ms = 1000 // scenario.control_hz
        self.substeps = scenario.substeps
        self.dt_phys = 1.0 / scenario.physics_hz
        # In the air and with numba installed (fcstack[fast]), the period's RK4 substeps run compiled.
        self._kernel = (batch_kernel.PeriodKernel(self.plant.constants, self.substeps, self.dt_phys)
                        if batch_kernel.AVAILABLE and self.contact is None else None)
        self.boot_ms = boot_ms
        self.tick = 0
        self.pulses = [(p.kind == "force_earth", p.value, p.start_s, p.start_s + p.duration_s)
                       for p in scenario.pulses]

    @property
    def state(self) -> PlantState:
        """The true state now."""
        return PlantState.from_array(self._x)

    @property
    def rotor_rad_s(self) -> tuple[float, float, float, float]:
        x = self._x
        return (x[13], x[14], x[15], x[16])

    @property
    def t_s(self) -> float:
        return self.tick * self.period_ms / 1000.0

    @property
    def time_boot_ms(self) -> int:
        return self.boot_ms + self.tick * self.period_ms

    def _external(self, t: float):
        f = [0.0, 0.0, 0.0]
        m = [0.0, 0.0, 0.0]
        for is_force, value, t0, t1 in self.pulses:
            if t0 <= t < t1:
                tgt = f if is_force else m
                for i in range(3):
                    tgt[i] += value[i]
        return f, m

    @property
    def on_ground(self) -> bool:
        return self.contact is not None and self.contact.on_ground(self._x)

    def _pulse_live(self, t0: float) -> bool:
        """Whether a pulse may act during the period from ``t0`` (a superset: ``_external`` decides exactly)."""
        t1 = t0 + self.substeps * self.dt_phys
        return any(p0 <= t1 and p1 > t0 for _, _, p0, p1 in self.pulses)

    def advance(self, omega_cmd_rad_s) -> None:
        x, contact, dt = self._x, self.contact, self.dt_phys
        t0 = self.t_s
        # Most periods have no pulse: their external force and moment are zeros, added as zeros.
        live = bool(self.pulses) and self._pulse_live(t0)
        if self._kernel is not None:  # in the air, compiled: the same doubles as the loop below
            external = [self._external(t0 + k * dt) for k in range(self.substeps)] if live else None
            self._x = self._kernel.advance(x, omega_cmd_rad_s, external)
            self.tick += 1
            self.sensor.record(self.state)
            return
        step = self.plant.step_array if contact is None else contact.step_array
        for k in range(self.substeps):
            f, m = self._external(t0 + k * dt) if live else _NO_EXTERNAL
            x = step(x, omega_cmd_rad_s, dt, f, m)
            if contact is not None and contact.events:
                self.contact_events.extend(WorldContact(t0 + k * dt + e.dt_s, e) for e in contact.events)
        self._x = x
        self.tick += 1
        self.sensor.record(self.state)

    def sample(self) -> NavSample:
        pos, vel, q, w = self.sensor.measure()
        return NavSample(self.time_boot_ms, pos, vel, q, w)

    def finite(self) -> bool:
        # One sum instead of 21 tests: inf or nan anywhere makes it inf or nan (inf - inf is nan).
        return math.isfinite(sum(self._x))
