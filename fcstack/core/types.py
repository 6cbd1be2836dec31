"""Values that cross module boundaries: a navigation sample in, a motor command out.

Conventions everywhere: earth frame NED, body frame FRD, SI units, radians; quaternions scalar first,
Hamilton product, rotating body vectors into NED (``q_body_to_ned``); motors 1..4 are the columns of
the paper's eq. 10 allocation matrix (index 0..3 here and on the wire).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Vec4 = tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class NavSample:
    """One navigation sample: the pair of ATTITUDE_QUATERNION and LOCAL_POSITION_NED with one stamp.

    ``time_boot_ms`` is when the sample was taken and sent; a sensor delay shows in the content.
    """

    time_boot_ms: int
    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    q_body_to_ned: Quat
    omega_body_rad_s: Vec3


@dataclass(frozen=True, slots=True)
class MotorCommand:
    """Commanded rotor speeds Omega_1..Omega_4 in rad/s, answering the sample stamped ``time_boot_ms``."""

    time_boot_ms: int
    omega_rad_s: Vec4


@dataclass(frozen=True, slots=True)
class Reference:
    """What the vehicle should do at one instant.

    Position mode: ``pos_ned_m`` (the nominal path P_nom), ``vel_ned_m_s`` (its analytic derivative,
    used for error figures and, when enabled, as v_nom), ``acc_ned_m_s2`` and ``jerk_ned_m_s3`` (its
    higher derivatives where the trajectory knows them, None where it does not), ``yaw_rad`` (None:
    face the direction of travel, eq. 60) and ``yaw_rate_rad_s`` (None: not known). With the gains'
    ``analytic_reference_derivatives`` the controller uses each supplied derivative in place of the
    pseudo-differentiator that would estimate it. Attitude mode: ``euler_rad`` (roll, pitch, yaw) and a
    constant ``thrust_n``.
    """

    pos_ned_m: Vec3 = (0.0, 0.0, 0.0)
    vel_ned_m_s: Vec3 = (0.0, 0.0, 0.0)
    yaw_rad: float | None = None
    euler_rad: Vec3 | None = None
    thrust_n: float = 0.0
    acc_ned_m_s2: Vec3 | None = None
    jerk_ned_m_s3: Vec3 | None = None
    yaw_rate_rad_s: float | None = None


class PlantState(NamedTuple):
    """The true state of the simulated vehicle (eqs. 4-13 with second-order motors).

    ``to_array`` / ``from_array`` give the integrator's flat 21-float layout (the shared test vectors'):
    position, velocity, quaternion, body rates, rotor speeds, rotor accelerations.
    """

    pos_ned_m: Vec3
    vel_ned_m_s: Vec3
    q_body_to_ned: Quat
    omega_body_rad_s: Vec3
    rotor_rad_s: Vec4
    rotor_acc_rad_s2: Vec4

    def to_array(self) -> list[float]:
        return [*self.pos_ned_m, *self.vel_ned_m_s, *self.q_body_to_ned, *self.omega_body_rad_s,
                *self.rotor_rad_s, *self.rotor_acc_rad_s2]

    @classmethod
    def from_array(cls, x) -> PlantState:
        return cls((x[0], x[1], x[2]), (x[3], x[4], x[5]), (x[6], x[7], x[8], x[9]), (x[10], x[11], x[12]),
                   (x[13], x[14], x[15], x[16]), (x[17], x[18], x[19], x[20]))
