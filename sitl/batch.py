"""The SITL world for B vehicles at once: plant (eqs. 4-13, RK4), pulses and the navigation unit, in numpy.

Each vehicle has its own parameters (mass, inertia, motors, delays, noise, pulses). The arithmetic mirrors
``sitl.plant``, ``sitl.sensors`` and ``sitl.world`` operation for operation and in the same order, so a
vehicle's trajectory is the scalar world's bit for bit: IEEE double arithmetic is the same elementwise in
numpy as in CPython (only +, -, *, /, sqrt, comparisons run per vehicle here; per-vehicle constants that
need exp or sqrt of parameters come from the scalar classes themselves).

Layout: component-major, ``x[k]`` is state component k (the flat 21-float layout of ``Plant.step_array``,
``PlantState.to_array``) of every vehicle, shape (21, B), so each row is one contiguous vector operation.
"""

from __future__ import annotations

import numpy as np

from fcstack.core.params import Scenario, Vehicle
from fcstack.core.types import PlantState
from sitl.plant import STATE_SIZE, Plant
from sitl.sensors import NavSensor
from sitl.world import World, initial_state

# rows of (a, b, c, d, -a, -b, -c, -d) for eq. 5's three columns (see BatchPlant.derivative)
_QUAT_ROWS = [5, 0, 3, 6, 6, 7, 0, 1, 7, 2, 5, 0]


def _col(objs, attr: str) -> np.ndarray:
    return np.array([float(getattr(o, attr)) for o in objs])


class BatchPlant:
    """``Plant`` for B vehicles: ``step(x, cmd, dt, f_ext, m_ext)`` on (21, B), (4, B), (3, B), (3, B)."""

    def __init__(self, vehicles: list[Vehicle]):
        plants = [Plant(v) for v in vehicles]
        self.b = len(plants)
        for name in ("m", "g", "cdv", "k", "kt", "kd", "jr", "omega_max", "wn2", "two_zw"):
            setattr(self, name, _col(plants, name))
        self.j = tuple(np.array([p.j[i] for p in plants]) for i in range(4))
        self.jinv = tuple(np.array([p.jinv[i] for p in plants]) for i in range(4))
        self._k = [np.empty((STATE_SIZE, self.b)) for _ in range(4)]
        self._tmp = np.empty((STATE_SIZE, self.b))
        self.mg = np.array([p.m * p.g for p in plants])  # the scalar plant's m * self.g, once
        self.cdv_col = self.cdv.reshape(1, -1)
        self.no_jxz = not self.j[3].any()

    def derivative(self, x, cmd, f_ext, m_ext, out):
        """``Plant.derivative`` into ``out`` (21, B). Shared subexpressions are computed once, and the
        J_xz terms are dropped when every J_xz is 0 (x - 0 * y == x for finite y): the same doubles."""
        vel = x[3:6]
        a, b, c, d = x[6], x[7], x[8], x[9]
        p, q, r = x[10], x[11], x[12]
        o1, o2, o3, o4 = o = np.minimum(np.maximum(x[13:17], 0.0), self.omega_max)
        w1, w2, w3, w4 = o * o
        k = self.k
        neg_thrust = -(self.kt * (w1 + w2 + w3 + w4))
        jrs = self.jr * (-o1 + o2 - o3 + o4)
        mx = k * (-w1 - w2 + w3 + w4) + jrs * q + m_ext[0]
        my = k * (w1 - w2 - w3 + w4) - jrs * p + m_ext[1]
        mz = self.kd * (-w1 + w2 - w3 + w4) + m_ext[2]
        drag = self.cdv_col * vel * abs(vel)
        t2 = neg_thrust * 2.0
        m = self.m
        np.divide(t2 * (b * d + a * c) - drag[0] + f_ext[0], m, out=out[3])
        np.divide(t2 * (c * d - a * b) - drag[1] + f_ext[1], m, out=out[4])
        np.divide(neg_thrust * (a * a - b * b - c * c + d * d) + self.mg - drag[2] + f_ext[2], m, out=out[5])
        jxx, jyy, jzz, jxz = self.j
        ixx, iyy, izz, ixz = self.jinv
        if self.no_jxz:
            hx, hy, hz = jxx * p, jyy * q, jzz * r
        else:
            hx, hy, hz = jxx * p - jxz * r, jyy * q, jzz * r - jxz * p
        tx = mx - (q * hz - r * hy)
        ty = my - (r * hx - p * hz)
        tz = mz - (p * hy - q * hx)
        out[0:3] = vel
        # eq. 5 as three (4, B) products: rows (-b, a, d, -c) p + (-c, -d, a, b) q + (-d, c, -b, a) r, the
        # scalar plant's sums in its order (x - y z == x + (-y) z exactly)
        quat = x[6:10]
        g = np.concatenate((quat, -quat))[_QUAT_ROWS]
        np.multiply(0.5, g[0:4] * p + g[4:8] * q + g[8:12] * r, out=out[6:10])
        if self.no_jxz:
            np.multiply(ixx, tx, out=out[10])
            np.multiply(izz, tz, out=out[12])
        else:
            np.add(ixx * tx, ixz * tz, out=out[10])
            np.add(ixz * tx, izz * tz, out=out[12])
        np.multiply(iyy, ty, out=out[11])
        out[13:17] = x[17:21]
        np.subtract(self.wn2 * (cmd - x[13:17]), self.two_zw * x[17:21], out=out[17:21])
        return out

    def step(self, x, cmd, dt: float, f_ext, m_ext) -> np.ndarray:
        """One RK4 step with the command and disturbances held; quaternion renormalized, rotors limited.

        The stage sums are formed in place, in ``Plant.step``'s order (a + b == b + a exactly)."""
        f = self.derivative
        k1, k2, k3, k4 = self._k
        t = self._tmp
        f(x, cmd, f_ext, m_ext, k1)
        h = 0.5 * dt
        f(np.add(x, np.multiply(h, k1, out=t), out=t), cmd, f_ext, m_ext, k2)
        f(np.add(x, np.multiply(h, k2, out=t), out=t), cmd, f_ext, m_ext, k3)
        f(np.add(x, np.multiply(dt, k3, out=t), out=t), cmd, f_ext, m_ext, k4)
        s = dt / 6.0
        np.add(k2, k3, out=t)
        t *= 2.0
        np.add(k1, t, out=t)
        t += k4
        t *= s
        y = x + t
        n = np.sqrt(y[6] * y[6] + y[7] * y[7] + y[8] * y[8] + y[9] * y[9])
        y[6:10] /= n
        om = self.omega_max
        rot, rate = y[13:17], y[17:21]
        if not (rot.min() >= 0.0 and (rot <= om).all()):
            low, high = rot < 0.0, rot > om
            rate[low & (rate < 0.0)] = 0.0
            rate[high & (rate > 0.0)] = 0.0
            rot[low] = 0.0
            np.copyto(rot, np.broadcast_to(om, rot.shape), where=high)
        return y


class NormalStream:
    """Standard normal numbers from a numpy ``Generator``, consumed one by one through ``gauss(mu, sigma)``.

    A drop-in for ``random.Random`` in ``NavSensor``: draw i of a campaign feeds its scalar sensor from
    the same stream as its lane of ``BatchNavSensor``. The stream does not depend on the chunk size.
    """

    def __init__(self, seed_sequence: np.random.SeedSequence, chunk: int = 4096):
        self.gen = np.random.Generator(np.random.PCG64(seed_sequence))
        self.chunk = chunk
        self.buf: list[float] = []
        self.i = 0

    def gauss(self, mu: float, sigma: float) -> float:
        if self.i == len(self.buf):
            self.buf, self.i = self.gen.standard_normal(self.chunk).tolist(), 0
        z = self.buf[self.i]
        self.i += 1
        return mu + z * sigma


_CHANNEL_ROWS = ((0, 3), (3, 6), (6, 10), (10, 13))  # pos, vel, q, omega in the state


class BatchNavSensor:
    """``NavSensor`` for B vehicles: per-vehicle delays and Gauss-Markov noise from per-vehicle streams.

    The channels with noise (sigma > 0) must be the same for every vehicle of a batch, so each vehicle's
    stream is consumed in the scalar sensor's order: the initial values, then one number per channel and
    period.
    """

    def __init__(self, scenarios: list[Scenario], x0: np.ndarray, seeds: list | None, chunk_periods: int = 250):
        self.b = b = len(scenarios)
        sensors = [NavSensor(s, PlantState.from_array(x0[:, i].tolist())) for i, s in enumerate(scenarios)]
        # delays in periods, per signal, from the scalar sensor's own rounding
        self.delay = np.array([[len(getattr(s, n).buf) - 1 for s in sensors]
                               for n in ("d_pos", "d_vel", "d_att", "d_rate")])
        self.hist = np.empty((int(self.delay.max()) + 1, 13, b))
        self.hist[:] = x0[0:13]
        self.lanes = np.arange(b)[None, :]
        self.rows = np.arange(13)[:, None]
        self.row_delay = np.repeat(self.delay, [r1 - r0 for r0, r1 in _CHANNEL_ROWS], axis=0)  # (13, B)
        self.k = 0
        self.noise = None
        if sensors[0].noise is not None:
            self._init_noise(sensors, seeds, chunk_periods)

    def _init_noise(self, sensors, seeds, chunk_periods: int) -> None:
        if any(s.noise is None for s in sensors):
            raise ValueError("navigation noise must be on for every vehicle of a batch or for none")
        gms = [[g for group in s.noise for g in group] for s in sensors]
        sigma = np.array([[g.sigma for g in row] for row in gms]).T  # (12, B)
        active = sigma > 0.0
        if not (active == active[:, :1]).all():
            raise ValueError("the navigation channels with noise must be the same for every vehicle of a batch")
        self.active = np.flatnonzero(active[:, 0])
        self.phi = np.array([[g.phi for g in row] for row in gms]).T
        self.drive = np.array([[g.drive for g in row] for row in gms]).T
        self.gens = [np.random.Generator(np.random.PCG64(s)) for s in seeds]
        n_act = len(self.active)
        self.chunk_periods = chunk_periods
        self.z = np.empty((0, n_act, self.b))
        self.zi = 0
        self.gm = np.zeros((12, self.b))
        if n_act:
            z0 = np.array([g.standard_normal(n_act) for g in self.gens]).T  # (n_act, B)
            self.gm[self.active] = 0.0 + z0 * sigma[self.active]
        self.noise = True

    def _normals(self) -> np.ndarray:
        if self.zi == len(self.z):
            n_act, k = len(self.active), self.chunk_periods
            self.z = np.array([g.standard_normal(k * n_act).reshape(k, n_act) for g in self.gens]).transpose(1, 2, 0)
            self.zi = 0
        z = self.z[self.zi]
        self.zi += 1
        return z

    def record(self, x: np.ndarray) -> None:
        self.k += 1
        self.hist[self.k % len(self.hist)] = x[0:13]

    def _delayed(self) -> np.ndarray:
        """The 13 navigation rows of the state, each as old as its signal's delay, in one gather."""
        slot = np.maximum(self.k - self.row_delay, 0) % len(self.hist)
        return self.hist[slot, self.rows, self.lanes]

    def measure(self):
        """(pos (3, B), vel (3, B), q (4, B), omega (3, B)) as reported now."""
        nav = self._delayed()
        pos, vel, q, w = nav[0:3], nav[3:6], nav[6:10], nav[10:13]
        if self.noise is None:
            return pos, vel, q, w
        gm, act = self.gm, self.active
        if len(act) == 12:
            self.gm = gm = self.phi * gm + self.drive * self._normals()
        elif len(act):
            gm[act] = self.phi[act] * gm[act] + self.drive[act] * self._normals()
        pos = pos + gm[0:3]
        vel = vel + gm[3:6]
        e0, e1, e2 = gm[6], gm[7], gm[8]
        a1, b1, c1, d1 = q
        a2, b2, c2, d2 = 1.0, 0.5 * e0, 0.5 * e1, 0.5 * e2
        qa = a1 * a2 - b1 * b2 - c1 * c2 - d1 * d2
        qb = a1 * b2 + b1 * a2 + c1 * d2 - d1 * c2
        qc = a1 * c2 - b1 * d2 + c1 * a2 + d1 * b2
        qd = a1 * d2 + b1 * c2 - c1 * b2 + d1 * a2
        n = np.sqrt(qa * qa + qb * qb + qc * qc + qd * qd)
        q = np.array([qa / n, qb / n, qc / n, qd / n])
        w = w + gm[9:12]
        return pos, vel, q, w


class BatchPulses:
    """The scenarios' pulses (the same list of kinds for every vehicle, per-vehicle values and times)."""

    def __init__(self, scenarios: list[Scenario]):
        kinds = [tuple(p.kind for p in s.pulses) for s in scenarios]
        if any(k != kinds[0] for k in kinds):
            raise ValueError("every vehicle of a batch needs the same list of pulse kinds")
        self.is_force = [k == "force_earth" for k in kinds[0]]
        n, b = len(self.is_force), len(scenarios)
        self.value = np.array([[s.pulses[i].value for s in scenarios] for i in range(n)]).reshape(n, b, 3)
        self.value = self.value.transpose(0, 2, 1)
        self.t0 = np.array([[s.pulses[i].start_s for s in scenarios] for i in range(n)]).reshape(n, b)
        self.t1 = np.array([[s.pulses[i].start_s + s.pulses[i].duration_s for s in scenarios]
                            for i in range(n)]).reshape(n, b)
        self.first = self.t0.min(axis=1) if n else np.zeros(0)
        self.last = self.t1.max(axis=1) if n else np.zeros(0)
        self.zero = np.zeros((3, len(scenarios)))

    def live(self, t_from: float, t_to: float) -> list[int]:
        """Pulses that may act on some vehicle between t_from and t_to."""
        return [i for i in range(len(self.is_force)) if self.first[i] <= t_to and self.last[i] > t_from]

    def external(self, t: float, live: list[int]):
        if not live:
            return self.zero, self.zero
        f = np.zeros_like(self.zero)
        m = np.zeros_like(self.zero)
        for i in live:
            on = (self.t0[i] <= t) & (t < self.t1[i])
            (f if self.is_force[i] else m)[...] += np.where(on, self.value[i], 0.0)
        return f, m


class BatchWorld:
    """``World`` for B vehicles. ``advance(cmd, moving)`` runs one control period for the vehicles in
    ``moving``; the others keep their state (frozen)."""

    def __init__(self, vehicles: list[Vehicle], scenarios: list[Scenario], noise_seeds: list | None = None):
        s0 = scenarios[0]
        if any(s.ground is not None for s in scenarios):
            # Touchdowns are located inside a step and contact switches the dynamics per vehicle: the batch
            # would lose its one vector operation per row. Campaigns fly the airborne paper cases.
            raise ValueError("ground contact is modelled by the scalar world only (sitl.world.World)")
        if any((s.control_hz, s.physics_hz) != (s0.control_hz, s0.physics_hz) for s in scenarios):
            raise ValueError("every vehicle of a batch needs the same control and physics rates")
        self.b = len(vehicles)
        self.plant = BatchPlant(vehicles)
        self.x = np.array([initial_state(v, s).to_array() for v, s in zip(vehicles, scenarios)]).T.copy()
        self.sensor = BatchNavSensor(scenarios, self.x, noise_seeds)
        self.pulses = BatchPulses(scenarios)
        self.period_ms = 1000 // s0.control_hz
        self.substeps = s0.substeps
        self.dt_phys = 1.0 / s0.physics_hz
        self.tick = 0

    t_s = World.t_s

    def advance(self, cmd: np.ndarray, moving: np.ndarray) -> None:
        x, plant, dt = self.x, self.plant, self.dt_phys
        t0 = self.t_s
        live = self.pulses.live(t0, t0 + self.substeps * dt)
        for k in range(self.substeps):
            f, m = self.pulses.external(t0 + k * dt, live)
            x = plant.step(x, cmd, dt, f, m)
        self.x = np.where(moving, x, self.x)
        self.tick += 1
        self.sensor.record(self.x)

    def sample(self):
        return self.sensor.measure()
