"""The ``fcstack`` command line. Each subcommand's work lives in its own module; this file only parses.

Exit status: 0 success, 1 a flight or run that failed (diverged, watchdog, link lost), 2 bad input
(a bad file, option or device), 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys

from fcstack import __version__
from fcstack.params import SCENARIO_NAMES, ConfigError


class UsageError(Exception):
    """Bad input from the user: printed on one line, exit status 2."""


def _jsonable(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else (1e308 if obj > 0 else -1e308)
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


def print_json(obj) -> None:
    print(json.dumps(_jsonable(obj), allow_nan=False))


def _add_config(p: argparse.ArgumentParser, scenario: bool = True) -> None:
    p.add_argument("--vehicle", metavar="FILE", help="vehicle TOML (default: the paper's section 4.1 quadrotor)")
    p.add_argument("--gains", metavar="FILE|NAME",
                   help="gains TOML, or a built-in set: paper (Tables 1 and 2, the default) or tracking")
    if scenario:
        p.add_argument("--scenario", metavar="NAME|FILE",
                       help=f"scenario: {', '.join(SCENARIO_NAMES)} or a TOML file")


def _add_log(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--log", metavar="FILE", help="MCAP flight log to write (default: ./flights/<time>-<kind>.mcap)")
    g.add_argument("--no-log", action="store_true", help="write no flight log")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="fcstack",
        description="Quadrotor companion flight-control stack: quaternion trajectory linearization control "
        "over MAVLink, with a bundled SITL plant, a board emulator and MCAP flight logs.",
    )
    ap.add_argument("--version", action="version", version=f"fcstack {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser("case", help="run the paper's simulation case A, B or C in-process",
                       description="Run one of the paper's simulation cases in-process (no network). "
                       "A: attitude tracking at pitch ~90 deg, quaternion vs Euler baseline. B: the 10.6 m "
                       "spiral with delays and disturbance pulses. C: case B with the improved and the "
                       "traditional structure.")
    p.add_argument("case", choices=("A", "B", "C", "a", "b", "c"), help="which case")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    p.add_argument("--plots", metavar="DIR", help="write the paper's figures for the case as PNG into DIR")
    _add_config(p)
    _add_log(p)

    from fcstack.runtime import commands as rc

    rc.add_parsers(sub, _add_config, _add_log)
    return ap


def cmd_case(args) -> int:
    from fcstack.cases import format_summary, plot_case, run_case
    from fcstack.params import load_gains, load_scenario, load_vehicle

    case = args.case.upper()
    vehicle, gains = load_vehicle(args.vehicle), load_gains(args.gains)
    from fcstack.cases import CASE_SCENARIOS

    scenario = load_scenario(args.scenario or CASE_SCENARIOS[case])
    logs = None
    if not args.no_log:
        from fcstack.logs import LogError
        from fcstack.runtime.caselog import CaseLogs

        logs = CaseLogs(args.log, case, vehicle, gains, scenario.source_text, scenario.control_hz, scenario.mode,
                        scenario.trajectory)
    try:
        summary, runs = run_case(case, vehicle, gains, scenario, logs.recorder if logs else None)
    except ValueError as e:
        raise UsageError(str(e)) from None
    except LogError as e:
        raise UsageError(str(e)) from None
    finally:
        if logs is not None:
            logs.close()
    if logs is not None:
        summary["logs"] = logs.paths
    if args.plots:
        summary["plots"] = [str(p) for p in plot_case(case, runs, args.plots)]
    if args.json:
        print_json(summary)
    else:
        print(format_summary(summary))
    failed = any(v.get("diverged") for k, v in summary.items() if isinstance(v, dict) and k != "euler")
    return 1 if failed or summary.get("diverged") else 0


GIL_SWITCH_INTERVAL_S = 0.0002


def _terminate(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    # SIGTERM behaves like Ctrl-C from the first moment, so every stop disarms and closes its log.
    signal.signal(signal.SIGTERM, _terminate)
    # The log writer is a thread: with CPython's default 5 ms switch interval it could hold the GIL for
    # a whole period while the control loop waits for it. A short interval bounds that wait.
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        if args.command == "case":
            return cmd_case(args)
        from fcstack.runtime import commands as rc

        return rc.dispatch(args)
    except (ConfigError, UsageError) as e:
        print(f"fcstack: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fcstack: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
