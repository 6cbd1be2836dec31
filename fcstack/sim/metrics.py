"""Figures of merit of a run: divergence, the paper's case metrics, and tracking of the true state."""

from __future__ import annotations

import math
from collections.abc import Callable

from fcstack.core.quat import qconj, qmul, same_hemisphere
from fcstack.core.types import PlantState, Reference
from fcstack.sim.run import RunResult
from fcstack.sim.trace import Trace


class TruthGrader:
    """Tracking of the true state against the reference, in fixed memory: a ``BoardTap`` for the SITL.

    The device model knows nothing of trajectories; whoever runs it attaches this to grade the flight.
    """

    def __init__(self, reference: Callable[[float], Reference]):
        self.reference = reference
        self.n = 0
        self.pos_err_sq = 0.0
        self.pos_err_max = 0.0
        self.vel_err_sq = 0.0

    def truth(self, now_s: float, time_boot_ms: int, t_s: float, state: PlantState) -> None:
        ref = self.reference(t_s)
        pe = math.dist(state.pos_ned_m, ref.pos_ned_m)
        ve = math.dist(state.vel_ned_m_s, ref.vel_ned_m_s)
        self.n += 1
        self.pos_err_sq += pe * pe
        self.vel_err_sq += ve * ve
        self.pos_err_max = max(self.pos_err_max, pe)

    def applied(self, now_s: float, time_boot_ms: int, omega_rad_s) -> None:
        pass

    def event(self, now_s: float, kind: str, text: str) -> None:
        pass

    def summary(self) -> dict | None:
        if not self.n:
            return None
        return {"pos_err_rms_m": math.sqrt(self.pos_err_sq / self.n), "pos_err_max_m": self.pos_err_max,
                "vel_err_rms_m_s": math.sqrt(self.vel_err_sq / self.n)}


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
