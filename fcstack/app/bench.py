"""``fcstack bench``: where the time goes, measured in one run so the figures compare as ratios.

Controller step, the setpoint generator's step and retarget, MAVLink encode/decode per navigation sample
and per command, sample-in to command-out latency over UDP loopback against a real SITL process, the
lockstep real-time factor, real-time period jitter, the cost of logging (the same flight with and without
a log), and the cost of a ground station (the same real-time flight with and without one attached at the
default telemetry rates).
"""

from __future__ import annotations

import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from fcstack.app.bench_load import bench_lockstep_with_hog, bench_memory
from fcstack.app.fly import DEFAULT_ORIGIN_TEXT, fly, make_autopilot, open_gcs_links, origin_from_text
from fcstack.campaign.bench import bench_campaign
from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.core.stats import percentile
from fcstack.core.types import NavSample, Reference
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.logs import TIME_BASE_LOCKSTEP, FlightLogWriter
from fcstack.runtime.loop import LoopStats
from fcstack.runtime.record import Recorder
from fcstack.sim.run import run_scenario, wire_sample
from fcstack.trajectory import make_reference
from fcstack.transport import open_link
from fcstack.vehicle.groundlink import AUTOPILOT_CAPABILITIES, GroundLink
from fcstack.vehicle.setpoint import SetpointGenerator
from sitl.world import World


def _stats_us(samples_ns: list[int]) -> dict:
    us = [x / 1000.0 for x in samples_ns]
    return {"median_us": round(percentile(us, 50), 2), "p99_us": round(percentile(us, 99), 2), "n": len(us)}


def bench_controller(n: int) -> dict:
    vehicle, gains, sc = load_vehicle(), load_gains(), load_scenario("case-b")
    world = World(vehicle, sc)
    ref = make_reference(sc.trajectory)
    ctrl = TlcController(vehicle, gains, sc.control_hz)
    times = []
    clock = time.perf_counter_ns
    for _ in range(n):
        t = world.t_s
        nav, r = wire_sample(world.sample()), ref(t)
        t0 = clock()
        cmd = ctrl.step(nav, r, t)
        times.append(clock() - t0)
        world.advance(cmd)
    tel = []
    for _ in range(min(n, 2000)):
        t0 = clock()
        ctrl.telemetry()
        tel.append(clock() - t0)
    return {"controller_step": _stats_us(times), "controller_telemetry": _stats_us(tel)}


def bench_setpoint(n: int) -> dict:
    """The setpoint generator at the control rate: a step while a profile runs, a step at rest, and a
    retarget (a new profile from the state under way: ``go_to`` plus the step that follows)."""
    limits, dt = load_vehicle().motion, 1.0 / load_scenario("case-b").control_hz
    gen = SetpointGenerator(limits, dt, Reference())
    clock = time.perf_counter_ns
    moving, resting, retarget = [], [], []
    gen.go_to((1e4, 5e3, -100.0), 2.0)  # far enough to run the whole measurement
    for _ in range(n):
        t0 = clock()
        gen.step()
        moving.append(clock() - t0)
    gen.reset(Reference())
    while not gen.at_target:
        gen.step()
    for _ in range(n):
        t0 = clock()
        gen.step()
        resting.append(clock() - t0)
    targets = [(10.0, 0.0, -5.0), (0.0, 10.0, -2.0), (-5.0, -5.0, -8.0)]
    for k in range(min(n, 2000)):
        for _ in range(25):  # a tenth of a second under way between retargets
            gen.step()
        t0 = clock()
        gen.go_to(targets[k % 3], (k % 7) - 3.0)
        gen.step()
        retarget.append(clock() - t0)
    return {"step_moving": _stats_us(moving), "step_at_rest": _stats_us(resting), "retarget": _stats_us(retarget)}


def bench_codec(n: int) -> dict:
    board, comp = MavlinkCodec(*BOARD, peer=COMPANION), MavlinkCodec(*COMPANION, peer=BOARD)
    q, w, p, v = (0.99, 0.01, -0.02, 0.1), (0.1, -0.2, 0.3), (1.0, 2.0, -3.0), (0.5, -0.5, 0.1)
    cmd = (492.1, 493.2, 491.7, 490.9)
    clock = time.perf_counter_ns
    enc_nav, dec_nav, enc_cmd, dec_cmd = [], [], [], []
    for k in range(n):
        t0 = clock()
        data = board.attitude_quaternion(k, q, w) + board.local_position_ned(k, p, v)
        t1 = clock()
        comp.feed(data)
        t2 = clock()
        c = comp.actuator_output_status(k, cmd)
        t3 = clock()
        board.feed(c)
        t4 = clock()
        enc_nav.append(t1 - t0)
        dec_nav.append(t2 - t1)
        enc_cmd.append(t3 - t2)
        dec_cmd.append(t4 - t3)
    return {"encode_nav_sample": _stats_us(enc_nav), "decode_nav_sample": _stats_us(dec_nav),
            "encode_command": _stats_us(enc_cmd), "decode_command": _stats_us(dec_cmd)}


def bench_codec_vs_pymavlink(n: int) -> dict:
    """Our codec against plain pymavlink on the same messages, in the same run (ratios hold across machines)."""
    act = [110.5, 220.25, 330.0, 999.9]
    codec, mav = MavlinkCodec(*COMPANION), mavlink.MAVLink(None, *COMPANION)
    tx = MavlinkCodec(*BOARD)
    frame = tx.attitude_quaternion(4, (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3)) + tx.local_position_ned(
        4, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3))
    rx, pm = MavlinkCodec(*COMPANION), mavlink.MAVLink(None, *COMPANION)

    def best_us(fn) -> float:
        return min(timeit.repeat(fn, number=n, repeat=5)) / n * 1e6

    ours_enc = best_us(lambda: codec.actuator_output_status(4000, act))
    pm_enc = best_us(lambda: mavlink.MAVLink_actuator_output_status_message(4_000_000, 15, act + [0.0] * 28).pack(mav))
    ours_dec, pm_dec = best_us(lambda: rx.feed(frame)), best_us(lambda: pm.parse_buffer(frame))
    return {"encode_command_us": {"fcstack": round(ours_enc, 2), "pymavlink": round(pm_enc, 2),
                                  "speedup": round(pm_enc / ours_enc, 2)},
            "decode_nav_sample_us": {"fcstack": round(ours_dec, 2), "pymavlink": round(pm_dec, 2),
                                     "speedup": round(pm_dec / ours_dec, 2)}}


def bench_log_write(n: int) -> dict:
    """What a log record costs the control loop's thread (the writer thread does the encoding)."""
    nav = NavSample(4, (1.0, -2.0, -10.0), (0.1, 0.2, -0.3), (1.0, 0.0, 0.0, 0.0), (0.01, -0.02, 0.03))
    with tempfile.TemporaryDirectory() as tmp:
        w = FlightLogWriter(Path(tmp) / "cost.mcap", time_base=TIME_BASE_LOCKSTEP, poll_s=60.0)
        out = {
            "write_nav": min(timeit.repeat(lambda: w.write("/nav", 4_000_000, nav), number=n, repeat=3)) / n * 1e6,
            "write_raw": min(timeit.repeat(lambda: w.write_raw("rx", 4_000_000, bytes(84)), number=n, repeat=3))
            / n * 1e6,
        }
        w.close()
    return {k: round(v, 3) for k, v in out.items()}


def bench_log_step(n: int) -> dict:
    """What logging one control step costs, in CPU time of one thread: the loop's taps (on the critical
    path) and the writer's work (encoding, Foxglove channels, MCAP; done in the loop's idle time).
    The taps are a flight's: the sample's datagram and the command's (counted, not kept, as ``fly`` logs
    them), the step, and every fifth step the board's four rotor speeds and their datagram.
    Figures that hold on a loaded machine, unlike the flight ratios of ``bench_loop``."""
    vehicle, gains, sc = load_vehicle(), load_gains(), load_scenario("case-b")
    world, ref = World(vehicle, sc), make_reference(sc.trajectory)
    ctrl = TlcController(vehicle, gains, sc.control_hz)
    board, companion = MavlinkCodec(*BOARD), MavlinkCodec(*COMPANION)
    steps = []
    for i in range(n):
        t = world.t_s
        nav, r = wire_sample(world.sample()), ref(t)
        cmd = ctrl.step(nav, r, t)
        rx = (board.attitude_quaternion(nav.time_boot_ms, nav.q_body_to_ned, nav.omega_body_rad_s)
              + board.local_position_ned(nav.time_boot_ms, nav.pos_ned_m, nav.vel_ned_m_s))
        rpm = b"".join(board.raw_rpm(k, 4700.0 + k) for k in range(4)) if i % 5 == 0 else None
        steps.append((nav, r, t, cmd, rx, companion.actuator_output_status(nav.time_boot_ms, cmd), rpm))
        world.advance(cmd)
    with tempfile.TemporaryDirectory() as tmp:
        w = FlightLogWriter(Path(tmp) / "step.mcap", time_base=TIME_BASE_LOCKSTEP, poll_s=60.0, raw_stream=False)
        w._idle_at = time.monotonic() + 3600.0  # keep the writer thread out: all the work via idle_work
        rec = Recorder(w, True, ctrl)
        taps = work = 0.0
        clock = time.thread_time
        for nav, r, t, cmd, rx, tx, rpm in steps:  # as in a flight: a step's records, then the idle time drains them
            t0 = clock()
            rec.raw("rx", 0.0, rx)
            rec.raw("tx", 0.0, tx)
            rec.step(0.0, nav, r, t, cmd)
            if rpm is not None:
                rec.raw("rx", 0.0, rpm)
                for k in range(4):
                    rec.rpm(0.0, k, 4700.0 + k)
            t1 = clock()
            while w.idle_work():
                pass
            taps += t1 - t0
            work += clock() - t1
        w.close()
    return {"loop_taps_us_per_sample": round(taps / n * 1e6, 2), "writer_work_us_per_sample": round(work / n * 1e6, 2),
            "samples": n}


# A ground station in a process of its own (a thread here would take the GIL from the loop it measures):
# it hears every datagram from its port and answers with a GCS heartbeat each second, as QGroundControl does.
_GCS_SCRIPT = r"""
import socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
print(s.getsockname()[1], flush=True)
hb, end = bytes.fromhex(sys.argv[1]), time.monotonic() + float(sys.argv[2])
s.settimeout(0.2)
n, peer, next_hb = 0, None, 0.0
while time.monotonic() < end:
    try:
        _, peer = s.recvfrom(65536)
        n += 1
    except socket.timeout:
        pass
    if peer is not None and time.monotonic() >= next_hb:
        s.sendto(hb, peer)
        next_hb = time.monotonic() + 1.0
print(n, flush=True)
"""


def _gcs_process(duration_s: float) -> tuple[subprocess.Popen, int]:
    heartbeat = MavlinkCodec(255, 190).heartbeat(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID)
    proc = subprocess.Popen([sys.executable, "-c", _GCS_SCRIPT, heartbeat.hex(), str(duration_s)],
                            stdout=subprocess.PIPE, text=True)
    return proc, int(proc.stdout.readline())


def _flight(lockstep: bool, scenario: str, duration_s: float, log: Path | None, with_gcs: bool = False) -> dict:
    """A real SITL process and the companion loop in this process, over UDP loopback; ``with_gcs``: a ground
    station process attached on a udpout link at the default telemetry rates."""
    ready = Path(tempfile.mkdtemp()) / "ready"
    cmd = [sys.executable, "-m", "fcstack", "sitl", "--listen", "udpin:127.0.0.1:0", "--scenario", scenario,
           "--duration", str(duration_s), "--no-log", "--json", "--ready-file", str(ready), "--quiet"]
    if lockstep:
        cmd.append("--lockstep")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        t0 = time.monotonic()
        while not (ready.exists() and ready.read_text().strip()):
            if proc.poll() is not None or time.monotonic() - t0 > 20:
                raise RuntimeError("the SITL did not start")
            time.sleep(0.01)
        vehicle, gains = load_vehicle(), load_gains()
        sc = load_scenario(scenario)
        ctrl = TlcController(vehicle, gains, sc.control_hz)
        connect = "udpout:" + ready.read_text().strip()
        gcs = gcs_proc = None
        if with_gcs:
            gcs_proc, gcs_port = _gcs_process(duration_s + 30.0)
            gcs = open_gcs_links((f"udpout:127.0.0.1:{gcs_port}",), None)
        link = open_link(connect)
        t_start = time.monotonic()
        reference = make_reference(sc.trajectory)
        # As `fcstack fly` flies: the autopilot in its scripted mode, with or without a ground station.
        autopilot = make_autopilot(vehicle, gains, sc.control_hz, origin_from_text(DEFAULT_ORIGIN_TEXT), reference,
                                   duration_s)
        stats = LoopStats()
        cpu0, fly0 = time.process_time(), time.monotonic()
        out = fly(link, ctrl, reference, duration_s, vehicle, None,
                  {"vehicle.toml": vehicle.source_text, "gains.toml": gains.source_text},
                  {"control_hz": sc.control_hz, "mode": "position", "structure": ctrl.structure,
                   "attitude_law": "quaternion", "trajectory": sc.trajectory.kind},
                  connect=connect, lockstep=None, wait_s=20.0, log=str(log) if log else None, no_log=log is None,
                  gcs=gcs, autopilot=autopilot, stats=stats)
        out["latency_samples_s"] = stats.latency_s.values  # pooled over a run's flights (bench_loop), not reported
        if gcs_proc is not None:
            gcs_proc.kill()
            gcs_proc.communicate(timeout=10)
        # Wall time of the flight itself: from the arm until the log is whole (what the writer left for its
        # close counts: a flight is over when its log is), not the start-up before the arm.
        ev = {e["kind"]: e["t_wall_s"] for e in out["events"]}
        out["wall_s"] = (time.monotonic() - fly0 - ev["arm"]) if "arm" in ev else time.monotonic() - t_start
        out["companion_cpu_s"] = time.process_time() - cpu0  # the loop and the log writer's thread
        children0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        proc.communicate(timeout=30)
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        out["sitl_cpu_s"] = (children.ru_utime + children.ru_stime) - (children0.ru_utime + children0.ru_stime)
    finally:
        if proc.poll() is None:
            proc.kill()
    return out


def _median(xs: list[float]) -> float:
    s = sorted(xs)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def _spread(xs: list[float], digits: int = 3) -> dict:
    return {"median": round(_median(xs), digits), "min": round(min(xs), digits), "max": round(max(xs), digits),
            "runs": [round(x, digits) for x in xs]}


def _pooled_p99_us(flights: list[dict]) -> float:
    """The p99 of every answer of ``flights`` together, in µs. A 10 s flight's own p99 is its 25th-worst
    answer, which a few stalls of the host move by a third between flights alike; over a run's flights of
    each kind, flown alternately, it is the 125th worst of 12 500 and holds from run to run."""
    return percentile([x for f in flights for x in f["latency_samples_s"]], 99) * 1e6


def _pair(logged_first: bool, lockstep: bool, scenario: str, duration_s: float, path: Path) -> tuple[dict, dict]:
    """A flight without a log and one logged to ``path``, flown in the order given: (without, with)."""
    flown = {log: _flight(lockstep, scenario, duration_s, log) for log in ((path, None) if logged_first else (None, path))}
    return flown[None], flown[path]


def bench_loop(duration_s: float, rt_duration_s: float, pairs: int = 3, lockstep_pairs: int | None = None) -> dict:
    """Flights with and without a log, alternated in ``pairs`` (lockstep, then real time; and real time with
    a ground station attached; every other pair with its logged flight first) so that load changes hit
    them alike; medians, and the spread over the pairs. A lockstep flight's wall time runs from the arm
    until its log is closed: what the writer had left then counts. The real-time p99s, with and without,
    are each over all answers of that kind of flight (``_pooled_p99_us``); each pair's ratio gives the scatter.
    ``lockstep_pairs`` (default ``pairs``): more lockstep pairs, which are short and scatter most.

    On a machine whose cores are all busy the lockstep factor follows the CPU time a simulated second
    takes (both processes), not the logging's place in the loop: ``cpu_ratio`` (without / with, per
    pair) is that figure, and holds under load where the wall-clock ratio scatters."""
    res = {}
    plain, logged, sizes, rt_plain, rt_logged, rt_gcs = [], [], [], [], [], []
    load = [round(os.getloadavg()[0], 2)]
    lockstep_pairs = pairs if lockstep_pairs is None else lockstep_pairs
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(max(pairs, lockstep_pairs)):
            # Every other pair flies the logged flight first, so a machine speeding up or slowing down
            # through a run favours neither side.
            logged_first = k % 2 == 1
            if k < lockstep_pairs:
                path = Path(tmp) / f"bench-{k}.mcap"
                without, with_log = _pair(logged_first, True, "case-b", duration_s, path)
                plain.append(without)
                logged.append(with_log)
                sizes.append(path.stat().st_size / max(1e-9, with_log["sim_time_s"]) * 60.0)
            if k < pairs:
                without, with_log = _pair(logged_first, False, "hover", rt_duration_s, Path(tmp) / f"bench-rt-{k}.mcap")
                rt_plain.append(without)
                rt_logged.append(with_log)
                rt_gcs.append(_flight(False, "hover", rt_duration_s, None, with_gcs=True))
            load.append(round(os.getloadavg()[0], 2))
    factor = [f["sim_time_s"] / f["wall_s"] for f in plain]
    factor_log = [f["sim_time_s"] / f["wall_s"] for f in logged]
    ratios = [b / a for a, b in zip(factor, factor_log)]

    def cpu_per_sim_s(f: dict) -> float:
        return (f["companion_cpu_s"] + f["sitl_cpu_s"]) / max(f["sim_time_s"], 1e-9)

    cpu_ratios = [cpu_per_sim_s(a) / cpu_per_sim_s(b) for a, b in zip(plain, logged)]
    p99 = [f["latency_us"]["p99"] for f in rt_plain]
    p99_log = [f["latency_us"]["p99"] for f in rt_logged]
    p99_ratios = [b / a for a, b in zip(p99, p99_log)]
    pooled = {name: _pooled_p99_us(flights) for name, flights in
              (("without", rt_plain), ("with", rt_logged), ("gcs", rt_gcs))}
    res["lockstep"] = {
        "sim_s": plain[0]["sim_time_s"], "wall_s": round(_median([f["wall_s"] for f in plain]), 3),
        "real_time_factor": round(_median(factor), 2), "real_time_factors": [round(x, 2) for x in factor],
        "cpu_s_per_sim_s": round(_median([cpu_per_sim_s(f) for f in plain]), 4),
        "latency_us": plain[len(plain) // 2]["latency_us"], "ok": all(f["ok"] for f in plain),
    }
    res["lockstep_logged"] = {
        "real_time_factor": round(_median(factor_log), 2), "real_time_factors": [round(x, 2) for x in factor_log],
        "cpu_s_per_sim_s": round(_median([cpu_per_sim_s(f) for f in logged]), 4),
        "latency_us": logged[len(logged) // 2]["latency_us"], "ok": all(f["ok"] for f in logged),
        "log_bytes_per_flight_minute": round(_median(sizes)),
    }
    p50, p50_log = res["lockstep"]["latency_us"]["p50"], res["lockstep_logged"]["latency_us"]["p50"]

    def cycle(flights: list[dict]) -> dict:
        """A lockstep period as the companion sees it: its answer (sample in -> command out), then the wait
        for the next sample (the SITL's turn, the two hops, and whatever the loop was doing when it came)."""
        timed = [f for f in flights if "interval_us" in f]  # (a flight that failed at once has no period)
        if not timed:
            return {}
        answer = [f["latency_us"]["mean"] for f in timed]
        wait = [f["interval_us"]["mean"] - f["latency_us"]["mean"] for f in timed]
        return {"answer": round(_median(answer), 1), "wait": round(_median(wait), 1)}

    res["logging_overhead"] = {
        "latency_p50_added_us": round(p50_log - p50, 1),
        "fraction_of_250hz_period_p50": round((p50_log - p50) / 4000.0, 4),
        "real_time_factor_ratio": round(_median(ratios), 3),  # lockstep, with / without logging
        "real_time_factor_ratios": _spread(ratios),
        "lockstep_cycle_us": {"without": cycle(plain), "with": cycle(logged)},
        "cpu_ratio": _spread(cpu_ratios),  # lockstep CPU time per simulated second, without / with
        "real_time_latency_p99_us": {"without": round(pooled["without"], 1), "with": round(pooled["with"], 1)},
        "real_time_latency_p99_ratio": round(pooled["with"] / pooled["without"], 3),
        "real_time_latency_p99_ratios": _spread(p99_ratios),  # each pair's own flights, for the scatter
        "pairs": pairs, "lockstep_pairs": lockstep_pairs, "load_average_1min": load,
    }
    gcs_link = next(iter(rt_gcs[0]["gcs"].values()))
    p99_gcs = [f["latency_us"]["p99"] for f in rt_gcs]
    res["ground_station_overhead"] = {
        "real_time_latency_p99_us": {"without": round(pooled["without"], 1), "with": round(pooled["gcs"], 1),
                                     "pairs": [[round(a, 1), round(b, 1)] for a, b in zip(p99, p99_gcs)]},
        "real_time_latency_p99_ratio": round(pooled["gcs"] / pooled["without"], 3),
        "real_time_latency_p50_us": {"without": round(_median([f["latency_us"]["p50"] for f in rt_plain]), 1),
                                     "with": round(_median([f["latency_us"]["p50"] for f in rt_gcs]), 1)},
        "telemetry_messages_per_s": round(gcs_link["frames_sent"] / max(1e-9, rt_gcs[0]["sim_time_s"]), 1),
        "gcs_heartbeats_heard": gcs_link["gcs_heartbeats"], "ok": all(f["ok"] for f in rt_gcs),
    }
    mid = len(rt_plain) // 2
    res["real_time"] = {"sim_s": rt_plain[mid]["sim_time_s"], "latency_us": rt_plain[mid]["latency_us"],
                        "period_jitter_us": rt_plain[mid].get("period_jitter_us"), "ok": all(f["ok"] for f in rt_plain),
                        "failures": [f["reason"] for f in rt_plain if not f["ok"]]}
    res["real_time_logged"] = {"sim_s": rt_logged[mid]["sim_time_s"], "latency_us": rt_logged[mid]["latency_us"],
                               "period_jitter_us": rt_logged[mid].get("period_jitter_us"),
                               "ok": all(f["ok"] for f in rt_logged),
                               "failures": [f["reason"] for f in rt_logged if not f["ok"]]}
    return res


def bench_gcs_work(seconds: float) -> dict:
    """What serving one ground station at the default rates costs the loop's thread, in CPU time: each
    piece is one telemetry message built and encoded, the longest an arriving sample can wait for it.
    A figure that holds on a loaded machine, unlike the flight ratios of ``bench_loop``."""
    vehicle, gains = load_vehicle(), load_gains()
    ap = make_autopilot(vehicle, gains, 250, origin_from_text(DEFAULT_ORIGIN_TEXT), make_reference(
        load_scenario("hover").trajectory), 100.0)
    ap.board_ok = True
    ap.observe(NavSample(4, (1.0, -2.0, -10.0), (0.1, 0.2, -0.3), (1.0, 0.0, 0.0, 0.0), (0.01, -0.02, 0.03)), 0.0)
    ap.start_scripted(0.0)
    ground = GroundLink(ap, ap.status, 0.0, capabilities=AUTOPILOT_CAPABILITIES)
    codec = MavlinkCodec(1, 1)
    clock = time.thread_time_ns
    pieces, total, n = [], 0, 0
    steps = int(seconds * 250)
    for k in range(steps):  # the idle time of each 250 Hz period
        t0 = clock()
        msgs = ground.due(k / 250.0)
        built = clock()
        total += built - t0
        for m in msgs:
            t1 = clock()
            codec.encode(m)
            t2 = clock()
            pieces.append(t2 - t1)
            total += t2 - t1
        n += len(msgs)
    return {"messages_per_s": round(n / seconds, 1), "cpu_us_per_s": round(total / seconds / 1000.0, 1),
            "share_of_one_core": round(total / seconds / 1e9, 5), "encode_piece": _stats_us(pieces)}


def bench_in_process(duration_s: float) -> dict:
    vehicle, gains, sc = load_vehicle(), load_gains(), load_scenario("case-b")
    t0 = time.perf_counter()
    run_scenario(vehicle, gains, sc, duration_s=duration_s)
    wall = time.perf_counter() - t0
    return {"sim_s": duration_s, "wall_s": round(wall, 3), "real_time_factor": round(duration_s / wall, 2)}


def machine() -> dict:
    return {"python": sys.version.split()[0], "implementation": platform.python_implementation(),
            "platform": platform.platform(), "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count()}


def _campaign_targets(c: dict) -> dict:
    return {"campaign_vehicle_s_per_s_per_core>=1000": max(c["vehicle_s_per_s_per_core"].values()) >= 1000,
            "campaign_2_workers>=1.7x": c["scaling"]["speedup_2_vs_1_workers"] >= 1.7}


def run_bench(quick: bool = False, soak_s: float = 0.0, only: str | None = None) -> dict:
    """Every figure, measured in this one run. ``soak_s``: also fly a lockstep hover this long (simulated)
    and report both processes' memory after the first minute and at the end. ``only="campaign"``: that
    section alone."""
    out = {"machine": machine()}
    if only == "campaign":
        out["campaign"] = bench_campaign(quick)
        out["targets"] = _campaign_targets(out["campaign"])
        return out
    out.update(bench_controller(2000 if quick else 10000))
    out["setpoint"] = bench_setpoint(2000 if quick else 10000)
    out["setpoint"]["step_moving_to_controller_step_median"] = round(
        out["setpoint"]["step_moving"]["median_us"] / out["controller_step"]["median_us"], 3)
    out.update(bench_codec(2000 if quick else 20000))
    out["codec_vs_pymavlink"] = bench_codec_vs_pymavlink(500 if quick else 2000)
    out["log_write_call_us"] = bench_log_write(1000 if quick else 4000)
    out["log_cost_per_sample"] = bench_log_step(1000 if quick else 5000)
    out["gcs_cost"] = bench_gcs_work(10.0 if quick else 60.0)
    out["in_process_case_b"] = bench_in_process(5.0 if quick else 20.0)
    out.update(bench_loop(5.0 if quick else 20.0, 3.0 if quick else 10.0, 1 if quick else 5, 1 if quick else 11))
    out["lockstep_busy_machine"] = bench_lockstep_with_hog(5.0 if quick else 20.0)
    if soak_s > 0:
        out["memory_soak"] = bench_memory(soak_s)
    out["campaign"] = bench_campaign(quick)
    out["targets"] = {
        "controller_step_median_us<=100": out["controller_step"]["median_us"] <= 100,
        "setpoint_step_median<=25%_of_controller_step": out["setpoint"]["step_moving_to_controller_step_median"] <= 0.25,
        "udp_latency_p99_us<=1000": out["lockstep"]["latency_us"]["p99"] <= 1000,
        "lockstep_real_time_factor>=20": out["lockstep"]["real_time_factor"] >= 20,
        "real_time_jitter_p99_us<=500": (out["real_time"]["period_jitter_us"] or {}).get("p99", 1e9) <= 500,
        "logging_overhead<=10%_of_period": out["logging_overhead"]["fraction_of_250hz_period_p50"] <= 0.10,
        "lockstep_factor_with_log>=95%": out["logging_overhead"]["real_time_factor_ratio"] >= 0.95,
        "real_time_latency_p99_with_log<=105%": out["logging_overhead"]["real_time_latency_p99_ratio"] <= 1.05,
        "real_time_latency_p99_with_gcs<=110%": out["ground_station_overhead"]["real_time_latency_p99_ratio"] <= 1.10,
        "log_bytes_per_flight_minute<=4MB": out["lockstep_logged"]["log_bytes_per_flight_minute"] <= 4_000_000,
        "lockstep_with_hog>=10": out["lockstep_busy_machine"]["real_time_factor_with_hog"] >= 10,
        "lockstep_idle>=30": out["lockstep_busy_machine"]["real_time_factor_idle"] >= 30,
    }
    rt = out["lockstep_busy_machine"].get("realtime_priority")
    if rt is not None:
        out["targets"]["lockstep_with_hog_at_realtime_priority>=10"] = rt["real_time_factor_with_hog"] >= 10
    out["targets"].update(_campaign_targets(out["campaign"]))
    return out
