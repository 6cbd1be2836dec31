"""``fcstack campaign rerun OUT INDEX --log FILE``: one draw again, through the scalar path, as a flight log.

The log is an ordinary case log: the controller's (nominal) vehicle and gains are its ``vehicle.toml``
and ``gains.toml``, so ``fcstack replay`` reproduces its commands exactly. The plant's dispersed vehicle
is attached as ``plant-vehicle.toml`` (and a ``plant_vehicle`` metadata record), the draw's scenario
(its pulses, delays and noise) as ``scenario.toml``, and the draw's parameters and metrics as
``draw.json`` and a ``campaign`` metadata record.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from fcstack.campaign.engine import FLAG_COLUMNS, METRIC_COLUMNS
from fcstack.campaign.folder import load_folder, read_results
from fcstack.campaign.metrics import Metrics
from fcstack.campaign.spec import CampaignError, CampaignSpec, Draw
from fcstack.core.params import Scenario, Vehicle
from fcstack.core.taps import NO_TAP
from fcstack.core.types import NavSample, Reference
from fcstack.logs import params_metadata
from fcstack.runtime.record import Recorder, open_log
from fcstack.sim.run import f32, run_scenario
from sitl.batch import NormalStream
from sitl.world import World


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return json.dumps(v)
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


def vehicle_toml(v: Vehicle) -> str:
    """The vehicle as a vehicle file (``load_vehicle`` reads it back exactly)."""
    f = _toml_value
    return "\n".join([
        f"name = {f(v.name)}", f"mass_kg = {f(v.mass_kg)}", f"gravity_m_s2 = {f(v.gravity_m_s2)}", "",
        "[inertia_kg_m2]", f"jxx = {f(v.jxx)}", f"jyy = {f(v.jyy)}", f"jzz = {f(v.jzz)}", f"jxz = {f(v.jxz)}", "",
        "[rotor]", f"kt_n_s2 = {f(v.kt)}", f"kd_n_m_s2 = {f(v.kd)}", f"diagonal_m = {f(v.diagonal_m)}",
        f"inertia_kg_m2 = {f(v.rotor_inertia_kg_m2)}", f"omega_max_rad_s = {f(v.omega_max_rad_s)}",
        f"motor_zeta = {f(v.motor_zeta)}", f"motor_wn_rad_s = {f(v.motor_wn_rad_s)}", "",
        "[drag]", f"cdv_n_s2_m2 = {f(v.cdv)}", "",
        "[navigation_limits]", f"position_m = {f(v.nav_limits.position_m)}",
        f"velocity_m_s = {f(v.nav_limits.velocity_m_s)}", f"rate_rad_s = {f(v.nav_limits.rate_rad_s)}", ""])


def scenario_toml(s: Scenario) -> str:
    """The scenario as a scenario file (``load_scenario`` reads it back exactly)."""
    f = _toml_value
    n = s.noise
    lines = [f"name = {f(s.name)}", f"description = {f(s.description)}", f"duration_s = {f(s.duration_s)}",
             f"mode = {f(s.mode)}"]
    if s.structure:
        lines.append(f"structure = {f(s.structure)}")
    lines += ["", "[trajectory]", f"kind = {f(s.trajectory.kind)}"]
    lines += [f"{k} = {f(v)}" for k, v in s.trajectory.params.items()]
    lines += ["", "[rates]", f"control_hz = {s.control_hz}", f"physics_hz = {s.physics_hz}", "", "[initial]",
              f"pos_ned_m = {f(s.init_pos_ned_m)}", f"vel_ned_m_s = {f(s.init_vel_ned_m_s)}",
              f"euler_rad = {f(s.init_euler_rad)}", f"omega_body_rad_s = {f(s.init_omega_body_rad_s)}",
              f"motors = {f(s.init_motors)}", "", "[delays_s]", f"position = {f(s.delay_position_s)}",
              f"velocity = {f(s.delay_velocity_s)}", f"attitude = {f(s.delay_attitude_s)}", f"rate = {f(s.delay_rate_s)}",
              "", "[noise]", f"enabled = {f(n.enabled)}", f"seed = {n.seed}"]
    lines += [f"{k} = {f(getattr(n, k))}" for k in n.__dataclass_fields__ if k not in ("enabled", "seed")]
    for p in s.pulses:
        lines += ["", "[[pulse]]", f"kind = {f(p.kind)}", f"value = {f(p.value)}", f"start_s = {f(p.start_s)}",
                  f"duration_s = {f(p.duration_s)}"]
    return "\n".join(lines) + "\n"


class _MetricTap:
    """A ``FlightTap`` in front of the log's recorder: also feeds the campaign metrics, from the world's true
    state, so the scalar flight is graded by the same code as its lane in a batch."""

    def __init__(self, inner: Recorder | None, world: World, spec: CampaignSpec):
        self.inner, self.world = inner, world
        self.tap = inner if inner is not None else NO_TAP
        self.metrics = Metrics(1, spec.criteria, spec.duration_s)
        self._ctrl = None

    @property
    def controller(self):
        return self._ctrl

    @controller.setter
    def controller(self, c) -> None:
        self._ctrl = c
        if self.inner is not None:
            self.inner.controller = c

    def step(self, now_s: float, sample: NavSample, ref: Reference, t_s: float, cmd) -> None:
        self.tap.step(now_s, sample, ref, t_s, cmd)
        c = self._ctrl
        x = np.array(self.world.state.to_array(), float).reshape(-1, 1)
        wire = np.array([f32(v) for v in cmd], float).reshape(4, 1)
        self.metrics.update(t_s, x, ref, np.reshape(c.q_com, (4, 1)), wire, np.reshape(c.motors.cut, (3, 1)),
                            np.array([False]))

    def rpm(self, now_s: float, index: int, rpm: float) -> None:
        self.tap.rpm(now_s, index, rpm)

    def event(self, now_s: float, kind: str, text: str) -> None:
        self.tap.event(now_s, kind, text)


def fly_draw_scalar(spec: CampaignSpec, draw: Draw, recorder: Recorder | None = None):
    """Draw ``draw`` through ``fcstack.sim.run.run_scenario``: (RunResult, metrics dict)."""
    world = World(draw.vehicle, draw.scenario, nav_rng=NormalStream(draw.noise_seed))
    tap = _MetricTap(recorder, world, spec)
    result = run_scenario(spec.vehicle, spec.gains, draw.scenario, structure=spec.structure,
                          duration_s=spec.duration_s, recorder=tap, world=world)
    m = tap.metrics.result()
    metrics = {k: float(m[k][0]) for k in METRIC_COLUMNS} | {k: bool(m[k][0]) for k in FLAG_COLUMNS}
    return result, metrics


def rerun(out: str | Path, index: int, log_path: str | Path) -> dict:
    """Fly draw ``index`` of the campaign in folder ``out`` again, writing an MCAP log to ``log_path``
    (never over an existing file)."""
    if Path(log_path).exists():
        raise CampaignError(f"--log {log_path}: file exists; a flight log is never overwritten")
    spec = load_folder(out)
    draw = spec.draw(index)
    sc = draw.scenario
    scenario_text = scenario_toml(sc)
    plant_text = vehicle_toml(draw.vehicle)
    info = {"campaign": spec.name, "index": index, "seed": spec.seed, "params": draw.params}
    config = {"case": "campaign", "run": f"{spec.name}-{index}", "campaign": spec.name, "draw": index,
              "seed": spec.seed, "control_hz": sc.control_hz, "mode": sc.mode, "attitude_law": "quaternion",
              "structure": spec.structure, "trajectory": sc.trajectory.kind,
              "trajectory_params": json.dumps(sc.trajectory.params)}
    extra = {"plant_vehicle": params_metadata(draw.vehicle.name, _flat_vehicle(draw.vehicle)),
             "campaign": {"name": spec.name, "draw": str(index), "seed": str(spec.seed),
                          **{k: repr(v) for k, v in draw.params.items()}}}
    w = open_log(Path(log_path), "campaign", config,
                 {"vehicle.toml": spec.vehicle.source_text, "gains.toml": spec.gains.source_text,
                  "scenario.toml": scenario_text, "plant-vehicle.toml": plant_text, "campaign.toml": spec.text,
                  "draw.json": json.dumps(info, indent=1)}, lockstep=True, extra=extra)
    try:
        result, metrics = fly_draw_scalar(spec, draw, Recorder(w, lockstep=True))
    finally:
        w.close()
    row = _table_row(Path(out), index)
    out_d = {"campaign": spec.name, "index": index, "log": str(log_path), "params": draw.params, "metrics": metrics,
             "samples": len(result.trace.t)}
    if row is not None:
        out_d["table_row"] = row
        out_d["matches_table"] = all(
            (math.isnan(row[k]) and math.isnan(metrics[k])) or row[k] == metrics[k] for k in METRIC_COLUMNS
        ) and all(row[k] == metrics[k] for k in FLAG_COLUMNS)
    return out_d


def _flat_vehicle(v: Vehicle) -> dict:
    flat = {k: getattr(v, k) for k in v.__dataclass_fields__ if k not in ("name", "source_text", "nav_limits")}
    return flat | {f"nav_limits.{k}": getattr(v.nav_limits, k) for k in v.nav_limits.__dataclass_fields__}


def _table_row(out: Path, index: int) -> dict | None:
    cols = read_results(out)
    if not cols:
        return None
    hit = np.flatnonzero(cols["index"] == index)
    if not len(hit):
        return None
    i = int(hit[0])
    return {k: (bool(cols[k][i]) if k in FLAG_COLUMNS else float(cols[k][i])) for k in METRIC_COLUMNS + FLAG_COLUMNS}


def format_rerun(d: dict) -> str:
    m = d["metrics"]
    lines = [f"draw {d['index']} of {d['campaign']} flown through the scalar path: {d['samples']} steps, log {d['log']}",
             f"  stable {m['stable']}, passed {m['passed']}, pos_err_max {m['pos_err_max_m']:.4g} m, xi_max "
             f"{m['xi_max']:.4g}, saturated {100 * m['saturated_fraction']:.2f} %"]
    if "matches_table" in d:
        lines.append("  the same figures as the results table" if d["matches_table"]
                     else "  DIFFERENT from the results table row: " + json.dumps(d["table_row"]))
    return "\n".join(lines)
