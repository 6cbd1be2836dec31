"""The integrated navigation unit as the SITL models it: per-signal delays and seeded noise.

Delays (the paper's Table 3) are whole control periods (rounded); before t = 0 the delay lines hold
the initial state. Noise is first-order Gauss-Markov per component (white where tau is 0) with the
scenario's sigmas, since an integrated navigation solution drifts slowly rather than jittering.
"""

from __future__ import annotations

import math
import random
from collections import deque

from fcstack.core.params import Noise, Scenario
from fcstack.core.quat import qmul, qnormalize
from fcstack.core.types import PlantState


class _Delay:
    def __init__(self, n: int, initial):
        self.buf = deque([initial] * (n + 1), maxlen=n + 1)

    def push(self, value) -> None:
        self.buf.append(value)

    @property
    def out(self):
        return self.buf[0]


class _GaussMarkov:
    def __init__(self, rng: random.Random, sigma: float, tau_s: float, dt_s: float):
        self.rng, self.sigma = rng, sigma
        self.phi = math.exp(-dt_s / tau_s) if tau_s > 0.0 else 0.0
        self.drive = sigma * math.sqrt(1.0 - self.phi * self.phi)
        self.x = rng.gauss(0.0, sigma) if sigma > 0.0 else 0.0

    def step(self) -> float:
        if self.sigma > 0.0:
            self.x = self.phi * self.x + self.drive * self.rng.gauss(0.0, 1.0)
        return self.x


class NavSensor:
    """True state -> what the navigation unit reports, one call per control period."""

    def __init__(self, scenario: Scenario, x0: PlantState, rng=None):
        """``rng``: the noise source (anything with ``gauss(mu, sigma)``); default ``random.Random(seed)``."""
        hz = scenario.control_hz
        self.d_pos = _Delay(round(scenario.delay_position_s * hz), x0.pos_ned_m)
        self.d_vel = _Delay(round(scenario.delay_velocity_s * hz), x0.vel_ned_m_s)
        self.d_att = _Delay(round(scenario.delay_attitude_s * hz), x0.q_body_to_ned)
        self.d_rate = _Delay(round(scenario.delay_rate_s * hz), x0.omega_body_rad_s)
        n: Noise = scenario.noise
        self.noise = None
        if n.enabled:
            rng, dt = rng or random.Random(n.seed), 1.0 / hz
            gm = _GaussMarkov
            self.noise = (
                [gm(rng, n.horizontal_m, n.position_tau_s, dt), gm(rng, n.horizontal_m, n.position_tau_s, dt),
                 gm(rng, n.vertical_m, n.position_tau_s, dt)],
                [gm(rng, n.velocity_m_s, n.velocity_tau_s, dt) for _ in range(3)],
                [gm(rng, n.roll_pitch_rad, n.attitude_tau_s, dt), gm(rng, n.roll_pitch_rad, n.attitude_tau_s, dt),
                 gm(rng, n.yaw_rad, n.attitude_tau_s, dt)],
                [gm(rng, n.rate_rad_s, n.rate_tau_s, dt) for _ in range(3)],
            )

    def record(self, x: PlantState) -> None:
        """Feed the true state at the current control tick."""
        self.d_pos.push(x.pos_ned_m)
        self.d_vel.push(x.vel_ned_m_s)
        self.d_att.push(x.q_body_to_ned)
        self.d_rate.push(x.omega_body_rad_s)

    def measure(self):
        """(pos, vel, q, omega) as reported now."""
        pos, vel, q, w = self.d_pos.out, self.d_vel.out, self.d_att.out, self.d_rate.out
        if self.noise is not None:
            npos, nvel, natt, nrate = self.noise
            pos = tuple(pos[i] + npos[i].step() for i in range(3))
            vel = tuple(vel[i] + nvel[i].step() for i in range(3))
            e = [g.step() for g in natt]  # small body-frame rotation error
            q = qnormalize(qmul(q, (1.0, 0.5 * e[0], 0.5 * e[1], 0.5 * e[2])))
            w = tuple(w[i] + nrate[i].step() for i in range(3))
        return pos, vel, q, w
