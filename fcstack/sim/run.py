"""In-process closed loop: the controller flying the SITL world, no network. Used by ``fcstack case``.

The controller sees exactly what the SITL would send over MAVLink (float32 on the wire), so a case
run in-process and the same scenario flown over UDP in lockstep give identical motor commands.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

from fcstack.control.tlc import TlcController
from fcstack.core.params import Gains, Scenario, Vehicle
from fcstack.core.quat import attitude_error_xi, quat_from_euler
from fcstack.core.types import NavSample
from fcstack.link.nav import unit_quaternion
from fcstack.sim.trace import Trace
from fcstack.trajectory import make_reference
from sitl.world import World

_F32 = struct.Struct("<f")


def f32(x: float) -> float:
    """Round to float32, as a value crossing the MAVLink wire is."""
    return _F32.unpack(_F32.pack(x))[0]


def wire_sample(s: NavSample) -> NavSample:
    """The sample as the companion sees it after the wire: float32 fields, the quaternion renormalized
    by the same function as ``NavAssembler``."""
    return NavSample(
        s.time_boot_ms,
        tuple(f32(v) for v in s.pos_ned_m),
        tuple(f32(v) for v in s.vel_ned_m_s),
        unit_quaternion(*(f32(v) for v in s.q_body_to_ned)),
        tuple(f32(v) for v in s.omega_body_rad_s),
    )


@dataclass
class RunResult:
    scenario: str
    attitude_law: str
    structure: str
    trace: Trace
    saturated_steps: int
    nonfinite: bool
    cut_steps: dict = field(default_factory=dict)  # steps that cut roll_pitch, yaw, thrust (motors.CUT_LEVELS)

    @property
    def commands(self) -> list:
        """Every motor command as the plant received it (float32), in order."""
        return self.trace.cmd


def run_scenario(
    vehicle: Vehicle,
    gains: Gains,
    scenario: Scenario,
    attitude_law: str = "quaternion",
    structure: str | None = None,
    duration_s: float | None = None,
    recorder=None,
    world: World | None = None,
) -> RunResult:
    """Fly ``scenario`` in-process. A ``recorder`` (a ``FlightTap`` with a ``controller`` slot, such as
    ``fcstack.runtime.record.Recorder``) sees every step as it does in a flight over MAVLink, so a case run
    can be logged and replayed. ``world``: a prepared world for ``scenario`` (e.g. a plant other than the
    controller's ``vehicle``, as in a campaign)."""
    structure = structure or scenario.structure or gains.structure
    ctrl = TlcController(vehicle, gains, scenario.control_hz, scenario.mode, attitude_law, structure)
    if recorder is not None:
        recorder.controller = ctrl
    world = world or World(vehicle, scenario)
    reference = make_reference(scenario.trajectory)
    n = round((duration_s or scenario.duration_s) * scenario.control_hz)
    tr = Trace()
    nonfinite = False
    outer = ctrl.att_outer if attitude_law == "quaternion" else ctrl.euler_outer
    for _ in range(n + 1):
        t = world.t_s
        ref = reference(t)
        nav = wire_sample(world.sample())
        raw = ctrl.step(nav, ref, t)
        if recorder is not None:
            recorder.step(t, nav, ref, t, raw)
        # The command crosses the wire as float32, and the plant is driven by what arrives.
        cmd = (f32(raw[0]), f32(raw[1]), f32(raw[2]), f32(raw[3]))
        x = world.state
        q_true = x.q_body_to_ned
        q_com = ctrl.q_com if ref.euler_rad is None else quat_from_euler(*ref.euler_rad)
        tr.t.append(t)
        tr.pos.append(x.pos_ned_m)
        tr.vel.append(x.vel_ned_m_s)
        tr.q.append(q_true)
        tr.omega.append(x.omega_body_rad_s)
        tr.rotor.append(x.rotor_rad_s)
        tr.ref_pos.append(ref.pos_ned_m)
        tr.ref_vel.append(ref.vel_ned_m_s)
        tr.q_com.append(q_com)
        tr.euler_com.append(ref.euler_rad)
        tr.omega_com.append(outer.omega_com)
        tr.moment_com.append(ctrl.att_inner.m_com)
        tr.force_com.append(tuple(ctrl.pos_inner.f_com))
        tr.xi.append(attitude_error_xi(q_true, q_com))
        tr.cmd.append(cmd)
        w = x.omega_body_rad_s
        if not world.finite() or abs(w[0]) + abs(w[1]) + abs(w[2]) > 1e3:
            nonfinite = True
            break
        world.advance(cmd)
    return RunResult(scenario.name, attitude_law, structure, tr, ctrl.motors.saturated_count, nonfinite,
                     ctrl.motors.cut_steps())
