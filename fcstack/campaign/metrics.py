"""Per-draw figures of merit, accumulated step by step for B lanes at once (one lane for a scalar run).

A lane stops (is frozen) at the first step where its state is non-finite, its rates run away (the scalar
simulation's own stop), its navigation sample is unusable, or it diverges: the attitude error xi rises
above ``divergence_xi`` after having been below it, or the position error exceeds
``divergence_position_error_m``. At the end, a draw whose position error over the last
``final_window_s`` stays above ``final_position_error_m`` has never recovered and counts as diverged too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RATE_RUNAWAY_RAD_S = 1e3  # sum of |p|, |q|, |r| beyond which fcstack.sim stops a run


@dataclass(frozen=True, slots=True)
class Criteria:
    max_position_error_m: float = 4.0
    max_attitude_error_xi: float = 0.1
    max_saturated_fraction: float = 0.01
    divergence_xi: float = 0.5
    divergence_position_error_m: float = 30.0
    final_window_s: float = 10.0
    final_position_error_m: float = 3.0


CUT_NAMES = ("cut_roll_pitch_fraction", "cut_yaw_fraction", "cut_thrust_fraction")  # motors.CUT_LEVELS


def attitude_error_xi(q, q_com) -> np.ndarray:
    """``quat.attitude_error_xi`` per lane: q, q_com of shape (4, B)."""
    a1, b1, c1, d1 = q_com[0], -q_com[1], -q_com[2], -q_com[3]
    a2, b2, c2, d2 = q
    e0 = a1 * a2 - b1 * b2 - c1 * c2 - d1 * d2
    e1 = a1 * b2 + b1 * a2 + c1 * d2 - d1 * c2
    e2 = a1 * c2 - b1 * d2 + c1 * a2 + d1 * b2
    e3 = a1 * d2 + b1 * c2 - c1 * b2 + d1 * a2
    s2 = e1 * e1 + e2 * e2 + e3 * e3
    n2 = s2 + e0 * e0
    return np.minimum(2.0, 2.0 * s2 / (n2 + abs(e0) * np.sqrt(n2)))


class Metrics:
    """Feed ``update`` once per control step; ``moving`` says which lanes still fly."""

    def __init__(self, b: int, criteria: Criteria, duration_s: float):
        self.c, self.b = criteria, b
        self.final_from_s = duration_s - criteria.final_window_s
        self.moving = np.ones(b, bool)
        z = np.zeros(b)
        self.pe_max, self.pe_sq, self.ve_sq, self.xi_max = z.copy(), z.copy(), z.copy(), z.copy()
        self.pe_final = np.full(b, np.nan)  # NaN: stopped before the final window
        self.motor_max = z.copy()
        self.steps = np.zeros(b, np.int64)
        self.sat_steps = np.zeros(b, np.int64)
        self.cut_steps = np.zeros((3, b), np.int64)
        self.converged = np.zeros(b, bool)
        self.diverged = np.zeros(b, bool)
        self.nonfinite = np.zeros(b, bool)
        self.stop_s = np.full(b, np.nan)
        self.t_last = 0.0

    def update(self, t: float, x, ref, q_com, cmd, cut, bad_nav) -> np.ndarray:
        """One step: the true state x (21, B) at time t, the reference, the controller's attitude command
        q_com (4, B), the motor command it answered with and the desaturation levels it cut (3, B).
        Returns the lanes still moving."""
        c, mv = self.c, self.moving
        with np.errstate(invalid="ignore", over="ignore"):
            dp = x[0:3] - np.reshape(ref.pos_ned_m, (3, 1))
            dv = x[3:6] - np.reshape(ref.vel_ned_m_s, (3, 1))
            pe = np.sqrt(dp[0] * dp[0] + dp[1] * dp[1] + dp[2] * dp[2])
            ve = np.sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])
            xi = attitude_error_xi(x[6:10], q_com)
            bad = bad_nav | ~np.isfinite(x).all(axis=0) | (abs(x[10]) + abs(x[11]) + abs(x[12]) > RATE_RUNAWAY_RAD_S)
            bad |= ~np.isfinite(xi)
            self.steps += mv
            self.sat_steps += mv & cut.any(axis=0)
            self.cut_steps += mv & cut
            ok = mv & ~bad
            self.pe_max = np.where(ok, np.fmax(self.pe_max, pe), self.pe_max)
            self.pe_sq = np.where(ok, self.pe_sq + pe * pe, self.pe_sq)
            self.ve_sq = np.where(ok, self.ve_sq + ve * ve, self.ve_sq)
            self.xi_max = np.where(ok, np.fmax(self.xi_max, xi), self.xi_max)
            self.motor_max = np.where(ok, np.fmax(self.motor_max, cmd.max(axis=0)), self.motor_max)
            if t >= self.final_from_s:
                self.pe_final = np.where(ok, np.fmax(self.pe_final, pe), self.pe_final)
            below = xi < c.divergence_xi
            div = ok & ((self.converged & ~below) | (pe > c.divergence_position_error_m))
        self.converged |= ok & below
        self.nonfinite |= mv & bad
        stop = mv & (bad | div)
        self.diverged |= stop
        self.stop_s = np.where(stop, t, self.stop_s)
        self.moving = mv & ~stop
        self.t_last = t
        return self.moving

    def result(self) -> dict[str, np.ndarray]:
        c = self.c
        n = np.maximum(self.steps, 1)
        never_recovered = ~self.diverged & (self.pe_final > c.final_position_error_m)
        diverged = self.diverged | never_recovered
        stop_s = np.where(never_recovered, self.t_last, self.stop_s)
        sat_frac = self.sat_steps / n
        out = {
            "pos_err_max_m": self.pe_max,
            "pos_err_rms_m": np.sqrt(self.pe_sq / n),
            "pos_err_final_m": self.pe_final,
            "vel_err_rms_m_s": np.sqrt(self.ve_sq / n),
            "xi_max": self.xi_max,
            "saturated_fraction": sat_frac,
            **{name: self.cut_steps[i] / n for i, name in enumerate(CUT_NAMES)},
            "motor_max_rad_s": self.motor_max,
            "flown_s": np.where(np.isnan(self.stop_s), self.t_last, self.stop_s),
            "diverged": diverged,
            "nonfinite": self.nonfinite.copy(),
            "diverged_at_s": stop_s,
        }
        out["stable"] = ~diverged
        out["passed"] = (~diverged & (self.pe_max <= c.max_position_error_m) & (self.xi_max <= c.max_attitude_error_xi)
                         & (sat_frac <= c.max_saturated_fraction))
        return out
