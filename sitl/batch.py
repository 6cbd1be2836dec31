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
from sitl import batch_kernel
from sitl.plant import STATE_SIZE, Plant
from sitl.sensors import NavSensor
from sitl.world import World, initial_state


def _col(objs, attr: str) -> np.ndarray:
    return np.array([float(getattr(o, attr)) for o in objs])


class BatchPlant:
    """``Plant`` for B vehicles: ``step(x, cmd, dt, f_ext, m_ext, out)`` on (21, B), (4, B), (3, B), (3, B).

    Nothing is allocated per step: every intermediate has its buffer, made once, and the 3-vector (and
    4-vector) parts of eqs. 4-13 are stacked so one ufunc call does the work of three or four.
    """

    def __init__(self, vehicles: list[Vehicle]):
        plants = [Plant(v) for v in vehicles]
        self.b = b = len(plants)
        for name in ("m", "g", "cdv", "k", "kt", "kd", "jr", "omega_max", "wn2", "two_zw"):
            setattr(self, name, _col(plants, name))
        self.j = tuple(np.array([p.j[i] for p in plants]) for i in range(4))
        self.jinv = tuple(np.array([p.jinv[i] for p in plants]) for i in range(4))
        self.mg = np.array([p.m * p.g for p in plants])  # the scalar plant's m * self.g, once
        self.no_jxz = not self.j[3].any()
        self.constants = np.array([p.constants for p in plants]).T.copy()  # (18, B), for ``batch_kernel``
        self.om_min = float(self.omega_max.min()) if b else 0.0
        # -kt and -2 kt: the scalar plant's -thrust and -thrust * 2.0 (a power of two scales exactly)
        self.neg_kt, self.neg_2kt = -self.kt, -2.0 * self.kt
        self.k_moment = np.array([self.k, self.k, self.kd])  # mx, my, mz coefficients of the rotor sums
        self.j_diag = np.array(self.j[:3])
        self.jinv_diag = np.array([self.jinv[0], self.jinv[1], self.jinv[2]])
        e = np.empty
        self._k = e((4, STATE_SIZE, b))
        self._s = e((STATE_SIZE, b))  # a stage's state (rows 3-20: the derivative does not read position)
        self._t = e((STATE_SIZE, b))
        self._o, self._w, self._sums = e((4, b)), e((4, b)), e((4, b))
        self._a = e((2, b))
        self._v = e((6, b))  # a scalar gyroscopic sum, its products with q and p, the thrust factors
        self._m, self._f, self._drag = e((3, b)), e((3, b)), e((3, b))
        self._qq, self._pq = e((4, b)), e((2, b))
        self._w5, self._h5, self._c2 = e((5, b)), e((5, b)), e((3, b))
        self._hw, self._pr = e((3, b)), e((3, 4, b))
        self._r4 = e((4, b))

    def derivative(self, x, cmd, f_ext, m_ext, out):
        """``Plant.derivative`` into ``out`` (21, B), reading rows 3-20 of ``x``; each row is the scalar
        plant's expression in its order of operations (only rearrangements that give the same doubles:
        a + b == b + a, -(a + b) == -a - b, x - 0 * y == x for finite y when every J_xz is 0, and
        scaling by a power of two)."""
        mul, add, sub = np.multiply, np.add, np.subtract
        a, d, p = x[6], x[9], x[10]
        vel, quat, omega = x[3:6], x[6:10], x[10:13]
        o = np.maximum(x[13:17], 0.0, out=self._o)
        np.minimum(o, self.omega_max, out=o)
        w = mul(o, o, out=self._w)
        # rotor sums in the scalar order: s[0] = w1 + w2 + w3 + w4 (thrust), s[1] = -w1 - w2 + w3 + w4 (mx),
        # s[2] = w1 - w2 - w3 + w4 (my), s[3] = -w1 + w2 - w3 + w4 (mz)
        s, a2 = self._sums, self._a
        add(w[0], w[1], out=a2[0])
        sub(w[0], w[1], out=a2[1])
        add(a2, w[2], out=s[0::3])
        sub(w[2], a2[0], out=s[1])
        sub(a2[1], w[2], out=s[2])
        add(s[0:3], w[3], out=s[0:3])
        sub(w[3], s[3], out=s[3])
        v = self._v
        jrs = sub(o[1], o[0], out=v[0])
        jrs -= o[2]
        jrs += o[3]
        jrs *= self.jr
        mul(jrs, x[11:9:-1], out=v[1:3])  # (jrs q, jrs p)
        mom = mul(self.k_moment, s[1:4], out=self._m)
        mom[0] += v[1]
        mom[1] -= v[2]
        mom += m_ext
        # forces: F = R (0, 0, -T) + m g e_z - C v|v| + F_ext, over m
        t2, nt = mul(self.neg_2kt, s[0], out=v[3]), mul(self.neg_kt, s[0], out=v[4])
        f, pq = self._f, self._pq
        mul(x[7:9], d, out=pq)  # (b d, c d)
        mul(x[8:6:-1], a, out=v[1:3])  # (a c, a b)
        add(pq[0], v[1], out=f[0])
        sub(pq[1], v[2], out=f[1])
        f[0:2] *= t2
        qq = mul(quat, quat, out=self._qq)
        sub(qq[0], qq[1], out=f[2])
        f[2] -= qq[2]
        f[2] += qq[3]
        f[2] *= nt
        f[2] += self.mg
        drag = mul(self.cdv, vel, out=self._drag)
        drag *= np.abs(vel, out=self._c2)
        f -= drag
        f += f_ext
        np.divide(f, self.m, out=out[3:6])
        # Euler: J omega_dot = M - omega x (J omega)
        w5, h5, cr = self._w5, self._h5, self._c2
        w5[0:3] = omega
        w5[3:5] = omega[0:2]
        mul(self.j_diag, omega, out=h5[0:3])
        if not self.no_jxz:
            jxz = self.j[3]
            h5[0] -= jxz * x[12]
            h5[2] -= jxz * p
        h5[3:5] = h5[0:2]
        gyro = mul(w5[1:4], h5[2:5], out=self._hw)  # (q hz, r hx, p hy)
        gyro -= mul(w5[2:5], h5[1:4], out=cr)  # - (r hy, p hz, q hx)
        tq = sub(mom, gyro, out=mom)
        if self.no_jxz:
            mul(self.jinv_diag, tq, out=out[10:13])
        else:
            ixx, iyy, izz, ixz = self.jinv
            add(ixx * tq[0], ixz * tq[2], out=out[10])
            mul(iyy, tq[1], out=out[11])
            add(ixz * tq[0], izz * tq[2], out=out[12])
        # eq. 5 with the rates halved (exact): 0.5 (-b p - c q - d r, a p - d q + c r, d p + a q - b r,
        # -c p + b q + a r)
        hw = mul(omega, 0.5, out=self._hw)
        pr = mul(quat, hw[:, None, :], out=self._pr)  # pr[i, j]: component j of q times rate i
        dq, r4 = out[6:10], self._r4
        add(pr[0, 1], pr[1, 2], out=r4[0])
        sub(pr[0, 0], pr[1, 3], out=dq[1])
        add(pr[0, 3], pr[1, 0], out=dq[2])
        sub(pr[1, 1], pr[0, 2], out=dq[3])
        r4[0] += pr[2, 3]
        np.negative(r4[0], out=dq[0])
        dq[1] += pr[2, 2]
        dq[2] -= pr[2, 1]
        dq[3] += pr[2, 0]
        # position and rotors
        out[0:3] = vel
        out[13:17] = x[17:21]
        rot = sub(cmd, x[13:17], out=out[17:21])
        rot *= self.wn2
        rot -= mul(self.two_zw, x[17:21], out=self._r4)
        return out

    def step(self, x, cmd, dt: float, f_ext, m_ext, out=None) -> np.ndarray:
        """One RK4 step with the command and disturbances held; quaternion renormalized, rotors limited.

        Into ``out`` (a new array without it), which must not be ``x``. The stage sums are formed in
        place, in ``Plant.step``'s order (a + b == b + a exactly)."""
        f = self.derivative
        k1, k2, k3, k4 = self._k
        st, t = self._s[3:], self._t
        x3 = x[3:]
        f(x, cmd, f_ext, m_ext, k1)
        h = 0.5 * dt
        np.multiply(k1[3:], h, out=st)
        st += x3
        f(self._s, cmd, f_ext, m_ext, k2)
        np.multiply(k2[3:], h, out=st)
        st += x3
        f(self._s, cmd, f_ext, m_ext, k3)
        np.multiply(k3[3:], dt, out=st)
        st += x3
        f(self._s, cmd, f_ext, m_ext, k4)
        np.add(k2, k3, out=t)
        t *= 2.0
        t += k1
        t += k4
        t *= dt / 6.0
        y = np.add(x, t, out=out)
        qy = y[6:10]
        qq = np.multiply(qy, qy, out=self._qq)
        n = np.add(qq[0], qq[1], out=self._v[5])
        n += qq[2]
        n += qq[3]
        qy /= np.sqrt(n, out=n)
        rot, rate = y[13:17], y[17:21]
        if not (rot.min() >= 0.0 and rot.max() <= self.om_min):
            om = self.omega_max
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


class _NoNoise:
    """A stand-in noise source for the scalar sensors built only for their delays and noise constants."""

    @staticmethod
    def gauss(mu: float, sigma: float) -> float:
        return mu


def _sensor_constants(scenario: Scenario, x0: PlantState):
    """(delays in periods (4,), (sigma, phi, drive) per noise channel or None), from the scalar sensor's own
    rounding and arithmetic."""
    s = NavSensor(scenario, x0, _NoNoise())
    delays = tuple(len(d.buf) - 1 for d in (s.d_pos, s.d_vel, s.d_att, s.d_rate))
    if s.noise is None:
        return delays, None
    return delays, tuple((g.sigma, g.phi, g.drive) for group in s.noise for g in group)


class BatchNavSensor:
    """``NavSensor`` for B vehicles: per-vehicle delays and Gauss-Markov noise from per-vehicle streams.

    The channels with noise (sigma > 0) must be the same for every vehicle of a batch, so each vehicle's
    stream is consumed in the scalar sensor's order: the initial values, then one number per channel and
    period.

    The delay lines are one ring of 2 D slots (D: the longest delay plus one) holding each state twice, at
    slot k mod D and k mod D + D, so every row's delayed value is one flat ``take`` without a modulo.
    """

    def __init__(self, scenarios: list[Scenario], x0: np.ndarray, seeds: list | None, chunk_periods: int = 250):
        self.b = b = len(scenarios)
        cache: dict = {}
        consts = []
        for i, s in enumerate(scenarios):
            key = (s.control_hz, s.delay_position_s, s.delay_velocity_s, s.delay_attitude_s, s.delay_rate_s, s.noise)
            if key not in cache:
                cache[key] = _sensor_constants(s, PlantState.from_array(x0[:, i].tolist()))
            consts.append(cache[key])
        self.delay = np.array([c[0] for c in consts], dtype=np.int64).T  # (4, B), periods per signal
        self.depth = d = int(self.delay.max()) + 1 if b else 1
        self.hist = np.empty((2 * d, 13, b))
        self.hist[:] = x0[0:13]
        self.flat = self.hist.reshape(-1)
        row_delay = np.repeat(self.delay, [r1 - r0 for r0, r1 in _CHANNEL_ROWS], axis=0)  # (13, B)
        self.offset = np.arange(13 * b, dtype=np.int64).reshape(13, b) - row_delay * (13 * b)
        self.index = np.empty((13, b), np.int64)
        self.nav = np.empty((13, b))
        self.k = 0
        self.noise = None
        if b and consts[0][1] is not None:
            self._init_noise(consts, seeds, chunk_periods)

    def _init_noise(self, consts, seeds, chunk_periods: int) -> None:
        if any(c[1] is None for c in consts):
            raise ValueError("navigation noise must be on for every vehicle of a batch or for none")
        sigma, phi, drive = (np.array([[ch[j] for ch in c[1]] for c in consts]).T for j in range(3))  # (12, B)
        active = sigma > 0.0
        if not (active == active[:, :1]).all():
            raise ValueError("the navigation channels with noise must be the same for every vehicle of a batch")
        self.active = np.flatnonzero(active[:, 0])
        self.phi, self.drive = phi, drive
        self.gens = [np.random.Generator(np.random.PCG64(s)) for s in seeds]
        n_act = len(self.active)
        self.chunk_periods = chunk_periods
        self.z = np.empty((self.b, chunk_periods, n_act))  # per vehicle: its stream, period by period
        self.zi = chunk_periods
        self.gm = np.zeros((12, self.b))
        self._gm_tmp = np.empty((12, self.b))
        self._e, self._qn = np.empty((5, self.b)), np.empty((5, self.b))
        self._p3 = np.empty((4, 3, self.b))
        self._q4 = np.empty((4, self.b))
        if n_act:
            z0 = np.array([g.standard_normal(n_act) for g in self.gens]).T  # (n_act, B)
            self.gm[self.active] = 0.0 + z0 * sigma[self.active]
        self.noise = True

    def _normals(self) -> np.ndarray:
        """This period's numbers, (n_act, B): a strided view of the chunk drawn stream by stream."""
        if self.zi == self.chunk_periods:
            z = self.z.reshape(self.b, -1)
            for i, g in enumerate(self.gens):
                g.standard_normal(out=z[i])
            self.zi = 0
        zt = self.z[:, self.zi].T
        self.zi += 1
        return zt

    def record(self, x: np.ndarray) -> None:
        self.k += 1
        s = self.k % self.depth
        self.hist[s] = x[0:13]
        self.hist[s + self.depth] = x[0:13]

    def measure_rows(self) -> np.ndarray:
        """The 13 navigation rows (pos, vel, q, omega) as reported now, (13, B). The array is reused by the
        next call."""
        np.add(self.offset, (self.k % self.depth + self.depth) * self.hist.shape[1] * self.b, out=self.index)
        nav = np.take(self.flat, self.index, out=self.nav)
        if self.noise is not None:
            self._add_noise(nav)
        return nav

    def measure(self):
        """(pos (3, B), vel (3, B), q (4, B), omega (3, B)) as reported now (views of ``measure_rows``)."""
        nav = self.measure_rows()
        return nav[0:3], nav[3:6], nav[6:10], nav[10:13]

    def _add_noise(self, nav: np.ndarray) -> None:
        gm, act = self.gm, self.active
        if len(act) == 12:
            gm *= self.phi
            gm += np.multiply(self.drive, self._normals(), out=self._gm_tmp)
        elif len(act):
            gm[act] = self.phi[act] * gm[act] + self.drive[act] * self._normals()
        nav[0:6] += gm[0:6]
        nav[10:13] += gm[9:12]
        # q (x) (1, e / 2), then normalized: qmul and qnormalize in their order (x * 1.0 == x)
        e, qn, p = self._e, self._qn, self._p3
        np.multiply(gm[6:9], 0.5, out=e[0:3])  # (b2, c2, d2)
        e[3:5] = e[0:2]
        a1 = nav[6]
        qn[0:3] = nav[7:10]  # (b1, c1, d1)
        qn[3:5] = qn[0:2]
        np.multiply(a1, e[0:3], out=p[0])  # a1 (b2, c2, d2)
        np.multiply(qn[0:3], e[0:3], out=p[1])  # (b1 b2, c1 c2, d1 d2)
        np.multiply(qn[1:4], e[2:5], out=p[2])  # (c1 d2, d1 b2, b1 c2)
        np.multiply(qn[2:5], e[1:4], out=p[3])  # (d1 c2, b1 d2, c1 b2)
        q = self._q4
        np.subtract(a1, p[1, 0], out=q[0])
        q[0] -= p[1, 1]
        q[0] -= p[1, 2]
        np.add(p[0, 0], qn[0], out=q[1])
        q[1] += p[2, 0]
        q[1] -= p[3, 0]
        np.subtract(p[0, 1], p[3, 1], out=q[2])
        q[2] += qn[1]
        q[2] += p[2, 1]
        np.add(p[0, 2], p[2, 2], out=q[3])
        q[3] -= p[3, 2]
        q[3] += qn[2]
        sq = np.multiply(q, q, out=nav[6:10])
        n = np.add(sq[0], sq[1], out=e[0])
        n += sq[2]
        n += sq[3]
        np.divide(q, np.sqrt(n, out=n), out=nav[6:10])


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
    ``moving``; the others keep their state (frozen).

    ``compiled``: step the physics with ``sitl.batch_kernel`` (numba); default: when numba is installed.
    Either way the same doubles."""

    def __init__(self, vehicles: list[Vehicle], scenarios: list[Scenario], noise_seeds: list | None = None,
                 compiled: bool | None = None):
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
        self._next = np.empty((2, *self.x.shape))  # the substeps' states, in turn
        self.sensor = BatchNavSensor(scenarios, self.x, noise_seeds)
        self.pulses = BatchPulses(scenarios)
        self.period_ms = 1000 // s0.control_hz
        self.substeps = s0.substeps
        self.dt_phys = 1.0 / s0.physics_hz
        self.tick = 0
        self.compiled = batch_kernel.AVAILABLE if compiled is None else compiled
        if self.compiled and not batch_kernel.AVAILABLE:
            raise ValueError("the compiled physics needs numba (pip install 'fcstack[fast]')")
        self._f = np.zeros((self.substeps, 3, self.b))
        self._m = np.zeros((self.substeps, 3, self.b))

    t_s = World.t_s

    def advance(self, cmd: np.ndarray, moving: np.ndarray) -> None:
        x, plant, dt = self.x, self.plant, self.dt_phys
        t0 = self.t_s
        live = self.pulses.live(t0, t0 + self.substeps * dt)
        if self.compiled:
            for k in range(self.substeps):
                self._f[k], self._m[k] = self.pulses.external(t0 + k * dt, live)
            x = self._next[0]
            batch_kernel.advance(self.x, np.ascontiguousarray(cmd, dtype=float), self._f, self._m, plant.constants,
                                 dt, x)
        else:
            for k in range(self.substeps):
                f, m = self.pulses.external(t0 + k * dt, live)
                x = plant.step(x, cmd, dt, f, m, out=self._next[k % 2])
        np.copyto(self.x, x, where=moving)
        self.tick += 1
        self.sensor.record(self.x)

    def sample(self):
        return self.sensor.measure()

    def sample_rows(self) -> np.ndarray:
        """``sample`` as one (13, B) array (reused by the next call)."""
        return self.sensor.measure_rows()
