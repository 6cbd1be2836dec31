"""The ``fcstack`` argument parser: every subcommand, its options and their help."""

from __future__ import annotations

import argparse

from fcstack import __version__
from fcstack.app.fly import DEFAULT_GCS, DEFAULT_ORIGIN_TEXT, DEFAULT_PORT
from fcstack.app.realtime import DEFAULT_PRIORITY
from fcstack.config import GAINS_NAMES, SCENARIO_NAMES
from fcstack.core.wire import SERIAL_BAUD
from fcstack.runtime.live import DEFAULT_FOXGLOVE

CAMPAIGN_HELP = """\
fly a Monte Carlo campaign of dispersed flights, or one draw of it again

  fcstack campaign SPEC [--scheduler ADDR] [--workers N] [--out DIR] [--resume] [--json]
  fcstack campaign rerun OUT INDEX --log FILE [--json]

SPEC is a campaign file or a built-in campaign (robustness, case-b-spread). Draws are flown in batches,
vectorized, on Dask: by default a local cluster with one worker process per core; --scheduler connects to
a running one (`dask scheduler` and `dask worker tcp://HOST:8786 --nthreads 1` on each machine, with
fcstack installed). Each finished batch is written to OUT/results/ at once, so a stopped campaign
keeps what it finished and --resume completes it. At the end: OUT/results.parquet (one row per draw),
OUT/summary.txt and summary.json, OUT/plots/. `rerun` flies draw INDEX of the campaign in OUT through
the scalar simulation and writes an MCAP flight log that `fcstack replay` reproduces exactly."""


def _add_config(p: argparse.ArgumentParser, scenario: bool = True, scenario_default: str | None = None) -> None:
    p.add_argument("--vehicle", metavar="FILE", help="vehicle TOML (default: the paper's section 4.1 quadrotor)")
    p.add_argument("--gains", metavar="FILE|NAME",
                   help="gains TOML, or a built-in set: paper (Tables 1 and 2, the default) or tracking")
    if scenario:
        p.add_argument("--scenario", metavar="NAME|FILE",
                       help=f"scenario: {', '.join(SCENARIO_NAMES)} or a TOML file"
                       + (f" (default: {scenario_default})" if scenario_default else ""))


def _add_log(p: argparse.ArgumentParser, raw: bool = True) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--log", metavar="FILE", help="MCAP flight log to write (default: ./flights/<time>-<kind>.mcap)")
    g.add_argument("--no-log", action="store_true", help="write no flight log")
    if raw:
        _add_log_raw(p)


def _add_log_raw(p: argparse.ArgumentParser) -> None:
    p.add_argument("--log-raw", action="store_true", help="keep every raw MAVLink frame in the log, the 250 Hz stream's too (default: the navigation samples', "
                   "motor commands' and RAW_RPM frames are left out of /mavlink/*; their values are logged "
                   "decoded, exactly, in /step and /motor_rpm)")


def _add_realtime(p: argparse.ArgumentParser) -> None:
    p.add_argument("--realtime-priority", type=int, nargs="?", const=DEFAULT_PRIORITY, metavar="N",
                   help=f"run at SCHED_FIFO priority N (default {DEFAULT_PRIORITY}) with memory locked; needs root, "
                   "CAP_SYS_NICE or an rtprio limit")
    p.add_argument("--cpu", type=int, metavar="K", help="pin the process to core K")


def _add_view(p: argparse.ArgumentParser) -> None:
    p.add_argument("--foxglove", nargs="?", const=DEFAULT_FOXGLOVE, metavar="HOST:PORT",
                   help=f"stream the flight live to Foxglove over WebSocket (default address {DEFAULT_FOXGLOVE}; "
                   "in Foxglove: Open connection, Foxglove WebSocket, ws://HOST:PORT)")
    p.add_argument("--quiet", action="store_true", help="no status line on stderr during the run")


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
    _add_log(p, raw=False)

    p = sub.add_parser("sitl", help="run the bundled plant as a MAVLink board/SITL",
                       description="The bundled quadrotor plant, playing the flight-controller board and the "
                       "navigation unit over MAVLink (docs/PROTOCOL.md). It streams navigation samples, applies motor "
                       "commands, runs its watchdog and prints a summary at the end. Without --scenario: in real time "
                       "'ground' (at rest on the ground, disarmed, rotors stopped, until interrupted, re-armable: for "
                       "a companion flown by an operator), in lockstep 'hover' (airborne at hover trim, the run "
                       "ends at the disarm: for scripted flights). On a scenario with a ground the board can be "
                       "armed again after a disarm, and keeps the physics running in real time while disarmed.")
    p.add_argument("--listen", default=f"udpin:127.0.0.1:{DEFAULT_PORT}", metavar="CONN",
                   help="connection to serve (default: %(default)s; port 0 picks a free one)")
    p.add_argument("--lockstep", action="store_true",
                   help="advance the physics only when the answer to each sample arrives (repeatable, faster "
                   "than real time)")
    p.add_argument("--duration", type=float, metavar="S", help="simulated seconds to run (default: the scenario's)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--signing-key", metavar="FILE", help="32-byte MAVLink 2 signing key (raw or 64 hex digits)")
    p.add_argument("--ready-file", metavar="FILE", help="write the bound address here once listening")
    _add_config(p, scenario_default="ground in real time, hover in lockstep")
    _add_realtime(p)
    _add_log(p)
    _add_view(p)

    p = sub.add_parser("fly", help="fly a trajectory with the TLC controller over MAVLink",
                       description="The companion stack: heartbeats, arms, runs the TLC cascade on each "
                       "navigation sample and answers it with ACTUATOR_OUTPUT_STATUS, disarms at the end and "
                       "prints a summary. Connection strings follow pymavlink/MAVProxy: udpout:HOST:PORT, "
                       "udpin:HOST:PORT, tcp:HOST:PORT, /dev/ttyUSB0,921600.")
    p.add_argument("--connect", default=f"udpout:127.0.0.1:{DEFAULT_PORT}", metavar="CONN",
                   help="link to the board or SITL (default: %(default)s)")
    p.add_argument("--trajectory", metavar="hover|spiral|FILE",
                   help="fly this scripted flight (arm, fly, disarm, exit) while ground stations watch and may take "
                   "over: hover: hold the origin; spiral: Case B's path from the first sample after the arm; or a "
                   "TOML file with a [trajectory] table. Without --trajectory and --duration fly waits disarmed "
                   "for an operator on the ground-station links until interrupted; with --duration alone it hovers")
    p.add_argument("--duration", type=float, metavar="S",
                   help="flight time of the scripted flight after the arm (default: 100 s for the spiral, 20 s "
                   "otherwise)")
    p.add_argument("--rate", type=int, default=250, metavar="HZ",
                   help="control rate, must match the board's sample rate (default: %(default)s)")
    p.add_argument("--structure", choices=("improved", "traditional"), help="override the gains file's structure")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", dest="lockstep", action="store_const", const=True,
                      help="use the lockstep watchdog rule (default: as the board's heartbeat says)")
    mode.add_argument("--real-time", dest="lockstep", action="store_const", const=False,
                      help="use the real-time watchdog rule whatever the board says")
    p.add_argument("--wait", type=float, default=60.0, metavar="S",
                   help="how long to wait for the board's heartbeat before giving up (default: %(default)s)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--signing-key", metavar="FILE", help="32-byte MAVLink 2 signing key (raw or 64 hex digits)")
    gcs = p.add_mutually_exclusive_group()
    gcs.add_argument("--gcs", action="append", metavar="CONN",
                     help="a ground-station endpoint, repeatable: udpout:HOST:PORT (QGroundControl, MAVSDK, MAVProxy "
                     "listening there), udpin:HOST:PORT (serves every client heard in the last 5 s), tcpin:..., "
                     f"tcp:...; fly is system 1, component 1 there (default: {DEFAULT_GCS})")
    gcs.add_argument("--no-gcs", action="store_true", help="no ground-station endpoint")
    p.add_argument("--gcs-signing-key", metavar="FILE",
                   help="accept only MAVLink 2 frames signed with this key on the ground-station links (and sign "
                   "ours); unsigned or forged frames are dropped and counted")
    p.add_argument("--origin", metavar="LAT,LON,ALT",
                   help="geodetic position of the NED origin, degrees and metres above sea level, for the ground "
                   f"station's map (default: {DEFAULT_ORIGIN_TEXT}, PX4 SITL's home)")
    _add_config(p, scenario=False)
    _add_realtime(p)
    _add_log(p)
    _add_view(p)

    p = sub.add_parser("demo", help="the main job: a Case B spiral flown over MAVLink against the SITL",
                       description="Starts `fcstack sitl` in lockstep on a free loopback port, flies the Case B "
                       "spiral with `fcstack fly` over MAVLink, prints the tracking summary, and writes the "
                       "flight logs and plots to a folder it names.")
    p.add_argument("--out", metavar="DIR", help="output folder (default: ./flights/demo-<time>)")
    p.add_argument("--scenario", default="case-b", metavar="NAME|FILE", help="SITL scenario (default: %(default)s)")
    p.add_argument("--duration", type=float, metavar="S", help="flight time (default: the scenario's)")
    p.add_argument("--real-time", action="store_true", help="run the SITL in real time instead of lockstep")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    _add_log_raw(p)
    _add_view(p)

    p = sub.add_parser("board", help="board emulator on a pty or serial port",
                       description="The bundled plant as a flight-controller board on a serial line: a new "
                       "pseudo-terminal (default) or a real port. Both directions go through a model of a UART "
                       "at the baud rate (bytes queue beyond baud/10 bytes per second) with optional bit errors, "
                       "byte drops and stalls. Connect with `fcstack fly --connect DEVICE,BAUD`. With --qemu the "
                       "board is the firmware in C on an emulated Cortex-M4 (needs qemu-system-arm).")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--pty", action="store_true",
                       help="open a new pseudo-terminal and print its device path (the default)")
    where.add_argument("--port", metavar="DEVICE", help="serve a real serial port instead (the hardware paces)")
    where.add_argument("--qemu", action="store_true",
                       help="run the board firmware (C, Cortex-M4F) on QEMU's mps2-an386 instead of the Python "
                       "board, with the plant on its second UART; the companion's pty as with --pty")
    p.add_argument("--firmware", metavar="ELF", help="with --qemu: the firmware to boot (default: build it, as "
                   "`fcstack firmware build` does, into a per-user cache)")
    p.add_argument("--baud", type=int, default=SERIAL_BAUD, help="line rate, 8N1 (default: %(default)s)")
    p.add_argument("--lockstep", action="store_true",
                   help="advance the physics only when the answer to each sample arrives")
    p.add_argument("--duration", type=float, metavar="S", help="simulated seconds to run (default: the scenario's)")
    p.add_argument("--bit-error-rate", type=float, default=0.0, metavar="X",
                   help="probability that each bit is flipped, both directions (default: 0)")
    p.add_argument("--drop-rate", type=float, default=0.0, metavar="X",
                   help="probability that each byte is lost, both directions (default: 0)")
    p.add_argument("--stall-ms", type=float, default=0.0, metavar="MS",
                   help="hold both lines for MS at every --stall-every (default: 0, no stalls)")
    p.add_argument("--stall-every", type=float, default=1.0, metavar="S",
                   help="wall-clock interval between stalls (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the fault draws (default: 0)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--signing-key", metavar="FILE", help="32-byte MAVLink 2 signing key (raw or 64 hex digits)")
    p.add_argument("--ready-file", metavar="FILE", help="write the device path here once serving")
    p.add_argument("--capture-rx", metavar="FILE",
                   help="write the bytes that reached the board (after the line's faults) as `T_MS HEX` lines, "
                   "the input format of the C reference")
    _add_config(p)
    _add_realtime(p)
    _add_log(p)

    p = sub.add_parser("firmware", help="build the board firmware (C) for the Cortex-M4 or the host",
                       description="Build the board side of the wire contract as firmware: the C board core "
                       "with the MPS2 AN386 (Cortex-M4F) hardware layer, which `fcstack board --qemu` boots, "
                       "or with the host layer for tests. Prints flash and RAM use against the paper's board "
                       "(2 MB flash, 260 KB RAM). Needs gcc-arm-none-eabi and libnewlib-arm-none-eabi.")
    fsub = p.add_subparsers(dest="firmware_command", metavar="ACTION", required=True)
    q = fsub.add_parser("build", help="cross-compile the firmware; print flash and RAM use",
                        description="Generate the MAVLink C headers (mavgen, from the installed pymavlink) and "
                        "compile the firmware; an unchanged build is reused.")
    q.add_argument("--target", choices=("m4", "host"), default="m4",
                   help="m4: Cortex-M4F for the MPS2 AN386 (default); host: the test build")
    q.add_argument("--out", metavar="DIR", default="build/firmware", help="build folder (default: %(default)s)")
    q.add_argument("--json", action="store_true", help="print the build report as one JSON object")

    p = sub.add_parser("log", help="inspect a flight log", description="Inspect an MCAP flight log.")
    lsub = p.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    q = lsub.add_parser("info", help="duration, channels, counts, configuration, events, completeness",
                        description="Summarise a flight log: duration, channels and message counts, vehicle and "
                        "gains, events (arm, disarm, watchdogs, rejected input) and whether it is complete.")
    q.add_argument("file", help="MCAP flight log")
    q.add_argument("--json", action="store_true", help="print one JSON object")
    q = lsub.add_parser("export", help="write the raw MAVLink as a .tlog, the main channels as CSV",
                        description="Export a flight log: --tlog writes a standard timestamped MAVLink telemetry "
                        "log (both directions; mavlogdump.py, MAVExplorer, QGroundControl and Mission Planner read "
                        "it) of what the log captured: a log written without --log-raw holds every frame but the "
                        "250 Hz stream's (navigation samples, motor commands, RAW_RPM), whose values --csv has; "
                        "--csv writes one CSV per main channel (/nav, /reference, /control, ...).")
    q.add_argument("file", help="MCAP flight log")
    q.add_argument("--tlog", metavar="OUT", help="telemetry log to write (never overwritten)")
    q.add_argument("--csv", metavar="DIR", help="folder for the CSV files")
    q = lsub.add_parser("gains", help="write the gains in force at the end of a flight as a gains TOML",
                        description="Write the gains in force at the end of a flight (the logged set with every "
                        "change made in flight) as a gains TOML file that fly --gains, demo --gains and "
                        "replay --gains accept.")
    q.add_argument("file", help="MCAP flight log")
    q.add_argument("-o", "--out", metavar="FILE", required=True, help="gains TOML to write (never overwritten)")

    p = sub.add_parser("replay", help="replay a flight log through the controller and compare",
                       description="Feed the logged navigation samples and references through the controller "
                       "and compare its motor commands with the logged ones. With the logged configuration the "
                       "difference is exactly 0; with --gains or --structure it shows how the commands would "
                       "have differed.")
    p.add_argument("file", help="MCAP flight log (from fly, demo or case)")
    p.add_argument("--gains", metavar="FILE", help="replay with these gains instead of the logged ones")
    p.add_argument("--structure", choices=("improved", "traditional"), help="replay with this structure")
    p.add_argument("--out", metavar="FILE", help="write the replayed commands to a new MCAP log")
    p.add_argument("--json", action="store_true", help="print one JSON object")

    p = sub.add_parser("plot", help="draw the figure set of a flight log",
                       description="Draw the paper's figure set from a flight log (3-D path, position, velocity, "
                       "attitude and rate tracking, xi, torque and force commands, motor speeds commanded and "
                       "measured) as PNG, and a one-page summary.png.")
    p.add_argument("file", help="MCAP flight log")
    p.add_argument("-o", "--out", metavar="DIR", required=True, help="folder for the PNG files")

    p = sub.add_parser("campaign", help="Monte Carlo campaign of dispersed flights (vectorized, on Dask)",
                       description=CAMPAIGN_HELP, formatter_class=argparse.RawDescriptionHelpFormatter,
                       usage="fcstack campaign SPEC [options] | fcstack campaign rerun OUT INDEX --log FILE")
    p.add_argument("spec", metavar="SPEC", help="campaign file or built-in name, or the word rerun")
    p.add_argument("rest", nargs="*", metavar="OUT INDEX", help="for rerun: the campaign folder and the draw")
    p.add_argument("--scheduler", metavar="ADDR", help="Dask scheduler to use (default: a local cluster)")
    p.add_argument("--workers", type=int, metavar="N", help="local cluster worker processes (default: one per core)")
    p.add_argument("--out", metavar="DIR", help="output folder (default: ./flights/campaign-<name>-<time>)")
    p.add_argument("--resume", action="store_true", help="complete the campaign already in --out")
    p.add_argument("--log", metavar="FILE", help="rerun: the MCAP flight log to write")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")

    p = sub.add_parser("bench", help="measure controller, codec, loop latency and lockstep speed",
                       description="Benchmarks: controller step, MAVLink encode/decode, UDP loopback latency, "
                       "lockstep real-time factor and logging overhead, as median and p99, with the machine.")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="fewer repetitions (a smoke run)")
    p.add_argument("--soak", type=float, default=0.0, metavar="S",
                   help="also fly a lockstep hover of S simulated seconds (3600: an hour) and report both processes' "
                   "memory after the first minute and at the end")
    p.add_argument("--only", choices=("campaign",), help="measure one section only (campaign: the vectorized "
                   "engine per batch size beside the scalar path, and 2 Dask workers against 1)")

    p = sub.add_parser("gains", help="check a gain set: loop margins, delay tolerance, time-scale separation",
                       description="Gain-set tools.")
    gsub = p.add_subparsers(dest="gains_command", metavar="ACTION", required=True)
    q = gsub.add_parser("check", help="linearized bandwidths, margins and stability of a gain set",
                        description="Linearize the cascade about hover with the vehicle's motor model: per loop the "
                        "designed bandwidth and damping, the crossover and phase margin with the loop broken at its "
                        "sensor, the extra sensor delay it tolerates; the time-scale separation between consecutive "
                        "loops and the differentiator-to-loop ratios (warnings below 3). Exit status 0: stable; 1: the "
                        "linearized closed loop is unstable and the gain set is refused; 2: a bad file.")
    q.add_argument("file", metavar="FILE|NAME", help="gains TOML, or a built-in set: paper, tracking")
    q.add_argument("--vehicle", metavar="FILE", help="vehicle TOML (default: the paper's section 4.1 quadrotor)")
    q.add_argument("--scenario", metavar="NAME|FILE", help="take the sensor delays and control rate from this scenario "
                   "(default: no delays, 250 Hz)")
    q.add_argument("--json", action="store_true", help="print one JSON object")

    p = sub.add_parser("config", help="print a built-in parameter file (a template for your own)",
                       description="Print a built-in vehicle, gains or scenario file, to copy and edit: "
                       "fcstack config dump gains tracking > my-gains.toml")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    q = csub.add_parser("dump", help="print a built-in file on stdout")
    q.add_argument("kind", choices=("vehicle", "gains", "scenario"), help="which kind of file")
    q.add_argument("name", nargs="?", help=f"gains: {', '.join(GAINS_NAMES)} (default paper); scenario: "
                   f"{', '.join(SCENARIO_NAMES)} (default hover)")
    return ap
