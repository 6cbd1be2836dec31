"""Run a campaign on Dask: batches of draws are tasks, results stream back to Parquet as batches finish.

The output folder (``fcstack.campaign.folder``) gets each finished batch as soon as it arrives, so a
killed campaign keeps every batch it finished, and ``resume`` flies only the missing ones.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dask.distributed import Client, LocalCluster, as_completed

from fcstack.campaign.engine import fly_draws
from fcstack.campaign.folder import (
    RESULTS,
    batch_path,
    batches,
    default_out,
    pending_batches,
    prepare_folder,
    read_results,
    write_table,
    write_track,
)
from fcstack.campaign.spec import CampaignError, CampaignSpec, load_campaign
from fcstack.campaign.summary import format_summary, plot_campaign, summarize
from fcstack.plots import PlotError

# One thread per worker process: the engine is single-threaded numpy, and a BLAS or OpenMP pool per worker
# would only contend with the other workers for the cores.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

TRACK_EVERY = 50  # control periods between the stored track points (5 Hz at 250 Hz)

# progress(draws done, draws in all): called once before the first batch and after each one
DrawProgress = Callable[[int, int], None]


def run_batch(spec: CampaignSpec, first: int, count: int) -> tuple[dict, dict]:
    """The Dask task: fly draws first .. first + count - 1. Back: the table's columns and the tracks
    (positions at 5 Hz, float32), so the worst flights can be drawn without flying them again."""
    cols, tr = fly_draws(spec, range(first, first + count), record=True, record_every=TRACK_EVERY)
    track = {"index": cols["index"], "t": tr.t, "pos": tr.pos.astype(np.float32), "moving": tr.moving,
             "ref_pos": tr.ref_pos}
    return cols, track


@dataclass
class RunInfo:
    out: Path
    flown_batches: int
    skipped_batches: int
    wall_s: float
    workers: int
    scheduler: str


def local_cluster(workers: int) -> LocalCluster:
    """A local Dask cluster of ``workers`` processes, one thread each (``WORKER_ENV``)."""
    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                        silence_logs=40, env=WORKER_ENV)


def _client(scheduler: str | None, workers: int | None):
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except OSError as e:
            raise CampaignError(f"--scheduler {scheduler}: cannot connect: {e}") from None
        return client, None, scheduler
    n = workers or os.cpu_count() or 1
    cluster = local_cluster(n)
    return Client(cluster), cluster, f"local cluster, {n} worker processes"


def run_campaign(spec: CampaignSpec, out: str | Path, scheduler: str | None = None, workers: int | None = None,
                 resume: bool = False, progress: DrawProgress | None = None) -> RunInfo:
    """Fly every draw not yet in ``out``; each finished batch is written as soon as it arrives."""
    out = Path(out)
    todo = pending_batches(spec, out, resume)
    all_batches = batches(spec)
    t0 = time.monotonic()
    if not todo:
        return RunInfo(out, 0, len(all_batches), 0.0, 0, scheduler or "none")
    client, cluster, where = _client(scheduler, workers)  # before the folder: a wrong address leaves none
    try:
        prepare_folder(spec, out)
        n_workers = len(client.scheduler_info().get("workers", {}))
        done = spec.draws - sum(len(r) for r in todo)
        if progress:
            progress(done, spec.draws)
        futures = {client.submit(run_batch, spec, r.start, len(r), pure=False): r for r in todo}
        for fut in as_completed(futures):
            r = futures[fut]
            cols, track = fut.result()
            write_track(out / RESULTS / f"track-{r.start:06d}.npz", track)
            write_table(batch_path(out, r.start), cols)
            done += len(r)
            if progress:
                progress(done, spec.draws)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return RunInfo(out, len(todo), len(all_batches) - len(todo), time.monotonic() - t0, n_workers, where)


def campaign(spec_source: str, out: str | Path | None = None, scheduler: str | None = None,
             workers: int | None = None, resume: bool = False, plots: bool = True,
             progress: DrawProgress | None = None) -> dict:
    """``fcstack campaign``: fly the campaign (or what is missing of it), then write the table, the summary
    and the plots into ``out``. Returns the summary. Bad input raises ``CampaignError`` or ``ConfigError``."""
    if workers is not None and workers < 1:
        raise CampaignError("--workers must be at least 1")
    if workers is not None and scheduler:
        raise CampaignError("--workers sizes the local cluster; an existing one (--scheduler) has its own")
    spec = load_campaign(spec_source)
    if resume and out is None:
        raise CampaignError("--resume needs --out DIR, the folder of the campaign to complete")
    out = Path(out) if out is not None else default_out(spec)
    info = run_campaign(spec, out, scheduler, workers, resume, progress)
    cols = read_results(out)
    write_table(out / "results.parquet", cols)
    s = summarize(spec, cols)
    s["out"] = str(out)
    s["results"] = str(out / "results.parquet")
    s["run"] = {"flown_batches": info.flown_batches, "already_done_batches": info.skipped_batches,
                "wall_s": round(info.wall_s, 2), "workers": info.workers, "scheduler": info.scheduler}
    if plots:
        try:
            s["plots"] = [str(p) for p in plot_campaign(spec, cols, s, out / "plots", out)]
        except PlotError as e:  # the table and the summary stand without the figures
            s["plots_skipped"] = str(e)
    (out / "summary.json").write_text(json.dumps(_jsonable(s), indent=1, allow_nan=False))
    (out / "summary.txt").write_text(format_summary(s) + "\n")
    return s


def _jsonable(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj
