"""The campaign section of ``fcstack bench``: vectorized engine throughput per batch size beside the
scalar path, and the speed-up of two Dask workers over one, in one run.

The machine may be shared, so every figure is measured several times, interleaved (the engine's batch
sizes and the scalar path in turn; one-worker and two-worker passes in turn on the same cluster), and
the JSON keeps every repetition beside the best (throughput) or the median (ratios).
"""

from __future__ import annotations

import os
import statistics
import threading
import time
from dataclasses import replace

from dask.distributed import Client, wait

from fcstack.campaign.engine import fly_draws
from fcstack.campaign.runner import WORKER_ENV, local_cluster, run_batch
from fcstack.campaign.spec import load_campaign
from fcstack.sim.run import run_scenario
from sitl import batch_kernel
from sitl.batch import NormalStream
from sitl.world import World


def _clock():
    return time.perf_counter(), time.process_time()


def _since(start) -> tuple[float, float]:
    t0, c0 = start
    return time.perf_counter() - t0, time.process_time() - c0


def _engine(spec, b: int, compiled: bool | None = None) -> tuple[float, float]:
    """(wall, CPU) seconds to fly draws 0 .. b - 1 as one batch, their set-up included."""
    start = _clock()
    fly_draws(spec, range(b), compiled=compiled)
    return _since(start)


def _scalar(spec) -> tuple[float, float]:
    """``fcstack.sim.run.run_scenario`` on draw 0 (its dispersed plant and noise), no metrics, no log."""
    d = spec.draw(0)
    start = _clock()
    run_scenario(spec.vehicle, spec.gains, d.scenario, structure=spec.structure, duration_s=spec.duration_s,
                 world=World(d.vehicle, d.scenario, nav_rng=NormalStream(d.noise_seed)))
    return _since(start)


def _timed_batch(spec, first: int, count: int) -> float:
    """A campaign task that reports the CPU seconds its worker spent on it."""
    c0 = time.process_time()
    run_batch(spec, first, count)
    return time.process_time() - c0


def _worker_threads() -> dict:
    """What a worker runs with: its numeric libraries' thread settings and its Python threads."""
    return {"env": {k: os.environ.get(k) for k in WORKER_ENV}, "python_threads": threading.active_count()}


def _pass(client, spec, workers: list[str], tasks: int, batch: int) -> tuple[float, float]:
    """(wall seconds, worker CPU seconds) for ``tasks`` batches on ``workers`` only."""
    t0 = time.perf_counter()
    futs = [client.submit(_timed_batch, spec, i * batch, batch, pure=False, workers=workers,
                          allow_other_workers=False) for i in range(tasks)]
    wait(futs)
    wall = time.perf_counter() - t0
    return wall, sum(f.result() for f in futs)


def bench_scaling(spec, tasks: int, batch: int, rounds: int) -> dict:
    """Two workers against one on the same ``tasks`` batches of ``batch`` draws, on one two-worker local
    cluster: one-worker and two-worker passes alternate (1, 2, 2, 1, 1, 2, ...), so a change in what the
    other jobs on the machine leave free falls on both alike."""
    with local_cluster(2) as cluster, Client(cluster) as client:
        workers = sorted(client.scheduler_info()["workers"])
        # warm every worker (imports, first allocations) before the clock starts
        wait([client.submit(_timed_batch, replace(spec, duration_s=0.1), i, 4, pure=False, workers=[w])
              for i, w in enumerate(workers)])
        threads = client.run(_worker_threads)
        info = client.scheduler_info()["workers"]
        runs: dict[int, list[tuple[float, float]]] = {1: [], 2: []}
        for r in range(rounds):
            for n in ((1, 2) if r % 2 == 0 else (2, 1)):
                runs[n].append(_pass(client, spec, workers[:n], tasks, batch))
    ratios = [w1 / w2 for (w1, _), (w2, _) in zip(runs[1], runs[2])]
    wall1, wall2 = (sum(w for w, _ in runs[n]) for n in (1, 2))
    cpu1, cpu2 = (sum(c for _, c in runs[n]) for n in (1, 2))
    return {"tasks": tasks, "batch_size": batch, "sim_s_per_vehicle": spec.duration_s, "rounds": rounds,
            "wall_s_1_worker": [round(w, 3) for w, _ in runs[1]],
            "wall_s_2_workers": [round(w, 3) for w, _ in runs[2]],
            "speedup_per_round": [round(x, 2) for x in ratios],
            "speedup_2_vs_1_workers": round(statistics.median(ratios), 2),
            "speedup_min": round(min(ratios), 2), "speedup_max": round(max(ratios), 2),
            "speedup_total_wall": round(wall1 / wall2, 2),
            # CPU the workers got per wall second: 1 and 2 on an idle machine
            "cores_used_1_worker": round(cpu1 / wall1, 2), "cores_used_2_workers": round(cpu2 / wall2, 2),
            # CPU seconds a pass costs on one worker over those it costs on two: 1.0 when running side by
            # side adds no work, so that the wall-clock speed-up is the cores the machine gave the workers
            "cpu_per_pass_1_vs_2_workers": round(cpu1 / cpu2, 2),
            "threads_per_worker": sorted({w["nthreads"] for w in info.values()}),
            "worker_threads": list(threads.values())[0], "cpus": os.cpu_count(),
            "load_average_1min": round(os.getloadavg()[0], 2)}


def bench_campaign(quick: bool) -> dict:
    """At 250 Hz control / 1 kHz physics (the robustness campaign's draws)."""
    spec = replace(load_campaign("robustness"), draws=1 << 16)
    sim_s = 1.0 if quick else 4.0
    sizes = (1, 64, 512, 2048) if quick else (1, 64, 256, 512, 1024, 2048, 4096)
    repeats = 2
    eng = replace(spec, duration_s=sim_s)
    scalar_spec = replace(spec, duration_s=2.0 if quick else 8.0)
    fly_draws(eng, range(4))  # imports and first allocations before any clock
    load0 = os.getloadavg()[0]
    per: dict[str, list[tuple[float, float]]] = {str(b): [] for b in sizes}
    scalar: list[tuple[float, float]] = []
    numpy_b = 2048
    numpy_only: list[tuple[float, float]] = []  # the physics in numpy too, beside the compiled one
    for _ in range(repeats):
        scalar.append(_scalar(scalar_spec))
        for b in sizes:
            per[str(b)].append(_engine(eng, b))
        if batch_kernel.AVAILABLE:
            numpy_only.append(_engine(eng, numpy_b, compiled=False))
    setup_b = 512
    setup = _engine(replace(spec, duration_s=1.0 / spec.scenario.control_hz), setup_b)
    best = {b: int(b) * sim_s / min(w for w, _ in r) for b, r in per.items()}
    best_cpu = {b: int(b) * sim_s / min(c for _, c in r) for b, r in per.items()}
    scalar_wall = scalar_spec.duration_s / min(w for w, _ in scalar)
    scalar_cpu = scalar_spec.duration_s / min(c for _, c in scalar)
    best_b = max(best, key=best.get)
    # the engine against the scalar path in each repetition: both were measured side by side
    ratio_runs = [int(best_b) * sim_s / r[0] / (scalar_spec.duration_s / s[0]) for r, s in zip(per[best_b], scalar)]
    out: dict = {"sim_s_per_vehicle": sim_s, "control_hz": spec.scenario.control_hz,
                 "physics_hz": spec.scenario.physics_hz, "repeats": repeats,
                 "physics": "numba" if batch_kernel.AVAILABLE else "numpy",
                 "vehicle_s_per_s_per_core": {b: round(v, 1) for b, v in best.items()},
                 "vehicle_s_per_cpu_s": {b: round(v, 1) for b, v in best_cpu.items()},
                 "vehicle_s_per_s_runs": {b: [round(int(b) * sim_s / w, 1) for w, _ in r] for b, r in per.items()},
                 "scalar_vehicle_s_per_s": round(scalar_wall, 1), "scalar_vehicle_s_per_cpu_s": round(scalar_cpu, 1),
                 "best_batch_size": int(best_b),
                 "speedup_vs_scalar_at_best": round(best[best_b] / scalar_wall, 1),
                 "speedup_vs_scalar_runs": [round(x, 1) for x in ratio_runs],
                 "setup_ms_per_draw": round(1e3 * setup[0] / setup_b, 3),
                 "load_average_1min": [round(load0, 2), round(os.getloadavg()[0], 2)]}
    if numpy_only:
        # the same batch with the physics in numpy, measured beside the compiled runs
        out["numpy_physics"] = {
            "batch_size": numpy_b,
            "vehicle_s_per_s_per_core": round(numpy_b * sim_s / min(w for w, _ in numpy_only), 1),
            "vehicle_s_per_cpu_s": round(numpy_b * sim_s / min(c for _, c in numpy_only), 1),
            "compiled_speedup_runs": [round(n[1] / c[1], 2) for n, c in zip(numpy_only, per[str(numpy_b)])]}
    sc = replace(spec, duration_s=1.0 if quick else 4.0)
    out["scaling"] = bench_scaling(sc, tasks=4, batch=128 if quick else 256, rounds=2 if quick else 4)
    out["note"] = ("wall-clock figures on a machine that may be shared (see load_average_1min and cores_used): "
                   "throughput is the best of the repetitions, ratios are taken within one repetition; "
                   "vehicle_s_per_cpu_s counts this process's CPU time only; set-up (drawing the parameters, "
                   "building the batch) is included, setup_ms_per_draw says how much it is")
    return out
