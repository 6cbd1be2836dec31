"""Wiring of ``fcstack sitl``, ``fcstack fly`` and ``fcstack demo``: files, links, logs, the loop, summaries."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fcstack.cases import fmt_value
from fcstack.cli import UsageError, print_json
from fcstack.control.tlc import TlcController
from fcstack.link.codec import BOARD, COMPANION, MavlinkCodec
from fcstack.link.errors import LinkClosed, LinkError
from fcstack.link.signing import MavlinkSigning, load_key
from fcstack.link.transport import open_link
from fcstack.params import load_gains, load_scenario, load_trajectory, load_vehicle
from fcstack.runtime.companion import Companion
from fcstack.runtime.live import fan_out
from fcstack.runtime.loop import LoopStats, run, timing_summary
from fcstack.trajectory import make_reference
from sitl.board import BoardCore


LOCKSTEP_SPIN_S = 0.002  # see runtime.loop.run
REAL_TIME_WAKE_EARLY_S = 0.0005


def signing_from_args(path):
    if not path:
        return None
    try:
        return MavlinkSigning(load_key(path))
    except (OSError, ValueError, LinkError) as e:
        raise UsageError(f"--signing-key {path}: {e}") from None


def open_transport(conn: str):
    try:
        return open_link(conn)
    except LinkError as e:
        raise UsageError(str(e)) from None


def open_flight_log(args, kind, config, attachments, lockstep):
    if getattr(args, "no_log", False):
        return None
    from fcstack.logs import LogError
    from fcstack.runtime.record import open_log

    try:
        return open_log(args.log, kind, config, attachments, lockstep)
    except LogError as e:
        raise UsageError(str(e)) from None


def open_views(args, writer, lockstep: bool, kind: str, controller=None):
    """The live view (``--foxglove``) and the status line (unless ``--quiet``) of a run; either may be None."""
    from fcstack.runtime.live import LiveViewError, open_live_view, open_status_line

    try:
        live = open_live_view(args, writer, lockstep, kind)  # imports the log package only when asked
    except LiveViewError as e:
        raise UsageError(str(e)) from None
    return live, open_status_line(args, f"fcstack {kind}", controller)


def check_views(args) -> None:
    from fcstack.runtime.live import LiveViewError, check_view_options

    try:
        check_view_options(args)
    except LiveViewError as e:
        raise UsageError(str(e)) from None


def close_views(live, status) -> None:
    if status is not None:
        status.close()
    if live is not None:
        live.close()


def idle_link(link, writer):
    """The link as the loop sees it: the log is written in the loop's waiting time (runtime.idle)."""
    if writer is None:
        return link
    from fcstack.runtime.idle import IdleWork

    return IdleWork(link, writer.idle_work)


def report(summary: dict, as_json: bool, title: str) -> int:
    """Print a run's summary (one JSON object, or readable text); its exit status."""
    if as_json:
        print_json(summary)
    else:
        print(format_summary(title, summary))
    return 0 if summary["ok"] else 1


def format_summary(title: str, d: dict, indent: str = "  ") -> str:
    lines = [title] if title else []
    for k, v in d.items():
        if k == "events":
            lines.append(f"{indent}events:")
            lines += [f"{indent}  [{e.get('t_wall_s', 0):8.3f} s] {e['kind']}: {e['text']}" for e in v]
        elif isinstance(v, dict):
            inner = ", ".join(f"{a}={fmt_value(b)}" for a, b in v.items() if not isinstance(b, dict | list))
            lines.append(f"{indent}{k}: {inner}")
        else:
            lines.append(f"{indent}{k}: {fmt_value(v)}")
    return "\n".join(lines)


# --- fcstack sitl -------------------------------------------------------------------------------------


def cmd_sitl(args) -> int:
    check_views(args)
    vehicle, scenario = load_vehicle(args.vehicle), load_scenario(args.scenario)
    signing = signing_from_args(args.signing_key)
    link = open_transport(args.listen)
    writer = open_flight_log(args, "sitl", {"scenario": scenario.name, "lockstep": args.lockstep,
                                 "control_hz": scenario.control_hz, "physics_hz": scenario.physics_hz},
                  {"vehicle.toml": vehicle.source_text, "scenario.toml": scenario.source_text}, args.lockstep)
    rec = None
    live, status = open_views(args, writer, args.lockstep, "sitl")
    sink = live.sink if live else writer
    if sink is not None:
        from fcstack.runtime.record import Recorder

        rec = Recorder(sink, args.lockstep)
    board = BoardCore(vehicle, scenario, args.lockstep, time.monotonic(), args.duration,
                      codec=MavlinkCodec(*BOARD, signing=signing, peer=COMPANION),
                      tap=fan_out(rec.tap if rec else None, status.tap if status else None))
    addr = getattr(link, "local_address", None)
    where = f"{addr[0]}:{addr[1]}" if addr else args.listen
    if args.ready_file:
        Path(args.ready_file).write_text(f"{where}\n")
    print(f"fcstack sitl: scenario {scenario.name}, {'lockstep' if args.lockstep else 'real time'}, "
          f"listening on {where}", file=sys.stderr, flush=True)
    try:
        run(idle_link(link, sink), board, raw_tap=rec.raw if rec else None,
            spin_s=LOCKSTEP_SPIN_S if args.lockstep else 0.0,
            wake_early_s=0.0 if args.lockstep else REAL_TIME_WAKE_EARLY_S)
    except KeyboardInterrupt:
        board.finish(time.monotonic(), True, "interrupted")
    except LinkClosed as e:
        board.finish(time.monotonic(), True, f"link closed: {e}")
    finally:
        link.close()
        close_views(live, status)
        if writer is not None:
            writer.close()
    summary = board.summary()
    # udpin drops datagrams from any address but the companion's before the codec sees them.
    if hasattr(link, "dropped_foreign"):
        summary["link"]["dropped_foreign"] = link.dropped_foreign
    if writer is not None:
        summary["log"] = str(writer.path)
    return report(summary, args.json, "fcstack sitl summary")


# --- fcstack fly --------------------------------------------------------------------------------------


def cmd_fly(args) -> int:
    return report(run_fly(args), args.json, "fcstack fly summary")


def run_fly(args) -> dict:
    """Everything ``fcstack fly`` does but printing the summary, which it returns."""
    check_views(args)
    vehicle, gains = load_vehicle(args.vehicle), load_gains(args.gains)
    trajectory = load_trajectory(args.trajectory)
    if trajectory.kind == "pitch-sine":
        raise UsageError("--trajectory: pitch-sine is attitude-only; fly needs a position trajectory")
    if args.rate <= 0 or 1000 % args.rate:
        raise UsageError(f"--rate {args.rate}: the control period must be a whole number of milliseconds")
    duration = args.duration if args.duration is not None else (100.0 if trajectory.kind == "spiral" else 20.0)
    if duration <= 0:
        raise UsageError("--duration must be > 0")
    signing = signing_from_args(args.signing_key)
    from firmware_bridge.contract import BudgetError
    from firmware_bridge.serial_budget import serial_link_budget

    try:
        budget = serial_link_budget(args.connect, args.rate, signing is not None)
    except BudgetError as e:
        raise UsageError(f"--connect {args.connect} at --rate {args.rate} Hz: {e}") from None
    controller = TlcController(vehicle, gains, args.rate, "position", structure=args.structure)
    link = open_transport(args.connect)
    if budget is not None:
        print(f"fcstack fly: serial link budget: {budget.summary()}", file=sys.stderr, flush=True)
    return fly(link, controller, make_reference(trajectory), duration, vehicle, args, signing,
               {"vehicle.toml": vehicle.source_text, "gains.toml": gains.source_text},
               {"trajectory": trajectory.kind, "trajectory_params": json.dumps(trajectory.params),
                "control_hz": args.rate, "structure": controller.structure, "mode": "position",
                "attitude_law": "quaternion", "duration_s": duration})


def fly(link, controller, reference, duration, vehicle, args, signing, attachments, config) -> dict:
    codec = MavlinkCodec(*COMPANION, signing=signing, peer=BOARD)
    # The log is opened once we know the mode; until then taps go nowhere.
    comp = Companion(controller, reference, duration, time.monotonic(), vehicle.omega_max_rad_s, codec,
                     lockstep=args.lockstep)
    stats = LoopStats()
    writer = rec = live = status = None
    status_every = 2.0
    t_start = time.monotonic()
    next_status = t_start + status_every
    try:
        # Phase 1: wait for the board, with a visible status line.
        while not comp.board_seen and not comp.done:
            now = time.monotonic()
            comp.poll(now)
            for d in comp.outbox:
                link.send(d)
            comp.outbox.clear()
            data = link.recv(0.1)
            if data:
                comp.receive(data, time.monotonic())
            now = time.monotonic()
            if not comp.board_seen and now >= next_status:
                print(f"fcstack fly: waiting for the board's heartbeat on {args.connect} "
                      f"({now - t_start:.0f} s)", file=sys.stderr, flush=True)
                next_status = now + status_every
            if not comp.board_seen and now - t_start > args.wait:
                comp.fail(now, f"no board heartbeat on {args.connect} within {args.wait:g} s")
        if not comp.done:
            print(f"fcstack fly: board found ({'lockstep' if comp.lockstep else 'real time'}); arming",
                  file=sys.stderr, flush=True)
            writer = open_flight_log(args, "fly", config, attachments, comp.lockstep)
            live, status = open_views(args, writer, comp.lockstep, "fly", controller)
            sink = live.sink if live else writer
            if sink is not None:
                from fcstack.runtime.record import Recorder

                rec = Recorder(sink, comp.lockstep, controller)
            comp.tap = fan_out(rec.tap if rec else None, status.tap if status else None)
            run(idle_link(link, sink), comp, raw_tap=rec.raw if rec else None, stats=stats,
                spin_s=LOCKSTEP_SPIN_S if comp.lockstep else 0.0)
    except KeyboardInterrupt:
        comp.abort(time.monotonic(), "interrupted")
        _drain(link, comp)
    except LinkClosed as e:
        comp.fail(time.monotonic(), f"link lost: {e}: treated as navigation loss")
    finally:
        link.close()
        if rec is not None:
            rec.link(time.monotonic(), comp.codec.counters.as_dict())
        close_views(live, status)
        if writer is not None:
            writer.close()
    out = comp.summary()
    out.update(timing_summary(stats, None if comp.lockstep else controller.dt))
    if writer is not None:
        out["log"] = str(writer.path)
    if not out["ok"]:
        print(f"fcstack fly: {out['reason']}", file=sys.stderr)
    return out


def _drain(link, comp) -> None:
    with contextlib.suppress(LinkError, OSError):  # best effort on the way out
        for d in comp.outbox:
            link.send(d)
    comp.outbox.clear()


# --- fcstack demo -------------------------------------------------------------------------------------


def cmd_demo(args) -> int:
    check_views(args)
    load_scenario(args.scenario)  # fail early on a bad name
    out = Path(args.out or Path("flights") / time.strftime("demo-%Y%m%d-%H%M%S"))
    out.mkdir(parents=True, exist_ok=True)
    ready = Path(tempfile.mkdtemp()) / "ready"
    sitl_cmd = [sys.executable, "-m", "fcstack", "sitl", "--listen", "udpin:127.0.0.1:0", "--scenario", args.scenario,
                "--json", "--ready-file", str(ready), "--log", str(out / "sitl.mcap"), "--quiet"]
    if not args.real_time:
        sitl_cmd.append("--lockstep")
    if args.duration:
        sitl_cmd += ["--duration", str(args.duration)]
    print(f"fcstack demo: starting the SITL ({args.scenario}, {'real time' if args.real_time else 'lockstep'})",
          file=sys.stderr, flush=True)
    proc = subprocess.Popen(sitl_cmd, stdout=subprocess.PIPE, text=True, env={**os.environ})
    try:
        t0 = time.monotonic()
        while not ready.exists() or not ready.read_text().strip():
            if proc.poll() is not None or time.monotonic() - t0 > 20:
                raise UsageError("the SITL did not start")
            time.sleep(0.02)
        addr = ready.read_text().strip()
        scenario = load_scenario(args.scenario)
        fly_args = ["fly", "--connect", f"udpout:{addr}", "--trajectory", "spiral" if scenario.trajectory.kind ==
                    "spiral" else "hover", "--json", "--log", str(out / "flight.mcap"),
                    "--duration", str(args.duration or scenario.duration_s), "--rate", str(scenario.control_hz)]
        fly_args += ["--quiet"] * args.quiet + (["--foxglove", args.foxglove] if args.foxglove else [])
        from fcstack.cli import build_parser

        fly_summary = run_fly(build_parser().parse_args(fly_args))
        sitl_out, _ = proc.communicate(timeout=30)
        sitl_summary = json.loads(sitl_out) if sitl_out.strip() else {}
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(10)
    result = {"out": str(out), "fly": fly_summary, "sitl": sitl_summary}
    truth = sitl_summary.get("truth", {})
    result["tracking"] = dict(truth)
    if (out / "sitl.mcap").exists() and (out / "flight.mcap").exists():
        from fcstack.logtrace import true_attitude_error_max

        result["tracking"]["xi_max"] = true_attitude_error_max(out / "sitl.mcap", out / "flight.mcap")
    if not args.no_plots:
        from fcstack.runtime.logcmds import plot_log

        try:
            result["plots"] = [str(p) for p in plot_log(out / "flight.mcap", out / "plots")]
        except UsageError as e:  # e.g. matplotlib missing: the flight itself still counts
            print(f"fcstack demo: no plots: {e}", file=sys.stderr)
            result["plots"] = []
    if args.json:
        print_json(result)
    else:
        print(f"fcstack demo: {scenario.name} ({scenario.trajectory.kind}) over MAVLink ({fly_summary.get('mode')})")
        print(format_summary("tracking of the true state (from the SITL)", result["tracking"]))
        print(format_summary("flight (companion)", {k: v for k, v in fly_summary.items() if k != "events"}))
        print(f"logs and plots in {out}/")
    return 0 if fly_summary["ok"] and sitl_summary.get("ok") else 1
