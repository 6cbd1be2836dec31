"""``fcstack bench``: where the time goes, measured in one run so the figures compare as ratios.

Controller step, MAVLink encode/decode per navigation sample and per command, sample-in to
command-out latency over UDP loopback against a real SITL process, the lockstep real-time factor,
real-time period jitter, and the cost of logging (the same flight with and without a log).
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from fcstack.app.bench_load import bench_lockstep_with_hog, bench_memory
from fcstack.app.fly import fly
from fcstack.campaign.bench import bench_campaign
from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.core.stats import percentile
from fcstack.core.types import NavSample
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.logs import TIME_BASE_LOCKSTEP, FlightLogWriter
from fcstack.runtime.record import Recorder
from fcstack.sim.run import run_scenario, wire_sample
from fcstack.trajectory import make_reference
from fcstack.transport import open_link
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
    Figures that hold on a loaded machine, unlike the flight ratios of ``bench_loop``."""
    vehicle, gains, sc = load_vehicle(), load_gains(), load_scenario("case-b")
    world, ref = World(vehicle, sc), make_reference(sc.trajectory)
    ctrl = TlcController(vehicle, gains, sc.control_hz)
    steps = []
    for _ in range(n):
        t = world.t_s
        nav, r = wire_sample(world.sample()), ref(t)
        cmd = ctrl.step(nav, r, t)
        steps.append((nav, r, t, cmd))
        world.advance(cmd)
    rx, tx = bytes(range(99)), bytes(range(41))  # a sample's two frames, a command's frame
    with tempfile.TemporaryDirectory() as tmp:
        w = FlightLogWriter(Path(tmp) / "step.mcap", time_base=TIME_BASE_LOCKSTEP, poll_s=60.0)
        w._idle_at = time.monotonic() + 3600.0  # keep the writer thread out: all the work via idle_work
        rec = Recorder(w, True, ctrl)
        taps = work = 0.0
        clock = time.thread_time
        for i, (nav, r, t, cmd) in enumerate(steps):  # as in a flight: a step's records, then the idle time drains them
            t0 = clock()
            rec.raw("rx", 0.0, rx)
            rec.step(0.0, nav, r, t, cmd)
            rec.raw("tx", 0.0, tx)
            if i % 5 == 0:
                rec.rpm(0.0, i % 4, 4700.0)
            t1 = clock()
            while w.idle_work():
                pass
            taps += t1 - t0
            work += clock() - t1
        w.close()
    return {"loop_taps_us_per_sample": round(taps / n * 1e6, 2), "writer_work_us_per_sample": round(work / n * 1e6, 2),
            "samples": n}


def _flight(lockstep: bool, scenario: str, duration_s: float, log: Path | None) -> dict:
    """A real SITL process and the companion loop in this process, over UDP loopback."""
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
        link = open_link(connect)
        t_start = time.monotonic()
        out = fly(link, ctrl, make_reference(sc.trajectory), duration_s, vehicle, None,
                  {"vehicle.toml": vehicle.source_text, "gains.toml": gains.source_text},
                  {"control_hz": sc.control_hz, "mode": "position", "structure": ctrl.structure,
                   "attitude_law": "quaternion", "trajectory": sc.trajectory.kind},
                  connect=connect, lockstep=None, wait_s=20.0, log=str(log) if log else None, no_log=log is None)
        # Wall time of the flight itself: from the arm to the end, not the start-up before it.
        ev = {e["kind"]: e["t_wall_s"] for e in out["events"]}
        out["wall_s"] = (out["events"][-1]["t_wall_s"] - ev["arm"]) if "arm" in ev else time.monotonic() - t_start
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    return out


def _median(xs: list[float]) -> float:
    s = sorted(xs)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def bench_loop(duration_s: float, rt_duration_s: float, pairs: int = 3) -> dict:
    """Flights with and without a log, alternated in ``pairs`` so load changes hit both alike (medians)."""
    res = {}
    plain, logged, sizes = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(pairs):
            plain.append(_flight(True, "case-b", duration_s, None))
            path = Path(tmp) / f"bench-{k}.mcap"
            logged.append(_flight(True, "case-b", duration_s, path))
            sizes.append(path.stat().st_size / max(1e-9, logged[-1]["sim_time_s"]) * 60.0)
        rt_plain = _flight(False, "hover", rt_duration_s, None)
        rt_logged = _flight(False, "hover", rt_duration_s, Path(tmp) / "bench-rt.mcap")
    factor = [f["sim_time_s"] / f["wall_s"] for f in plain]
    factor_log = [f["sim_time_s"] / f["wall_s"] for f in logged]
    ratios = [b / a for a, b in zip(factor, factor_log)]
    res["lockstep"] = {
        "sim_s": plain[0]["sim_time_s"], "wall_s": round(_median([f["wall_s"] for f in plain]), 3),
        "real_time_factor": round(_median(factor), 2), "real_time_factors": [round(x, 2) for x in factor],
        "latency_us": plain[len(plain) // 2]["latency_us"], "ok": all(f["ok"] for f in plain),
    }
    res["lockstep_logged"] = {
        "real_time_factor": round(_median(factor_log), 2), "real_time_factors": [round(x, 2) for x in factor_log],
        "latency_us": logged[len(logged) // 2]["latency_us"], "ok": all(f["ok"] for f in logged),
        "log_bytes_per_flight_minute": round(_median(sizes)),
    }
    p50, p50_log = res["lockstep"]["latency_us"]["p50"], res["lockstep_logged"]["latency_us"]["p50"]
    rt_p99, rt_p99_log = rt_plain["latency_us"]["p99"], rt_logged["latency_us"]["p99"]
    res["logging_overhead"] = {
        "latency_p50_added_us": round(p50_log - p50, 1),
        "fraction_of_250hz_period_p50": round((p50_log - p50) / 4000.0, 4),
        "real_time_factor_ratio": round(_median(ratios), 3),  # lockstep, with / without logging
        "real_time_factor_ratios": [round(x, 3) for x in ratios],
        "real_time_latency_p99_us": {"without": round(rt_p99, 1), "with": round(rt_p99_log, 1)},
        "real_time_latency_p99_ratio": round(rt_p99_log / rt_p99, 3),
    }
    res["real_time"] = {"sim_s": rt_plain["sim_time_s"], "latency_us": rt_plain["latency_us"],
                        "period_jitter_us": rt_plain.get("period_jitter_us"), "ok": rt_plain["ok"]}
    res["real_time_logged"] = {"sim_s": rt_logged["sim_time_s"], "latency_us": rt_logged["latency_us"],
                               "period_jitter_us": rt_logged.get("period_jitter_us"), "ok": rt_logged["ok"]}
    return res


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
    out.update(bench_codec(2000 if quick else 20000))
    out["codec_vs_pymavlink"] = bench_codec_vs_pymavlink(500 if quick else 2000)
    out["log_write_call_us"] = bench_log_write(1000 if quick else 4000)
    out["log_cost_per_sample"] = bench_log_step(1000 if quick else 5000)
    out["in_process_case_b"] = bench_in_process(5.0 if quick else 20.0)
    out.update(bench_loop(5.0 if quick else 30.0, 3.0 if quick else 20.0, 1 if quick else 3))
    out["lockstep_busy_machine"] = bench_lockstep_with_hog(5.0 if quick else 20.0)
    if soak_s > 0:
        out["memory_soak"] = bench_memory(soak_s)
    out["campaign"] = bench_campaign(quick)
    out["targets"] = {
        "controller_step_median_us<=100": out["controller_step"]["median_us"] <= 100,
        "udp_latency_p99_us<=1000": out["lockstep"]["latency_us"]["p99"] <= 1000,
        "lockstep_real_time_factor>=20": out["lockstep"]["real_time_factor"] >= 20,
        "real_time_jitter_p99_us<=500": (out["real_time"]["period_jitter_us"] or {}).get("p99", 1e9) <= 500,
        "logging_overhead<=10%_of_period": out["logging_overhead"]["fraction_of_250hz_period_p50"] <= 0.10,
        "lockstep_factor_with_log>=95%": out["logging_overhead"]["real_time_factor_ratio"] >= 0.95,
        "real_time_latency_p99_with_log<=105%": out["logging_overhead"]["real_time_latency_p99_ratio"] <= 1.05,
        "log_bytes_per_flight_minute<=4MB": out["lockstep_logged"]["log_bytes_per_flight_minute"] <= 4_000_000,
        "lockstep_with_hog>=10": out["lockstep_busy_machine"]["real_time_factor_with_hog"] >= 10,
        "lockstep_idle>=30": out["lockstep_busy_machine"]["real_time_factor_idle"] >= 30,
    }
    out["targets"].update(_campaign_targets(out["campaign"]))
    return out
