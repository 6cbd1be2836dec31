"""Fly a batch of dispersed draws at once: ``BatchWorld`` + ``BatchTlc``, the loop of ``fcstack.sim.run``.

The loop is ``fcstack.sim.run.run_scenario``'s, lane by lane: the navigation sample and the motor command
cross the wire as float32 (and the quaternion is renormalized as ``NavAssembler`` does), the controller
flies its own (nominal) vehicle while the plant flies the draw's. A lane that stops (see
``fcstack.campaign.metrics``) is frozen; the others go on undisturbed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fcstack.campaign.metrics import CUT_NAMES, Criteria, Metrics, attitude_error_xi
from fcstack.control.batch import BatchTlc
from fcstack.core.params import Gains, Scenario, Vehicle
from fcstack.core.wire import QUAT_NORM_TOL
from fcstack.trajectory import make_reference
from sitl.batch import BatchWorld

METRIC_COLUMNS = ("pos_err_max_m", "pos_err_rms_m", "pos_err_final_m", "vel_err_rms_m_s", "xi_max",
                  "saturated_fraction", *CUT_NAMES, "motor_max_rad_s", "flown_s", "diverged_at_s")
FLAG_COLUMNS = ("stable", "passed", "diverged", "nonfinite")


def f32(x: np.ndarray) -> np.ndarray:
    """Round to float32 and back, as a value crossing the MAVLink wire is (``fcstack.sim.run.f32``)."""
    return x.astype(np.float32).astype(np.float64)


def wire(nav: np.ndarray):
    """``fcstack.sim.run.wire_sample`` per lane on the 13 navigation rows (pos, vel, q, omega):
    ((pos, vel, q, w), lanes whose quaternion is refused)."""
    x = f32(nav)
    q = x[6:10]
    sq = q * q
    norm = np.sqrt(sq[0] + sq[1] + sq[2] + sq[3])
    bad = ~(abs(norm - 1.0) <= QUAT_NORM_TOL)
    q /= norm
    return (x[0:3], x[3:6], q, x[10:13]), bad


@dataclass
class BatchTrace:
    """Time series of a batch at the control rate: t (N,), pos and ref_pos (N, 3, B), xi (N, B)."""

    t: np.ndarray
    pos: np.ndarray
    ref_pos: np.ndarray
    xi: np.ndarray
    moving: np.ndarray  # (N, B): the lane was still flying at that step


def fly_batch(ctrl_vehicle: Vehicle, gains: Gains, plant_vehicles: list[Vehicle], scenarios: list[Scenario],
              noise_seeds: list, criteria: Criteria, duration_s: float | None = None, structure: str | None = None,
              record: bool = False, record_every: int = 1, compiled: bool | None = None,
              ) -> tuple[dict[str, np.ndarray], BatchTrace | None]:
    """Fly B draws (one per plant vehicle and scenario); every scenario has the base's trajectory and rates.

    Returns the per-draw metrics (arrays of shape (B,)) and, with ``record``, the trace (every
    ``record_every``-th step). ``compiled``: the physics in numba (``sitl.batch_kernel``; default: when
    installed) or numpy; the same numbers either way.
    """
    s0 = scenarios[0]
    if s0.mode != "position":
        raise ValueError("campaigns fly position-mode scenarios")
    b = len(plant_vehicles)
    structure = structure or s0.structure or gains.structure
    ctrl = BatchTlc([ctrl_vehicle] * b, gains, s0.control_hz, structure)
    world = BatchWorld(plant_vehicles, scenarios, noise_seeds, compiled)
    reference = make_reference(s0.trajectory)
    duration_s = duration_s or s0.duration_s
    n = round(duration_s * s0.control_hz)
    metrics = Metrics(b, criteria, duration_s)
    moving = metrics.moving
    rec: dict[str, list] = {"t": [], "pos": [], "ref_pos": [], "xi": [], "moving": []}
    with np.errstate(all="ignore"):
        for k in range(n + 1):
            t = world.t_s
            ref = reference(t)
            nav, bad_nav = wire(world.sample_rows())
            raw = ctrl.step(nav, ref, t)
            cmd = f32(raw)
            x = world.x
            if record and k % record_every == 0:
                rec["t"].append(t)
                rec["pos"].append(x[0:3].copy())
                rec["ref_pos"].append(ref.pos_ned_m)
                rec["xi"].append(attitude_error_xi(x[6:10], ctrl.q_com))
                rec["moving"].append(moving.copy())
            moving = metrics.update(t, x, ref, ctrl.q_com, cmd, ctrl.cut, bad_nav)
            if not moving.any():
                break
            world.advance(cmd, moving)
    trace = None
    if record:
        trace = BatchTrace(np.array(rec["t"]), np.array(rec["pos"]), np.array(rec["ref_pos"]), np.array(rec["xi"]),
                           np.array(rec["moving"]))
    return metrics.result(), trace


def fly_draws(spec, indices, record: bool = False, record_every: int = 25, compiled: bool | None = None):
    """Fly draws ``indices`` of a ``CampaignSpec`` as one batch: (columns, trace or None).

    ``columns``: ``index``, every dispersed parameter and every metric, one entry per draw, in order.
    """
    draws = [spec.draw(int(i)) for i in indices]
    metrics, trace = fly_batch(spec.vehicle, spec.gains, [d.vehicle for d in draws], [d.scenario for d in draws],
                               [d.noise_seed for d in draws], spec.criteria, spec.duration_s, spec.structure,
                               record, record_every, compiled)
    cols: dict[str, np.ndarray] = {"index": np.array([d.index for d in draws], np.int64)}
    for name in spec.parameter_names:
        cols[name] = np.array([d.params[name] for d in draws])
    for name in METRIC_COLUMNS:
        cols[name] = np.asarray(metrics[name], float)
    for name in FLAG_COLUMNS:
        cols[name] = np.asarray(metrics[name], bool)
    return cols, trace
