"""The vehicle, the controller gains and the scenario as frozen dataclasses: what every layer takes.

Built and validated by ``fcstack.config`` from TOML files; nothing here reads a file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from fcstack.core.types import Vec3


@dataclass(frozen=True, slots=True)
class NavLimits:
    """Plausibility limits of a navigation sample: one outside them is refused (a corrupted or forged frame
    that passed its CRC), and a stream of them is a navigation loss. Per component, in NED and body axes."""

    position_m: float = 1.0e4
    velocity_m_s: float = 100.0
    rate_rad_s: float = 35.0  # 2000 deg/s, a common gyro full scale


DEFAULT_NAV_LIMITS = NavLimits()


@dataclass(frozen=True, slots=True)
class MotionLimits:
    """Limits of the references the vehicle is asked to follow (the setpoint generator's): horizontal
    speed, acceleration and jerk are bounds on the norm in the north-east plane; up and down are NED -z
    and +z. The defaults are the built-in vehicle file's ``[motion]`` table. Yaw acceleration and jerk
    left None scale with the horizontal ones: the yaw rate is reached as fast as the horizontal speed."""

    vel_xy_m_s: float
    vel_z_up_m_s: float
    vel_z_down_m_s: float
    acc_xy_m_s2: float
    acc_z_m_s2: float
    jerk_m_s3: float
    yaw_rate_rad_s: float
    yaw_acc_rad_s2: float | None = None
    yaw_jerk_rad_s3: float | None = None

    @property
    def yaw_acc(self) -> float:
        a = self.yaw_acc_rad_s2
        return a if a is not None else self.yaw_rate_rad_s * self.acc_xy_m_s2 / self.vel_xy_m_s

    @property
    def yaw_jerk(self) -> float:
        j = self.yaw_jerk_rad_s3
        return j if j is not None else self.yaw_acc * self.jerk_m_s3 / self.acc_xy_m_s2


@dataclass(frozen=True, slots=True)
class GroundContact:
    """How the vehicle's landing gear meets the ground (the built-in vehicle file's ``[ground_contact]``):
    one Coulomb coefficient for sticking and sliding."""

    friction_coeff: float


@dataclass(frozen=True, slots=True)
class Vehicle:
    name: str
    mass_kg: float
    gravity_m_s2: float
    jxx: float
    jyy: float
    jzz: float
    jxz: float
    kt: float  # N/(rad/s)^2
    kd: float  # N m/(rad/s)^2
    diagonal_m: float
    rotor_inertia_kg_m2: float
    omega_max_rad_s: float
    motor_zeta: float
    motor_wn_rad_s: float
    cdv: float  # N s^2/m^2
    nav_limits: NavLimits = DEFAULT_NAV_LIMITS
    motion: MotionLimits | None = None  # the loader always sets both
    contact: GroundContact | None = None
    source_text: str = field(default="", repr=False, compare=False)

    @property
    def hover_omega_rad_s(self) -> float:
        return math.sqrt(self.mass_kg * self.gravity_m_s2 / (4.0 * self.kt))

    @property
    def moment_coeff_n_m_s2(self) -> float:
        """Roll and pitch moment per squared rotor speed, sqrt(2)/4 diagonal kt (eq. 10, X layout)."""
        return math.sqrt(2.0) / 4.0 * self.diagonal_m * self.kt


@dataclass(frozen=True, slots=True)
class LoopGains:
    """Bandwidth and damping per channel of one sub-loop (eq. 34)."""

    wn_rad_s: Vec3
    zeta: Vec3

    @property
    def alpha1(self) -> Vec3:
        w = self.wn_rad_s
        return (w[0] * w[0], w[1] * w[1], w[2] * w[2])

    @property
    def alpha2(self) -> Vec3:
        w, z = self.wn_rad_s, self.zeta
        return (2.0 * z[0] * w[0], 2.0 * z[1] * w[1], 2.0 * z[2] * w[2])


@dataclass(frozen=True, slots=True)
class Gains:
    structure: str  # "improved" | "traditional"
    position_outer: LoopGains
    position_inner: LoopGains
    attitude_outer: LoopGains
    attitude_inner: LoopGains
    diff_position_wn: float
    diff_velocity_wn: float
    diff_quaternion_wn: float
    diff_rate_wn: float
    diff_zeta: float
    heading_min_speed_m_s: float
    analytic_reference_derivatives: bool
    attitude_gains_body_axes: bool = True
    name: str = "gains"
    source_text: str = field(default="", repr=False, compare=False)


@dataclass(frozen=True, slots=True)
class Pulse:
    kind: str  # "force_earth" (N, NED) | "moment_body" (N m, FRD)
    value: Vec3
    start_s: float
    duration_s: float


@dataclass(frozen=True, slots=True)
class Noise:
    """First-order Gauss-Markov navigation errors; sigmas default to the paper's section 4.2 accuracies."""

    enabled: bool = False
    seed: int = 0
    horizontal_m: float = 2.0
    vertical_m: float = 0.8
    velocity_m_s: float = 0.1
    roll_pitch_rad: float = math.radians(0.5)
    yaw_rad: float = math.radians(1.0)
    rate_rad_s: float = 0.005
    position_tau_s: float = 30.0
    velocity_tau_s: float = 2.0
    attitude_tau_s: float = 10.0
    rate_tau_s: float = 0.0  # 0: white


@dataclass(frozen=True, slots=True)
class Trajectory:
    kind: str
    params: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Ground:
    """A flat ground under the vehicle: the SITL's plant gets contact with it."""

    z_ned_m: float = 0.0  # NED z of the ground (0: at the origin; -h: h metres above it)


@dataclass(frozen=True, slots=True)
class Scenario:
    name: str
    description: str
    duration_s: float
    mode: str  # "position" | "attitude"
    trajectory: Trajectory
    control_hz: int
    physics_hz: int
    init_pos_ned_m: Vec3
    init_vel_ned_m_s: Vec3
    init_euler_rad: Vec3
    init_omega_body_rad_s: Vec3
    init_motors: str  # "hover" | "thrust" | "zero"
    delay_position_s: float
    delay_velocity_s: float
    delay_attitude_s: float
    delay_rate_s: float
    pulses: tuple[Pulse, ...]
    noise: Noise
    structure: str | None
    ground: Ground | None = None  # None: airborne, no ground (the paper's cases)
    geodetic_origin: tuple[float, float, float] | None = None  # (lat_deg, lon_deg, alt_m AMSL) of NED 0
    source_text: str = field(default="", repr=False, compare=False)

    @property
    def endless(self) -> bool:
        """No end time: the run goes on until it is interrupted."""
        return math.isinf(self.duration_s)

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_hz

    @property
    def substeps(self) -> int:
        return self.physics_hz // self.control_hz
