"""Benchmarks of the stack on a busy computer and over a long flight: the lockstep factor with a CPU hog
beside it, and the memory of both processes over a long lockstep hover."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from fcstack.app.fly import fly
from fcstack.app.realtime import realtime_allowed, realtime_scheduling
from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.trajectory import make_reference
from fcstack.transport import open_link

_PAGE = os.sysconf("SC_PAGE_SIZE")
_BENCH_PRIORITY = 20


def _rss_mb(pid: int | str = "self") -> float:
    with open(f"/proc/{pid}/statm") as f:
        return int(f.read().split()[1]) * _PAGE / 1e6


def _lockstep_flight(scenario: str, duration_s: float, on_progress=None, realtime: bool = False) -> dict:
    """A SITL process in lockstep and the companion in this process; ``on_progress(sitl_pid)`` is called
    from a thread every 0.5 s while it flies. ``realtime``: both at SCHED_FIFO for the flight."""
    ready = Path(tempfile.mkdtemp()) / "ready"
    proc = subprocess.Popen([sys.executable, "-m", "fcstack", "sitl", "--lockstep", "--listen", "udpin:127.0.0.1:0",
                             "--scenario", scenario, "--duration", str(duration_s), "--no-log", "--json",
                             "--ready-file", str(ready), *(["--realtime-priority", str(_BENCH_PRIORITY)] if realtime else [])],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    stop = threading.Event()
    try:
        t0 = time.monotonic()
        while not (ready.exists() and ready.read_text().strip()):
            if proc.poll() is not None or time.monotonic() - t0 > 60:
                raise RuntimeError("the SITL did not start")
            time.sleep(0.01)
        vehicle, gains, sc = load_vehicle(), load_gains(), load_scenario(scenario)
        connect = "udpout:" + ready.read_text().strip()
        if on_progress is not None:
            def watch():
                while not stop.wait(0.5):
                    on_progress(proc.pid)
            threading.Thread(target=watch, daemon=True).start()
        with realtime_scheduling(_BENCH_PRIORITY) if realtime else contextlib.nullcontext():
            out = fly(open_link(connect), TlcController(vehicle, gains, sc.control_hz), make_reference(sc.trajectory),
                      duration_s, vehicle, None, {}, {}, connect=connect, lockstep=None, wait_s=30.0, log=None,
                      no_log=True)
        ev = {e["kind"]: e["t_wall_s"] for e in out["events"]}
        out["wall_s"] = out["events"][-1]["t_wall_s"] - ev.get("arm", 0.0)
        proc.communicate(timeout=60)
    finally:
        stop.set()
        if proc.poll() is None:
            proc.kill()
    return out


def bench_lockstep_with_hog(duration_s: float) -> dict:
    """The lockstep real-time factor on this machine as it is, and with one busy process taking a core
    (started here), in one run; alternated so drift in the machine's load hits both. Where the machine
    allows SCHED_FIFO, both again with the SITL and the companion at real-time priority (as deployed)."""
    kinds = ["idle", "hog"] + (["idle_realtime", "hog_realtime"] if realtime_allowed() else [])
    factors: dict[str, list[float]] = {k: [] for k in kinds}
    for _ in range(2):
        for kind in kinds:
            hog = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if kind.startswith("hog") else None
            try:
                out = _lockstep_flight("case-b", duration_s, realtime=kind.endswith("realtime"))
            finally:
                if hog is not None:
                    hog.kill()
                    hog.wait()
            factors[kind].append(round(out["sim_time_s"] / max(out["wall_s"], 1e-9), 2))
    best = {k: max(v) for k, v in factors.items()}
    out = {"real_time_factor_idle": best["idle"], "real_time_factor_with_hog": best["hog"],
           "runs": factors, "hog_over_idle": round(best["hog"] / best["idle"], 3) if best["idle"] else None}
    if "idle_realtime" in best:
        out["realtime_priority"] = {"real_time_factor_idle": best["idle_realtime"],
                                    "real_time_factor_with_hog": best["hog_realtime"], "priority": _BENCH_PRIORITY}
    return out


def bench_memory(duration_s: float) -> dict:
    """Resident memory of the companion (this process) and the SITL over a lockstep hover of
    ``duration_s`` simulated seconds: after the first simulated minute (or a tenth of the flight) and at
    the end. At real-time priority where the machine allows it: memory does not depend on it, the wall time does."""
    samples: list[tuple[float, float, float]] = []  # (wall s, companion MB, SITL MB)
    t0 = time.monotonic()

    def sample(pid: int) -> None:
        with contextlib.suppress(OSError):  # the SITL has just exited
            sitl_mb = _rss_mb(pid)
            if sitl_mb > 0.0:  # 0 once it has exited, before it is reaped
                samples.append((time.monotonic() - t0, _rss_mb(), sitl_mb))

    realtime = realtime_allowed()
    out = _lockstep_flight("hover", duration_s, sample, realtime=realtime)
    if len(samples) < 4:
        return {"sim_s": out["sim_time_s"], "error": "too short to sample"}
    wall = out["wall_s"]
    warm_s = min(60.0, duration_s / 10.0) * wall / max(out["sim_time_s"], 1e-9)
    after = next((s for s in samples if s[0] >= warm_s), samples[0])
    end = samples[-1]
    return {"sim_s": out["sim_time_s"], "wall_s": round(wall, 1), "realtime_priority": realtime,
            "companion_mb": {"after_warm_up": round(after[1], 1), "end": round(end[1], 1),
                             "growth": round(end[1] - after[1], 2)},
            "sitl_mb": {"after_warm_up": round(after[2], 1), "end": round(end[2], 1),
                        "growth": round(end[2] - after[2], 2)}}
