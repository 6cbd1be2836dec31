"""One handler a subcommand: the parsed arguments into typed options, the plain function, the printout."""

from __future__ import annotations

import sys

from fcstack.app.bench import run_bench
from fcstack.app.board import BoardOptions, run_board
from fcstack.app.case import CaseOptions, run_case_command
from fcstack.app.config import builtin_text
from fcstack.app.demo import DemoOptions, run_demo
from fcstack.app.firmware import FirmwareOptions, run_firmware_build
from fcstack.app.fly import DEFAULT_GCS, FlyOptions, run_fly
from fcstack.app.gains import gains_check, report_dict
from fcstack.app.logs import export, final_gains, info, plot_log, replay_log
from fcstack.app.sitl import SitlOptions, run_sitl
from fcstack.cli.campaign import cmd_campaign
from fcstack.cli.console import Console
from fcstack.cli.output import format_case, format_summary, print_json
from fcstack.control.analysis import format_report
from fcstack.logs import format_info
from fcstack.replay import format_replay
from firmware_bridge.firmware_build import format_build


def progress_to_stderr(command: str):
    return Console(command).progress


INTERRUPTED = 130


def report(summary: dict, as_json: bool, title: str) -> int:
    """Print a run's summary (one JSON object, or readable text); its exit status (130 when interrupted)."""
    if as_json:
        print_json(summary)
    else:
        print(format_summary(title, summary))
    if summary.get("interrupted"):
        return INTERRUPTED
    return 0 if summary["ok"] else 1


def cmd_case(args) -> int:
    summary = run_case_command(CaseOptions(args.case, args.plots, args.vehicle, args.gains, args.scenario, args.log,
                                           args.no_log))
    if args.json:
        print_json(summary)
    else:
        print(format_case(summary))
    return 0 if summary["ok"] else 1


def cmd_sitl(args) -> int:
    console = Console("sitl")
    try:
        summary = run_sitl(SitlOptions(args.listen, args.lockstep, args.duration, args.signing_key, args.ready_file,
                                       args.vehicle, args.scenario, args.log, args.no_log, args.realtime_priority,
                                       args.cpu, foxglove=args.foxglove, quiet=args.quiet, log_raw=args.log_raw),
                           console.progress, console.status)
    finally:
        console.close()
    return report(summary, args.json, "fcstack sitl summary")


def cmd_fly(args) -> int:
    console = Console("fly")
    try:
        summary = run_fly(FlyOptions(args.connect, args.trajectory, args.duration, args.rate, args.structure,
                                     args.lockstep, args.wait, args.signing_key, args.vehicle, args.gains, args.log,
                                     args.no_log, args.realtime_priority, args.cpu, foxglove=args.foxglove,
                                     quiet=args.quiet, gcs=tuple(args.gcs) if args.gcs else (DEFAULT_GCS,),
                                     no_gcs=args.no_gcs, gcs_signing_key=args.gcs_signing_key,
                                     origin=args.origin, log_raw=args.log_raw), console.progress, console.status)
    finally:
        console.close()
    if not summary["ok"]:
        print(f"fcstack fly: {summary['reason']}", file=sys.stderr)
    return report(summary, args.json, "fcstack fly summary")


def cmd_demo(args) -> int:
    console = Console("demo")
    try:
        result = run_demo(DemoOptions(args.out, args.scenario, args.duration, args.real_time, not args.no_plots,
                                      args.foxglove, args.quiet, args.log_raw), console.progress, console.status)
    finally:
        console.close()
    fly = result["fly"]
    if not fly["ok"]:
        print(f"fcstack demo: {fly['reason']}", file=sys.stderr)
    if args.json:
        print_json(result)
    else:
        print(f"fcstack demo: {result['scenario']} ({result['trajectory']}) over MAVLink ({fly.get('mode')})")
        print(format_summary("tracking of the true state (from the SITL)", result["tracking"]))
        print(format_summary("flight (companion)", {k: v for k, v in fly.items() if k != "events"}))
        print(f"logs and plots in {result['out']}/")
    return 0 if result["ok"] else 1


def cmd_board(args) -> int:
    summary = run_board(BoardOptions(args.port, args.baud, args.lockstep, args.duration, args.bit_error_rate,
                                     args.drop_rate, args.stall_ms, args.stall_every, args.seed, args.signing_key,
                                     args.ready_file, args.capture_rx, args.vehicle, args.scenario, args.log,
                                     args.no_log, args.realtime_priority, args.cpu, args.qemu, args.firmware,
                                     args.log_raw), progress_to_stderr("board"))
    return report(summary, args.json, "fcstack board --qemu summary" if args.qemu else "fcstack board summary")


def cmd_firmware(args) -> int:
    built = run_firmware_build(FirmwareOptions(args.target, args.out))
    if args.json:
        print_json(built)
    else:
        print(format_build(built))
    return 0


def cmd_log(args) -> int:
    if args.log_command == "gains":
        result = final_gains(args.file, args.out)
        print(f"{result['out']}: gains {result['name']!r} with {result['changes']} change(s) made in flight")
        return 0
    if args.log_command == "export":
        result = export(args.file, args.tlog, args.csv)
        if "tlog" in result:
            t = result["tlog"]
            print(f"{t['tlog']}: {t['frames_rx']} frames received, {t['frames_tx']} sent")
            if t["note"]:
                print(f"note: {t['note']}")
        for path in result.get("csv", ()):
            print(path)
        return 0
    d = info(args.file)
    if args.json:
        print_json(d)
    else:
        print(format_info(d))
    return 0


def cmd_replay(args) -> int:
    result = replay_log(args.file, args.gains, args.structure, args.out)
    if args.json:
        print_json(result)
    else:
        print(format_replay(result))
    return 0


def cmd_plot(args) -> int:
    for f in plot_log(args.file, args.out):
        print(f)
    return 0


def cmd_bench(args) -> int:
    out = run_bench(args.quick, args.soak, args.only)
    if args.json:
        print_json(out)
    else:
        for k, v in out.items():
            print(format_summary(k, v) if isinstance(v, dict) else f"{k}: {v}")
    return 0


def cmd_gains(args) -> int:
    report = gains_check(args.file, args.vehicle, args.scenario)
    if args.json:
        print_json(report_dict(report))
    else:
        print(format_report(report))
    for w in report.warnings:
        print(f"fcstack gains check: warning: {w}", file=sys.stderr)
    return 0 if report.stable else 1


def cmd_config(args) -> int:
    print(builtin_text(args.kind, args.name), end="")
    return 0


HANDLERS = {"case": cmd_case, "sitl": cmd_sitl, "fly": cmd_fly, "demo": cmd_demo, "board": cmd_board,
            "log": cmd_log, "replay": cmd_replay, "plot": cmd_plot, "bench": cmd_bench, "gains": cmd_gains,
            "config": cmd_config, "campaign": cmd_campaign, "firmware": cmd_firmware}
