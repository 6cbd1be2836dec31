"""Linearized analysis of a gain set: loop margins, delay tolerance, time-scale separation, stability.

The cascade is linearized about hover, one axis chain at a time (small angles decouple them):

- ``x/pitch`` and ``y/roll``: position -> velocity -> tilt -> tilt rate -> motors -> rigid body,
  with a_x = g theta and J q' = M;
- ``z``: position -> velocity -> collective thrust -> motors -> vertical acceleration;
- ``yaw``: yaw angle -> yaw rate -> motors -> J_zz r' = M_z.

Each loop of the improved structure (eqs. 44-57, 18-42) is, at hover,
u_com = (D(s) + K_p + K_I/s) u_in - (K_p + K_I/s) y_sensed, with D the pseudo-differentiator of
eq. 20 and u_in the outer loop's command; the traditional structure feeds D the outer loop's nominal
value instead, so its inversions carry no feedback and the loops are driven by the corrections alone.
The motors are the vehicle's second-order model on the speed, which the moment and thrust follow in
the linearization. Sensor delays and the control period's zero-order hold (half a period) are
all-pass Pade sections. Not modelled: saturation and anti-windup, drag (2 C_Dv |v|, 0.05 N s/m at the
spiral's speed), the gyroscopic and cross-axis terms.

Per loop, the loop is broken at its sensor with every other loop closed: the crossover frequency, the
phase margin there, and the delay margin (extra sensor delay the whole system tolerates,
min over crossovers of PM / w_c). The verdict is the eigenvalues of the closed loop with all of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fcstack.core.params import Gains, LoopGains, Vehicle

SEPARATION_MIN = 3.0  # a warning below this ratio between consecutive loops' bandwidths
_PADE_RAD_S = 90.0  # delay sections are accurate (phase error < 2 %) up to about this frequency
_W = np.logspace(-4, 3.5, 2000)  # frequency grid for the margins, rad/s


class UnstableGainsError(ValueError):
    """The gain set's linearized closed loop has an eigenvalue in the right half-plane."""


@dataclass(frozen=True, slots=True)
class Delays:
    """Sensor delays in s (Table 3 in Case B); zero by default."""

    position_s: float = 0.0
    velocity_s: float = 0.0
    attitude_s: float = 0.0
    rate_s: float = 0.0


@dataclass(frozen=True, slots=True)
class LoopReport:
    chain: str  # "x/pitch", "y/roll", "z", "yaw"
    loop: str  # "position", "velocity", "attitude", "rate"
    wn_rad_s: float  # designed bandwidth and damping of the loop's error dynamics (eq. 34)
    zeta: float
    crossover_rad_s: float  # the crossover of the loop broken at its sensor that limits the delay margin
    phase_margin_deg: float
    delay_margin_s: float  # extra delay on this loop's sensor before instability (inf: no crossover)


@dataclass(frozen=True, slots=True)
class ChainReport:
    chain: str
    stable: bool
    max_real_part: float  # of the closed-loop eigenvalues, 1/s
    min_damping: float  # least damping ratio among the closed-loop eigenvalues
    slowest_rad_s: float  # smallest closed-loop eigenvalue magnitude


@dataclass(frozen=True, slots=True)
class GainsReport:
    gains_name: str
    structure: str
    delays: Delays
    control_hz: int
    loops: tuple[LoopReport, ...]
    chains: tuple[ChainReport, ...]
    separations: tuple[tuple[str, float], ...]  # (inner / outer, ratio of designed bandwidths)
    differentiators: tuple[tuple[str, float], ...]  # (differentiator / loop, ratio of bandwidths)
    warnings: tuple[str, ...]

    @property
    def stable(self) -> bool:
        return all(c.stable for c in self.chains)


# --- the linear model ------------------------------------------------------------------------------------


class _Model:
    """A linear system written as a derivative function over a flat state vector; A and the loop
    frequency responses come from evaluating it on unit vectors."""

    def __init__(self):
        self.n = 0

    def alloc(self, k: int) -> int:
        i = self.n
        self.n += k
        return i


@dataclass(frozen=True, slots=True)
class _Loop:
    kp: float
    ki: float
    diff_wn: float


class _Chain:
    """One axis chain: loops outer to inner, the plant's integrator count, the sensor delays."""

    def __init__(self, name: str, loops: list[tuple[str, LoopGains, int, float, float]], motor_wn: float,
                 motor_zeta: float, diff_zeta: float, improved: bool, hold_s: float):
        self.name = name
        # loops: (label, gains, channel, diff_wn, sensor delay), outermost first; plant: y_k' = y_(k+1)
        self.labels = [lp[0] for lp in loops]
        self.design = [(lp[1].wn_rad_s[lp[2]], lp[1].zeta[lp[2]]) for lp in loops]
        self.loops = [_Loop(lp[1].alpha2[lp[2]], lp[1].alpha1[lp[2]], lp[3]) for lp in loops]
        self.delays = [lp[4] for lp in loops]
        self.motor_wn, self.motor_zeta = motor_wn, motor_zeta
        self.dz, self.improved, self.hold_s = diff_zeta, improved, hold_s
        m = _Model()
        n = len(loops)
        self.i_int = m.alloc(n)  # the loops' error integrators
        self.i_diff = m.alloc(2 * n)  # their differentiators (filtered input, derivative)
        self.i_motor = m.alloc(2)
        self.i_plant = m.alloc(n)  # y_1 (outermost) ... y_n (innermost, driven by the actuator)
        self.sections = [max(1, math.ceil(d * _PADE_RAD_S / 2.0)) if d > 0.0 else 0 for d in self.delays]
        self.i_delay = [m.alloc(k) for k in self.sections]
        self.hold_sections = max(1, math.ceil(hold_s * _PADE_RAD_S / 2.0)) if hold_s > 0.0 else 0
        self.i_hold = m.alloc(self.hold_sections)
        self.n = m.n

    @staticmethod
    def _allpass(x, dx, i0: int, sections: int, tau: float, u: float) -> float:
        """e^(-s tau) ~ ((1 - s h) / (1 + s h))^N, h = tau / 2N: each section y = 2 z - u, z' = (u - z) / h."""
        if sections == 0:
            return u
        h = tau / (2.0 * sections)
        for k in range(sections):
            z = x[i0 + k]
            dx[i0 + k] = (u - z) / h
            u = 2.0 * z - u
        return u

    def derivative(self, x: np.ndarray, broken: int | None = None, injected: float = 0.0):
        """(x', sensed signal of loop ``broken``) with that loop's sensor replaced by ``injected``."""
        dx = np.zeros(self.n)
        n = len(self.loops)
        sensed = []
        for k in range(n):
            y = x[self.i_plant + k]
            sensed.append(self._allpass(x, dx, self.i_delay[k], self.sections[k], self.delays[k], y))
        out = sensed[broken] if broken is not None else 0.0
        if broken is not None:
            sensed[broken] = injected
        u_in = 0.0  # the outermost command: the reference, zero in the linearization
        u_nom_path = 0.0  # what the traditional structure feeds the inversions: the nominal (reference) value
        for k, lp in enumerate(self.loops):
            e = sensed[k] - u_in
            dx[self.i_int + k] = e
            d1, d2 = self.i_diff + 2 * k, self.i_diff + 2 * k + 1
            w = lp.diff_wn
            d_in = u_in if self.improved else u_nom_path
            dx[d1] = x[d2]
            dx[d2] = w * w * (d_in - x[d1]) - 2.0 * self.dz * w * x[d2]
            # In units where each loop's output is the next loop's variable (F/m = g theta, g omega, g M / J),
            # m, g and J cancel at hover.
            u_in = x[d2] - lp.kp * e - lp.ki * x[self.i_int + k]
        u_act = self._allpass(x, dx, self.i_hold, self.hold_sections, self.hold_s, u_in)
        wm, zm = self.motor_wn, self.motor_zeta
        m0, m1 = self.i_motor, self.i_motor + 1
        dx[m0] = x[m1]
        dx[m1] = wm * wm * (u_act - x[m0]) - 2.0 * zm * wm * x[m1]
        for k in range(n - 1):
            dx[self.i_plant + k] = x[self.i_plant + k + 1]
        dx[self.i_plant + n - 1] = x[m0]
        return dx, out

    def closed_loop_matrix(self) -> np.ndarray:
        eye = np.eye(self.n)
        return np.column_stack([self.derivative(eye[i])[0] for i in range(self.n)])

    def loop_response(self, k: int, w: np.ndarray) -> np.ndarray:
        """L_k(jw) = -G(jw), G from the injected sensor signal of loop k back to that sensor."""
        eye = np.eye(self.n)
        cols = [self.derivative(eye[i], k, 0.0) for i in range(self.n)]
        a = np.column_stack([c[0] for c in cols])
        c = np.array([c[1] for c in cols])
        b, d = self.derivative(np.zeros(self.n), k, 1.0)
        s = 1j * w
        eye = np.eye(self.n)
        g = np.array([c @ np.linalg.solve(si * eye - a, b) + d for si in s])
        return -g


def _margins(loop: np.ndarray, w: np.ndarray) -> tuple[float, float, float]:
    """(crossover, phase margin deg, delay margin s) at the crossover with the least delay margin.

    At each crossover w_c the delay that brings L to -1 is the extra lag (180 deg + arg L) mod 360 over
    w_c; with several crossovers (an inner loop broken with its outer loops closed has them) a crossover
    with a negative phase margin can still be far from -1 in delay, so every one is checked. The phase
    margin reported is the conventional one, in (-180, 180], at the limiting crossover.
    """
    mag = np.abs(loop)
    best = (math.nan, math.nan, math.inf)
    idx = np.nonzero((mag[:-1] - 1.0) * (mag[1:] - 1.0) < 0.0)[0]
    for i in idx:
        # interpolate in log-log between the grid points
        lw0, lw1 = math.log(w[i]), math.log(w[i + 1])
        lm0, lm1 = math.log(mag[i]), math.log(mag[i + 1])
        f = lm0 / (lm0 - lm1)
        wc = math.exp(lw0 + f * (lw1 - lw0))
        a0 = float(np.angle(loop[i]))
        step = (float(np.angle(loop[i + 1])) - a0 + math.pi) % (2.0 * math.pi) - math.pi
        lag = (a0 + f * step + math.pi) % (2.0 * math.pi)  # extra lag to reach -1, in [0, 2 pi)
        dm = lag / wc
        if dm < best[2]:
            pm = lag if lag <= math.pi else lag - 2.0 * math.pi
            best = (wc, math.degrees(pm), dm)
    return best


def _chains(vehicle: Vehicle, gains: Gains, delays: Delays, control_hz: int) -> list[_Chain]:
    g = gains
    dz, improved = g.diff_zeta, g.structure == "improved"
    hold = 0.5 / control_hz
    wm, zm = vehicle.motor_wn_rad_s, vehicle.motor_zeta
    pos, vel = (g.position_outer, g.diff_position_wn), (g.position_inner, g.diff_velocity_wn)
    att, rate = (g.attitude_outer, g.diff_quaternion_wn), (g.attitude_inner, g.diff_rate_wn)
    dp, dv, da, dr = delays.position_s, delays.velocity_s, delays.attitude_s, delays.rate_s

    def lateral(name, axis, channel):
        # Each loop's inversion differentiates the outer loop's command: D_p (the reference only), D_v, D_q, D_rate.
        return _Chain(name, [("position", pos[0], axis, pos[1], dp), ("velocity", vel[0], axis, vel[1], dv),
                             ("attitude", att[0], channel, att[1], da), ("rate", rate[0], channel, rate[1], dr)],
                      wm, zm, dz, improved, hold)

    return [
        lateral("x/pitch", 0, 1),
        lateral("y/roll", 1, 0),
        _Chain("z", [("position", pos[0], 2, pos[1], dp), ("velocity", vel[0], 2, vel[1], dv)], wm, zm, dz,
               improved, hold),
        _Chain("yaw", [("attitude", att[0], 2, att[1], da), ("rate", rate[0], 2, rate[1], dr)], wm, zm, dz,
               improved, hold),
    ]


# --- the report ------------------------------------------------------------------------------------------


def _chain_report(ch: _Chain) -> ChainReport:
    ev = np.linalg.eigvals(ch.closed_loop_matrix())
    mag = np.abs(ev)
    nz = mag > 1e-12
    damping = -ev.real[nz] / mag[nz]
    max_re = float(ev.real.max())
    return ChainReport(ch.name, max_re < -1e-9, max_re, float(damping.min()) if nz.any() else 1.0,
                       float(mag[nz].min()) if nz.any() else 0.0)


def _loop_reports(ch: _Chain) -> list[LoopReport]:
    out = []
    for k, label in enumerate(ch.labels):
        wc, pm, dm = _margins(ch.loop_response(k, _W), _W)
        wn, zeta = ch.design[k]
        out.append(LoopReport(ch.name, label, wn, zeta, wc, pm, dm))
    return out


def stability_problem(vehicle: Vehicle, gains: Gains, delays: Delays = Delays(), control_hz: int = 250) -> str | None:
    """None if the gain set's linearized closed loop is stable with these delays, else why not (one line).

    The same check refuses a parameter change in flight; it costs a few milliseconds.
    """
    for ch in _chains(vehicle, gains, delays, control_hz):
        r = _chain_report(ch)
        if not r.stable:
            return (f"linearized {r.chain} loop unstable: closed-loop eigenvalue with real part {r.max_real_part:+.3g} 1/s"
                    f" ({gains.name}, delays p/v/a/r {delays.position_s:g}/{delays.velocity_s:g}/{delays.attitude_s:g}/"
                    f"{delays.rate_s:g} s)")
    return None


def require_stable(vehicle: Vehicle, gains: Gains, delays: Delays = Delays(), control_hz: int = 250) -> None:
    """Raise ``UnstableGainsError`` where ``stability_problem`` finds one."""
    problem = stability_problem(vehicle, gains, delays, control_hz)
    if problem is not None:
        raise UnstableGainsError(problem)


def check_gains(vehicle: Vehicle, gains: Gains, delays: Delays = Delays(), control_hz: int = 250) -> GainsReport:
    """The full table: per loop the designed bandwidth and damping, crossover, phase and delay margins; per
    chain the closed-loop verdict; the separation and differentiator ratios; warnings."""
    chains = _chains(vehicle, gains, delays, control_hz)
    loops: list[LoopReport] = []
    reports = []
    for ch in chains:
        reports.append(_chain_report(ch))
        loops += _loop_reports(ch)
    g = gains
    names = ("x", "y", "z")
    att_names = ("roll", "pitch", "yaw")
    seps: list[tuple[str, float]] = []
    for i, a in enumerate(names):
        seps.append((f"velocity/position {a}", g.position_inner.wn_rad_s[i] / g.position_outer.wn_rad_s[i]))
    for i, j in ((0, 1), (1, 0)):  # x tilts about pitch, y about roll
        seps.append((f"{att_names[j]}/velocity {names[i]}", g.attitude_outer.wn_rad_s[j] / g.position_inner.wn_rad_s[i]))
    for j, a in enumerate(att_names):
        seps.append((f"rate/attitude {a}", g.attitude_inner.wn_rad_s[j] / g.attitude_outer.wn_rad_s[j]))
    for j, a in enumerate(att_names):
        seps.append((f"motor/rate {a}", vehicle.motor_wn_rad_s / g.attitude_inner.wn_rad_s[j]))
    seps.append(("motor/velocity z", vehicle.motor_wn_rad_s / g.position_inner.wn_rad_s[2]))
    diffs = [
        ("D_position/position", g.diff_position_wn / max(g.position_outer.wn_rad_s)),
        ("D_velocity/velocity", g.diff_velocity_wn / max(g.position_inner.wn_rad_s)),
        ("D_quaternion/attitude", g.diff_quaternion_wn / max(g.attitude_outer.wn_rad_s)),
        ("D_rate/rate", g.diff_rate_wn / max(g.attitude_inner.wn_rad_s)),
    ]
    low = SEPARATION_MIN * (1.0 - 1e-9)  # 1.2 / 0.4 is 2.9999999999999996
    warnings = [f"time-scale separation {name} is {r:.2f} (< {SEPARATION_MIN:g})" for name, r in seps if r < low]
    warnings += [f"differentiator {name} ratio is {r:.2f} (< {SEPARATION_MIN:g}): its lag enters the loop"
                 for name, r in diffs if r < low]
    return GainsReport(g.name, g.structure, delays, control_hz, tuple(loops), tuple(reports), tuple(seps),
                       tuple(diffs), tuple(warnings))


def format_report(r: GainsReport) -> str:
    d = r.delays
    lines = [f"gains {r.gains_name} ({r.structure}), {r.control_hz} Hz, sensor delays p/v/a/r "
             f"{d.position_s:g}/{d.velocity_s:g}/{d.attitude_s:g}/{d.rate_s:g} s",
             "",
             f"{'chain':<8} {'loop':<9} {'wn rad/s':>9} {'zeta':>6} {'w_c rad/s':>10} {'PM deg':>7} {'delay margin s':>15}"]
    for lp in r.loops:
        dm = "inf" if math.isinf(lp.delay_margin_s) else f"{lp.delay_margin_s:.4f}"
        wc = "-" if math.isnan(lp.crossover_rad_s) else f"{lp.crossover_rad_s:.3f}"
        pm = "-" if math.isnan(lp.phase_margin_deg) else f"{lp.phase_margin_deg:.1f}"
        lines.append(f"{lp.chain:<8} {lp.loop:<9} {lp.wn_rad_s:>9.3g} {lp.zeta:>6.3g} {wc:>10} {pm:>7} {dm:>15}")
    lines += ["", f"{'chain':<8} {'closed loop':<12} {'max Re 1/s':>11} {'min zeta':>9} {'slowest rad/s':>14}"]
    for c in r.chains:
        lines.append(f"{c.chain:<8} {'stable' if c.stable else 'UNSTABLE':<12} {c.max_real_part:>11.4g} "
                     f"{c.min_damping:>9.3f} {c.slowest_rad_s:>14.4g}")
    lines += ["", "time-scale separation (inner / outer designed bandwidth):"]
    lines += [f"  {name:<24} {ratio:>7.2f}" for name, ratio in r.separations]
    lines += ["differentiator / loop bandwidth:"]
    lines += [f"  {name:<24} {ratio:>7.2f}" for name, ratio in r.differentiators]
    lines += [f"warning: {w}" for w in r.warnings]
    lines.append("verdict: " + ("stable" if r.stable else "UNSTABLE: refused"))
    return "\n".join(lines)
