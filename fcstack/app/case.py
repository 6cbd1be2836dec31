"""``fcstack case``: the paper's simulation cases in-process, with their logs and figures."""

from __future__ import annotations

from dataclasses import dataclass

from fcstack.app.caselog import CaseLogs
from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.core.errors import InputError
from fcstack.plots import plot_case
from fcstack.sim.cases import CASE_SCENARIOS, run_case


@dataclass(frozen=True, slots=True)
class CaseOptions:
    case: str  # "A", "B" or "C"
    plots_dir: str | None = None
    vehicle: str | None = None
    gains: str | None = None
    scenario: str | None = None  # None: the case's own
    log: str | None = None
    no_log: bool = False


def run_case_command(opts: CaseOptions) -> dict:
    """The case's summary (its figures of merit, logs and plots); ``ok`` is False when a run diverged."""
    case = opts.case.upper()
    vehicle, gains = load_vehicle(opts.vehicle), load_gains(opts.gains)
    scenario = load_scenario(opts.scenario or CASE_SCENARIOS[case])
    logs = None
    if not opts.no_log:
        logs = CaseLogs(opts.log, case, vehicle, gains, scenario.source_text, scenario.control_hz, scenario.mode,
                        scenario.trajectory)
    try:
        summary, runs = run_case(case, vehicle, gains, scenario, logs.recorder if logs else None)
    except ValueError as e:
        raise InputError(str(e)) from None
    finally:
        if logs is not None:
            logs.close()
    if logs is not None:
        summary["logs"] = logs.paths
    if opts.plots_dir:
        summary["plots"] = [str(p) for p in plot_case(case, runs, opts.plots_dir)]
    # Case A's Euler baseline is expected to diverge at pitch pi/2: only the other runs count.
    failed = any(v.get("diverged") for k, v in summary.items() if isinstance(v, dict) and k != "euler")
    summary["ok"] = not (failed or summary.get("diverged"))
    return summary
