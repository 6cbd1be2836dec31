"""The six-DOF TLC cascade (Fig. 3): ``step(nav, reference, t) -> motor speeds``, no I/O, no clock.

Position outer -> position inner -> position allocation -> attitude outer -> attitude inner -> motor
allocation. Structure "improved" feeds each inner loop's inversion with the outer loop's command
(nominal + correction); "traditional" feeds it the nominal value, and then the position allocation
is run twice: on the nominal force (the attitude loop's nominal) and on the commanded force (its
command). With the gains' ``analytic_reference_derivatives`` the reference's own velocity,
acceleration, jerk and heading rate replace the pseudo-differentiators that would estimate them
(``feedforward``); what the reference does not supply is still estimated. Integrators hold while the previous command saturated a motor (no wind-up), whichever
priority level the motor allocation had to cut.
"""

from __future__ import annotations

from fcstack.control.attitude import AttitudeInner, AttitudeOuter
from fcstack.control.euler import EulerAttitudeOuter
from fcstack.control.feedforward import RateFeedforward, heading_rate
from fcstack.control.motors import MotorAllocation
from fcstack.control.position import PositionAllocation, PositionInner, PositionOuter
from fcstack.core.params import Gains, Vehicle
from fcstack.core.quat import euler_from_quat, quat_from_euler, same_hemisphere
from fcstack.core.types import NavSample, Quat, Reference

MAX_GAP_PERIODS = 50  # beyond this (200 ms at 250 Hz) the navigation watchdog has long taken over


class TlcController:
    def __init__(
        self,
        vehicle: Vehicle,
        gains: Gains,
        control_hz: int,
        mode: str = "position",
        attitude_law: str = "quaternion",
        structure: str | None = None,
    ):
        if mode not in ("position", "attitude"):
            raise ValueError(f"mode must be position or attitude, not {mode!r}")
        if attitude_law not in ("quaternion", "euler"):
            raise ValueError(f"attitude_law must be quaternion or euler, not {attitude_law!r}")
        dt = 1.0 / control_hz
        self.vehicle, self.gains, self.dt = vehicle, gains, dt
        self.mode, self.attitude_law = mode, attitude_law
        self.structure = structure or gains.structure
        if self.structure not in ("improved", "traditional"):
            raise ValueError(f"structure must be improved or traditional, not {self.structure!r}")
        self.improved = self.structure == "improved"
        g, z = gains, gains.diff_zeta
        self.pos_outer = PositionOuter(g.position_outer, g.diff_position_wn, z, dt)
        self.pos_inner = PositionInner(vehicle, g.position_inner, g.diff_velocity_wn, z, dt)
        self.alloc_com = PositionAllocation(vehicle, g.heading_min_speed_m_s)
        self.alloc_nom = PositionAllocation(vehicle, g.heading_min_speed_m_s)
        self.att_outer = AttitudeOuter(g.attitude_outer, g.diff_quaternion_wn, z, dt, g.attitude_gains_body_axes)
        self.euler_outer = EulerAttitudeOuter(g.attitude_outer, g.diff_quaternion_wn, z, dt)
        self.att_inner = AttitudeInner(vehicle, g.attitude_inner, g.diff_rate_wn, z, dt)
        self.rate_ff = RateFeedforward(vehicle.mass_kg, vehicle.gravity_m_s2, vehicle.cdv, g.diff_quaternion_wn, z, dt)
        self.motors = MotorAllocation(vehicle)
        self.reset()

    def reset(self) -> None:
        for loop in (self.pos_outer, self.pos_inner, self.alloc_com, self.alloc_nom, self.att_outer,
                     self.euler_outer, self.att_inner, self.rate_ff, self.motors):
            loop.reset()
        self.q_com: Quat = (1.0, 0.0, 0.0, 0.0)
        self.q_nom: Quat = (1.0, 0.0, 0.0, 0.0)
        self.thrust_n = 0.0
        self.t_s = 0.0
        hover = self.vehicle.hover_omega_rad_s
        self.last_rad_s: tuple[float, float, float, float] = (hover, hover, hover, hover)
        self.steps = 0

    def set_gains(self, gains: Gains) -> None:
        """Use ``gains`` from the next step on (call it between two steps, never inside one).

        Every state carries over: the integrators hold the integral of each loop's error and the
        pseudo-differentiators a filtered copy of their input and its derivative, both meaningful under
        any gain, so a change acts like a gain scheduled at that instant (the integral term's output
        changes in proportion to the integral gain). The structure is the controller's, not the gains'.
        """
        g, z, dt = gains, gains.diff_zeta, self.dt
        m = self.vehicle.mass_kg
        po, pi, ao, eo, ai = self.pos_outer, self.pos_inner, self.att_outer, self.euler_outer, self.att_inner
        po.k_p, po.k_i = g.position_outer.alpha2, g.position_outer.alpha1
        a1, a2 = g.position_inner.alpha1, g.position_inner.alpha2
        pi.k_p = (m * a2[0], m * a2[1], m * a2[2])
        pi.k_i = (m * a1[0], m * a1[1], m * a1[2])
        ao.a1, ao.a2, ao.body_axes = g.attitude_outer.alpha1, g.attitude_outer.alpha2, g.attitude_gains_body_axes
        eo.a1, eo.a2 = g.attitude_outer.alpha1, g.attitude_outer.alpha2
        ai.a1, ai.a2 = g.attitude_inner.alpha1, g.attitude_inner.alpha2
        for diff, wn in ((po.diff, g.diff_position_wn), (pi.diff, g.diff_velocity_wn), (ao.diff, g.diff_quaternion_wn),
                         (eo.diff, g.diff_quaternion_wn), (ai.diff, g.diff_rate_wn),
                         (self.rate_ff.diff, g.diff_quaternion_wn)):
            diff.retune(wn, z, dt)
        self.alloc_com.min_speed = self.alloc_nom.min_speed = g.heading_min_speed_m_s
        self.gains = gains

    def step(self, nav: NavSample, ref: Reference, t_s: float) -> tuple[float, float, float, float]:
        """Motor speed command Omega_1..4 (rad/s) answering one navigation sample."""
        integrate = not self.motors.saturated
        # Whole control periods since the last step: more than one when navigation samples were lost,
        # so filters and integrators follow the real time, not the count of samples.
        periods = 1
        if self.steps:
            periods = min(MAX_GAP_PERIODS, max(1, round((t_s - self.t_s) / self.dt)))
        omega_ff = None
        if self.mode == "position":
            po, pi = self.pos_outer, self.pos_inner
            ff = self.gains.analytic_reference_derivatives
            v_analytic = ref.vel_ned_m_s if ff else None
            a_ref = ref.acc_ned_m_s2 if ff else None
            v_com = po.step(nav.pos_ned_m, ref.pos_ned_m, v_analytic, integrate, periods)
            v_nom = po.v_nom
            v_in = v_com if self.improved else v_nom
            f_com = pi.step(nav.vel_ned_m_s, v_com, v_in, integrate, periods, a_ref, ref.vel_ned_m_s)
            q_com, thrust = self.alloc_com.step(f_com, v_com, v_nom, ref.yaw_rad)
            if self.improved:
                q_nom = q_com
            else:
                q_nom, _ = self.alloc_nom.step(pi.f_nom, v_nom, v_nom, ref.yaw_rad)
            if a_ref is not None and ref.jerk_ned_m_s3 is not None:
                yaw_rate = ref.yaw_rate_rad_s if ref.yaw_rad is not None else heading_rate(
                    v_nom, a_ref, self.gains.heading_min_speed_m_s)
                if yaw_rate is not None:
                    alloc, f = (self.alloc_com, f_com) if self.improved else (self.alloc_nom, pi.f_nom)
                    omega_ff = self.rate_ff.step(f, a_ref, ref.jerk_ned_m_s3, v_in, pi.dv_in, alloc.yaw, yaw_rate,
                                                 periods)
        else:
            q_com = same_hemisphere(quat_from_euler(*ref.euler_rad), self.q_com) if self.steps else (
                quat_from_euler(*ref.euler_rad))
            q_nom, thrust = q_com, ref.thrust_n
        self.q_com, self.q_nom, self.thrust_n, self.t_s = q_com, q_nom, thrust, t_s
        if self.attitude_law == "quaternion":
            outer = self.att_outer
            omega_com = outer.step(nav.q_body_to_ned, q_com, q_nom, integrate, periods, omega_ff)
        else:
            outer = self.euler_outer
            euler_com = ref.euler_rad if ref.euler_rad is not None else euler_from_quat(q_com)
            omega_com = outer.step(nav.q_body_to_ned, euler_com, integrate, periods)
        omega_in = omega_com if self.improved else outer.omega_nom
        m_com = self.att_inner.step(nav.omega_body_rad_s, omega_com, omega_in, integrate, periods)
        out = self.motors.allocate(m_com, thrust, nav.omega_body_rad_s, self.last_rad_s)
        self.last_rad_s = cmd = (out[0], out[1], out[2], out[3])
        self.steps += 1
        return cmd

    @property
    def saturated(self) -> bool:
        return self.motors.saturated

    @property
    def saturated_steps(self) -> int:
        return self.motors.saturated_count

    def desaturation_cuts(self) -> dict:
        return self.motors.cut_steps()

    def telemetry(self) -> dict:
        """The sub-loops' nominal, commanded, error and integrator values of the last step (for logs)."""
        po, pi, ao, ai = self.pos_outer, self.pos_inner, self.att_outer, self.att_inner
        outer = ao if self.attitude_law == "quaternion" else self.euler_outer
        return {
            "t_s": self.t_s,
            "pos_err_m": list(po.err),
            "pos_int_m_s": list(po.integ),
            "vel_nom_m_s": list(po.v_nom),
            "vel_com_m_s": list(po.v_com),
            "vel_err_m_s": list(pi.err),
            "vel_int_m": list(pi.integ),
            "force_nom_n": list(pi.f_nom),
            "force_com_n": list(pi.f_com),
            "q_nom": list(self.q_nom),
            "q_com": list(self.q_com),
            "thrust_com_n": self.thrust_n,
            "att_err": list(outer.err),
            "att_int": list(outer.integ),
            "omega_nom_rad_s": list(outer.omega_nom),
            "omega_com_rad_s": list(outer.omega_com),
            "omega_err_rad_s": list(ai.err),
            "omega_int_rad": list(ai.integ),
            "moment_nom_n_m": list(ai.m_nom),
            "moment_com_n_m": list(ai.m_com),
            "motor_cmd_rad_s": list(self.last_rad_s),
            "desat_cut": [int(c) for c in self.motors.cut],  # roll_pitch, yaw, thrust cut this step
            "desat_cut_counts": list(self.motors.cut_counts),
            "saturated": self.motors.saturated,
        }
