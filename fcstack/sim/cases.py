"""The paper's simulation cases A, B and C, run in-process, with their figures of merit."""

from __future__ import annotations

from fcstack.core.params import Gains, Scenario, Vehicle
from fcstack.sim.metrics import case_a_metrics, case_b_metrics
from fcstack.sim.run import RunResult, run_scenario

CASE_SCENARIOS = {"A": "case-a", "B": "case-b", "C": "case-b"}
_CUT_KEYS = ("cut_roll_pitch_steps", "cut_yaw_steps", "cut_thrust_steps")
_A_QUAT_KEYS = ("xi_final", "xi_max_10_20", "pitch_err_max_deg_10_20", "motor_max_rad_s", "saturated_steps",
                *_CUT_KEYS, "diverged")
_A_EULER_KEYS = ("diverged", "diverged_at_s", "xi_max_5_20")
_B_KEYS = ("pos_err_rms_m", "pos_err_max_m", "vel_err_rms_m_s", "xi_max", "motor_max_rad_s", "saturated_steps",
           *_CUT_KEYS, "diverged")


def _pick(m: dict, keys) -> dict:
    return {k: m[k] for k in keys}


def run_case(case: str, vehicle: Vehicle, gains: Gains, scenario: Scenario, recorders=None):
    """(summary dict, {label: RunResult}) for case "A", "B" or "C".

    ``recorders(label, attitude_law, structure)``, if given, returns a recorder for that run (or None).
    """

    def fly(attitude_law: str = "quaternion", structure: str | None = None) -> RunResult:
        label = {"A": attitude_law, "B": "B", "C": structure}[case]
        rec = recorders(label, attitude_law, structure or scenario.structure or gains.structure) if recorders else None
        return run_scenario(vehicle, gains, scenario, attitude_law, structure, recorder=rec)

    if case == "A":
        if scenario.mode != "attitude":
            raise ValueError(f"case A needs an attitude-mode scenario, not {scenario.name!r}")
        q, e = fly("quaternion"), fly("euler")
        out = {"case": "A", "scenario": scenario.name,
               "quaternion": _pick(case_a_metrics(q), _A_QUAT_KEYS),
               "euler": _pick(case_a_metrics(e), _A_EULER_KEYS)}
        return out, {"quaternion": q, "euler": e}
    if scenario.mode != "position":
        raise ValueError(f"case {case} needs a position-mode scenario, not {scenario.name!r}")
    if case == "B":
        r = fly()
        out = {"case": "B", "scenario": scenario.name, "structure": r.structure,
               **_pick(case_b_metrics(r), _B_KEYS)}
        return out, {"B": r}
    runs: dict[str, RunResult] = {s: fly(structure=s) for s in ("improved", "traditional")}
    out = {"case": "C", "scenario": scenario.name,
           **{s: _pick(case_b_metrics(r), _B_KEYS) for s, r in runs.items()}}
    return out, runs
