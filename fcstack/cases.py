"""The paper's simulation cases A, B and C, run in-process, with their figures of merit."""

from __future__ import annotations

import math

from fcstack.params import Gains, Scenario, Vehicle, load_scenario
from fcstack.sim import RunResult, case_a_metrics, case_b_metrics, run_scenario

CASE_SCENARIOS = {"A": "case-a", "B": "case-b", "C": "case-b"}
_CUT_KEYS = ("cut_roll_pitch_steps", "cut_yaw_steps", "cut_thrust_steps")
_A_QUAT_KEYS = ("xi_final", "xi_max_10_20", "pitch_err_max_deg_10_20", "motor_max_rad_s", "saturated_steps",
                *_CUT_KEYS, "diverged")
_A_EULER_KEYS = ("diverged", "diverged_at_s", "xi_max_5_20")
_B_KEYS = ("pos_err_rms_m", "pos_err_max_m", "vel_err_rms_m_s", "xi_max", "motor_max_rad_s", "saturated_steps",
           *_CUT_KEYS, "diverged")


def _pick(m: dict, keys) -> dict:
    return {k: m[k] for k in keys}


def run_case(case: str, vehicle: Vehicle, gains: Gains, scenario: Scenario | None = None, recorders=None):
    """(summary dict, {label: RunResult}) for case "A", "B" or "C".

    ``recorders(label, attitude_law, structure)``, if given, returns a recorder for that run (or None).
    """
    scenario = scenario or load_scenario(CASE_SCENARIOS[case])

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


def fmt_value(v) -> str:
    """A number or flag for a human-readable summary: 4 significant digits, true/false, - for none."""
    if isinstance(v, bool) or v is None:
        return str(v).lower() if isinstance(v, bool) else "-"
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else str(v)
    return str(v)


def format_summary(summary: dict) -> str:
    lines = [f"Case {summary['case']} ({summary['scenario']})"]
    for key, value in summary.items():
        if key in ("case", "scenario"):
            continue
        if isinstance(value, dict):
            lines.append(f"  {key}:")
            lines += [f"    {k:<26} {fmt_value(v)}" for k, v in value.items()]
        else:
            lines.append(f"  {key:<28} {fmt_value(value)}")
    return "\n".join(lines)


def plot_case(case: str, runs: dict, outdir) -> list:
    from fcstack import plots

    if case == "A":
        return plots.plot_case_a(runs["quaternion"].trace, runs["euler"].trace, outdir)
    if case == "B":
        return plots.plot_case_b(runs["B"].trace, outdir)
    return plots.plot_case_c(runs["improved"].trace, runs["traditional"].trace, outdir)
