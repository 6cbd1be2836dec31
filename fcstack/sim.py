"""In-process closed loop: the controller flying the SITL world, no network. Used by ``fcstack case``.

The controller sees exactly what the SITL would send over MAVLink (float32 on the wire), so a case
run in-process and the same scenario flown over UDP in lockstep give identical motor commands.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

from fcstack.control.tlc import TlcController
from fcstack.link.nav import unit_quaternion
from fcstack.params import Gains, Scenario, Vehicle
from fcstack.quat import attitude_error_xi, qconj, qmul, quat_from_euler, same_hemisphere
from fcstack.trajectory import make_reference
from fcstack.types import NavSample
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
class Trace:
    """Time series of one run, at the control rate (lists of tuples)."""

    t: list = field(default_factory=list)
    pos: list = field(default_factory=list)
    vel: list = field(default_factory=list)
    q: list = field(default_factory=list)
    omega: list = field(default_factory=list)
    rotor: list = field(default_factory=list)
    ref_pos: list = field(default_factory=list)
    ref_vel: list = field(default_factory=list)
    q_com: list = field(default_factory=list)
    omega_com: list = field(default_factory=list)
    cmd: list = field(default_factory=list)
    moment_com: list = field(default_factory=list)
    force_com: list = field(default_factory=list)
    xi: list = field(default_factory=list)
    euler_com: list = field(default_factory=list)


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
    """Fly ``scenario`` in-process. A ``recorder`` (``fcstack.runtime.record.Recorder``) sees every step as
    it does in a flight over MAVLink, so a case run can be logged and replayed. ``world``: a prepared
    world for ``scenario`` (e.g. a plant other than the controller's ``vehicle``, as in a campaign)."""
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
            recorder.tap("step", t, (nav, ref, t, raw))
        # The command crosses the wire as float32, and the plant is driven by what arrives.
        cmd = (f32(raw[0]), f32(raw[1]), f32(raw[2]), f32(raw[3]))
        x = world.state
        q_true = (x[6], x[7], x[8], x[9])
        q_com = ctrl.q_com if ref.euler_rad is None else quat_from_euler(*ref.euler_rad)
        tr.t.append(t)
        tr.pos.append((x[0], x[1], x[2]))
        tr.vel.append((x[3], x[4], x[5]))
        tr.q.append(q_true)
        tr.omega.append((x[10], x[11], x[12]))
        tr.rotor.append((x[13], x[14], x[15], x[16]))
        tr.ref_pos.append(ref.pos_ned_m)
        tr.ref_vel.append(ref.vel_ned_m_s)
        tr.q_com.append(q_com)
        tr.euler_com.append(ref.euler_rad)
        tr.omega_com.append(outer.omega_com)
        tr.moment_com.append(ctrl.att_inner.m_com)
        tr.force_com.append(tuple(ctrl.pos_inner.f_com))
        tr.xi.append(attitude_error_xi(q_true, q_com))
        tr.cmd.append(cmd)
        if not world.finite() or abs(x[10]) + abs(x[11]) + abs(x[12]) > 1e3:
            nonfinite = True
            break
        world.advance(cmd)
    return RunResult(scenario.name, attitude_law, structure, tr, ctrl.motors.saturated_count, nonfinite,
                     ctrl.motors.cut_steps())


# --- figures of merit ----------------------------------------------------------------------------------


def _window(tr: Trace, t0: float, t1: float = math.inf) -> range:
    return range(next((i for i, t in enumerate(tr.t) if t >= t0), len(tr.t)),
                 next((i for i, t in enumerate(tr.t) if t > t1), len(tr.t)))


def divergence(r: RunResult, threshold: float = 0.5) -> tuple[bool, float | None]:
    """Diverged: xi above the threshold after first converging below it, or a non-finite state."""
    converged = False
    for t, xi in zip(r.trace.t, r.trace.xi):
        if not math.isfinite(xi):
            return True, t
        if xi < threshold:
            converged = True
        elif converged:
            return True, t
    if r.nonfinite:
        return True, r.trace.t[-1]
    return False, None


def pitch_error_rad(q: tuple, q_com: tuple) -> float:
    """Body-y component of the rotation vector from the commanded to the true attitude.

    Euler pitch itself is ill-defined at Case A's 90 deg, so the pitch error is read off the error
    rotation q_com^* (x) q instead.
    """
    e = same_hemisphere(qmul(qconj(q_com), q), (1.0, 0.0, 0.0, 0.0))
    s = math.sqrt(e[1] * e[1] + e[2] * e[2] + e[3] * e[3])
    if s == 0.0:
        return 0.0
    return 2.0 * math.atan2(s, e[0]) * e[2] / s


def case_a_metrics(r: RunResult) -> dict:
    tr = r.trace
    w = _window(tr, 10.0, 20.0)
    div, at = divergence(r)
    pitch_err = [abs(math.degrees(pitch_error_rad(tr.q[i], tr.q_com[i]))) for i in w]
    return {
        "xi_final": tr.xi[-1],
        "xi_max_10_20": max((tr.xi[i] for i in w), default=math.nan),
        "xi_max_5_20": max((tr.xi[i] for i in _window(tr, 5.0, 20.0)), default=math.nan),
        "pitch_err_max_deg_10_20": max(pitch_err, default=math.nan),
        "motor_max_rad_s": max(max(c) for c in r.commands),
        "saturated_steps": r.saturated_steps,
        **{f"cut_{k}_steps": v for k, v in r.cut_steps.items()},
        "diverged": div,
        "diverged_at_s": at,
    }


def case_b_metrics(r: RunResult) -> dict:
    tr = r.trace
    n = len(tr.t)
    pe = [math.dist(tr.pos[i], tr.ref_pos[i]) for i in range(n)]
    ve = [math.dist(tr.vel[i], tr.ref_vel[i]) for i in range(n)]
    div, at = divergence(r)
    pe_f = [e for e in pe if math.isfinite(e)] or [math.inf]
    return {
        "pos_err_rms_m": math.sqrt(sum(e * e for e in pe_f) / len(pe_f)) if not div else math.inf,
        "pos_err_max_m": max(pe_f),
        "vel_err_rms_m_s": math.sqrt(sum(e * e for e in ve) / n) if not div else math.inf,
        "xi_max": max(tr.xi),
        "motor_max_rad_s": max(max(c) for c in r.commands),
        "saturated_steps": r.saturated_steps,
        **{f"cut_{k}_steps": v for k, v in r.cut_steps.items()},
        "diverged": div,
        "diverged_at_s": at,
    }
