"""The campaign section of ``fcstack bench``: vectorized engine throughput per batch size beside the
scalar path, and the speed-up of two Dask workers over one, in one run."""

from __future__ import annotations

import os
import time
from dataclasses import replace

from dask.distributed import Client, LocalCluster, wait

from fcstack.campaign.engine import fly_draws
from fcstack.campaign.runner import run_batch
from fcstack.campaign.spec import load_campaign
from fcstack.sim.run import run_scenario
from sitl.batch import NormalStream
from sitl.world import World


def _engine(spec, b: int, first: int = 0) -> dict:
    t0, c0 = time.perf_counter(), time.process_time()
    fly_draws(spec, range(first, first + b))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sim = b * spec.duration_s
    return {"vehicle_s_per_s": round(sim / wall, 1), "vehicle_s_per_cpu_s": round(sim / cpu, 1),
            "wall_s": round(wall, 3)}


def _scalar(spec) -> dict:
    """``fcstack.sim.run.run_scenario`` on draw 0 (its dispersed plant and noise), no metrics, no log."""
    d = spec.draw(0)
    t0, c0 = time.perf_counter(), time.process_time()
    run_scenario(spec.vehicle, spec.gains, d.scenario, structure=spec.structure, duration_s=spec.duration_s,
                 world=World(d.vehicle, d.scenario, nav_rng=NormalStream(d.noise_seed)))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"vehicle_s_per_s": round(spec.duration_s / wall, 1),
            "vehicle_s_per_cpu_s": round(spec.duration_s / cpu, 1), "wall_s": round(wall, 3)}


def _timed_batch(spec, first: int, count: int) -> float:
    """A campaign task that reports the CPU seconds its worker spent on it."""
    c0 = time.process_time()
    run_batch(spec, first, count)
    return time.process_time() - c0


def _cluster_wall(spec, workers: int, tasks: int, batch: int) -> tuple[float, float]:
    """(wall seconds, worker CPU seconds) for ``tasks`` batches on a fresh local cluster."""
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=40) as cluster, Client(cluster) as client:
        # warm every worker (imports, first allocations) before the clock starts
        wait([client.submit(_timed_batch, replace(spec, duration_s=0.1), i, 1, pure=False, workers=[w])
              for i, w in enumerate(client.scheduler_info()["workers"])])
        t0 = time.perf_counter()
        futs = [client.submit(_timed_batch, spec, i * batch, batch, pure=False) for i in range(tasks)]
        wait(futs)
        wall = time.perf_counter() - t0
        return wall, sum(f.result() for f in futs)


def bench_campaign(quick: bool) -> dict:
    """At 250 Hz control / 1 kHz physics (the robustness campaign's draws)."""
    spec = replace(load_campaign("robustness"), draws=1 << 16)
    sim_s = 1.0 if quick else 4.0
    sizes = (1, 64, 512) if quick else (1, 64, 512, 2048)
    eng = replace(spec, duration_s=sim_s)
    out: dict = {"sim_s_per_vehicle": sim_s, "control_hz": spec.scenario.control_hz,
                 "physics_hz": spec.scenario.physics_hz, "load_average_1min": round(os.getloadavg()[0], 2)}
    per = {str(b): _engine(eng, b) for b in sizes}
    scalar = _scalar(replace(spec, duration_s=2.0 if quick else 8.0))
    out["vehicle_s_per_s_per_core"] = {b: r["vehicle_s_per_s"] for b, r in per.items()}
    out["vehicle_s_per_cpu_s"] = {b: r["vehicle_s_per_cpu_s"] for b, r in per.items()}
    out["scalar_vehicle_s_per_s"] = scalar["vehicle_s_per_s"]
    out["scalar_vehicle_s_per_cpu_s"] = scalar["vehicle_s_per_cpu_s"]
    best = max(out["vehicle_s_per_s_per_core"].items(), key=lambda kv: kv[1])
    out["best_batch_size"] = int(best[0])
    out["speedup_vs_scalar_at_best"] = round(best[1] / scalar["vehicle_s_per_s"], 1)
    tasks, batch = 4, 128 if quick else 256
    sc = replace(spec, duration_s=1.0 if quick else 2.0)
    (w1, c1), (w2, c2) = _cluster_wall(sc, 1, tasks, batch), _cluster_wall(sc, 2, tasks, batch)
    out["scaling"] = {"tasks": tasks, "batch_size": batch, "sim_s_per_vehicle": sc.duration_s,
                      "wall_s_1_worker": round(w1, 3), "wall_s_2_workers": round(w2, 3),
                      "speedup_2_vs_1_workers": round(w1 / w2, 2),
                      # CPU the workers got per wall second: 1 and 2 on an idle machine
                      "cores_used_1_worker": round(c1 / w1, 2), "cores_used_2_workers": round(c2 / w2, 2),
                      "cpus": os.cpu_count(), "load_average_1min": round(os.getloadavg()[0], 2)}
    out["note"] = ("wall-clock figures on a machine that may be shared (see load_average_1min and "
                   "cores_used); vehicle_s_per_cpu_s counts this process's CPU time only")
    return out
