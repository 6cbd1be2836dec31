"""``fcstack log info``, ``fcstack replay`` and ``fcstack plot``."""

from __future__ import annotations

from pathlib import Path

from fcstack.cli import UsageError, print_json
from fcstack.logs import LogError, format_info, log_info


def _guard(fn):
    def wrapped(*args):
        from fcstack.plots import PlotError

        try:
            return fn(*args)
        except (LogError, PlotError) as e:
            raise UsageError(str(e)) from None

    return wrapped


@_guard
def cmd_log(args) -> int:
    if args.log_command == "export":
        return _export(args)
    info = log_info(args.file)
    if args.json:
        print_json(info)
    else:
        print(format_info(info))
    return 0


def _export(args) -> int:
    from fcstack.logs.export import export_csv, export_tlog

    if not args.tlog and not args.csv:
        raise UsageError("log export: give --tlog OUT, --csv DIR or both")
    if args.tlog:
        r = export_tlog(args.file, args.tlog)
        print(f"{r['tlog']}: {r['frames_rx']} frames received, {r['frames_tx']} sent")
    if args.csv:
        for path in export_csv(args.file, args.csv):
            print(path)
    return 0


@_guard
def cmd_replay(args) -> int:
    from fcstack.replay import format_replay, replay

    if args.out and Path(args.out).exists():
        raise UsageError(f"--out {args.out}: file exists; a flight log is never overwritten")
    result = replay(args.file, args.gains, args.structure, args.out)
    if args.json:
        print_json(result)
    else:
        print(format_replay(result))
    return 0


@_guard
def plot_log(path, outdir) -> list[Path]:
    from fcstack import plots
    from fcstack.logtrace import trace_from_log

    trace, measured, run = trace_from_log(path)
    if not trace.t:
        raise LogError(f"{path}: the log holds no navigation samples to plot")
    files = plots.plot_flight(trace, outdir, measured_rpm=measured)
    metrics = {"samples": len(trace.t), "duration_s": round(trace.t[-1] - trace.t[0], 3), **run}
    files.append(plots.summary_png(trace, outdir, Path(path).name, metrics, measured_rpm=measured))
    return files


def cmd_plot(args) -> int:
    files = plot_log(args.file, args.out)
    for f in files:
        print(f)
    return 0
