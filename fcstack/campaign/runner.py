"""Run a campaign on Dask: batches of draws are tasks, results stream back to Parquet as batches finish.

Output folder::

    campaign.toml, inputs/{scenario,vehicle,gains}.toml   what was flown (resume and rerun read these)
    manifest.json                                         name, draws, seed, batch size, fingerprint
    results/batch-NNNNNN.parquet                          one file per finished batch (draws k*bs ...)
    results/track-NNNNNN.npz                              their positions at 5 Hz (for the plots)
    results.parquet                                       every draw, one row each (written at the end)
    summary.json, summary.txt, plots/*.png                see fcstack.campaign.summary

A batch file is written whole (to a temporary name, then renamed), so a killed campaign keeps every
batch it finished, and ``resume`` flies only the missing ones.
"""

from __future__ import annotations

import hashlib
import math
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fcstack import __version__
from fcstack.campaign.engine import fly_draws
from fcstack.campaign.spec import CampaignError, CampaignSpec, load_campaign

RESULTS = "results"


def fingerprint(spec: CampaignSpec) -> str:
    """What must match for a folder's batches to belong to this campaign."""
    h = hashlib.sha256()
    for text in (spec.text, spec.scenario.source_text, spec.vehicle.source_text, spec.gains.source_text,
                 __version__):
        h.update(text.encode())
        h.update(b"\0")
    return h.hexdigest()


def batches(spec: CampaignSpec) -> list[range]:
    bs = spec.batch_size
    return [range(k, min(k + bs, spec.draws)) for k in range(0, spec.draws, bs)]


def batch_path(out: Path, first: int) -> Path:
    return out / RESULTS / f"batch-{first:06d}.parquet"


TRACK_EVERY = 50  # control periods between the stored track points (5 Hz at 250 Hz)


def run_batch(spec: CampaignSpec, first: int, count: int) -> tuple[dict, dict]:
    """The Dask task: fly draws first .. first + count - 1. Back: the table's columns and the tracks
    (positions at 5 Hz, float32), so the worst flights can be drawn without flying them again."""
    cols, tr = fly_draws(spec, range(first, first + count), record=True, record_every=TRACK_EVERY)
    track = {"index": cols["index"], "t": tr.t, "pos": tr.pos.astype(np.float32), "moving": tr.moving,
             "ref_pos": tr.ref_pos}
    return cols, track


def write_track(path: Path, track: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **track)
    os.replace(tmp, path)


def read_tracks(out: Path, indices) -> dict | None:
    """The stored tracks of draws ``indices``: t (N,), ref_pos (N, 3), pos (N, 3, K), moving (N, K); a batch
    whose draws all stopped early has a shorter track, padded here (not moving)."""
    want = [int(i) for i in indices]
    found: dict[int, tuple] = {}
    longest = None
    for f in sorted((out / RESULTS).glob("track-*.npz")):
        with np.load(f) as z:
            idx = z["index"].tolist()
            if longest is None or len(z["t"]) > len(longest[0]):
                longest = (z["t"], z["ref_pos"])
            for i in want:
                if i in idx and i not in found:
                    k = idx.index(i)
                    found[i] = (z["pos"][:, :, k], z["moving"][:, k])
    if longest is None or len(found) < len(want):
        return None
    n = len(longest[0])
    pos = np.full((n, 3, len(want)), np.nan, np.float32)
    moving = np.zeros((n, len(want)), bool)
    for j, i in enumerate(want):
        p, m = found[i]
        pos[:len(p), :, j], moving[:len(m), j] = p, m
    return {"t": longest[0], "ref_pos": longest[1], "pos": pos, "moving": moving}


def write_table(path: Path, cols: dict) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    tmp = path.with_suffix(".tmp")
    pq.write_table(pa.table({k: np.asarray(v) for k, v in cols.items()}), tmp)
    os.replace(tmp, path)


def read_results(out: Path) -> dict[str, np.ndarray]:
    """Every finished batch of a campaign folder, as columns sorted by draw index."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = sorted((out / RESULTS).glob("batch-*.parquet"))
    if not files:
        return {}
    table = pa.concat_tables([pq.read_table(f) for f in files])
    cols = {name: table.column(name).to_numpy() for name in table.column_names}
    order = np.argsort(cols["index"], kind="stable")
    return {k: v[order] for k, v in cols.items()}


def prepare_folder(spec: CampaignSpec, out: Path, resume: bool) -> list[range]:
    """Create or check the output folder; the batches still to fly."""
    fp = fingerprint(spec)
    manifest = out / "manifest.json"
    if manifest.exists():
        if not resume:
            raise CampaignError(f"{out}: holds a campaign already; add --resume to complete it, or pick another --out")
        old = json.loads(manifest.read_text())
        if old.get("fingerprint") != fp:
            raise CampaignError(f"{out}: holds a different campaign ({old.get('name')!r}, other files or version); "
                                "pick another --out")
    else:
        if out.exists() and any(out.iterdir()):
            raise CampaignError(f"{out}: exists and is not a campaign folder")
        (out / "inputs").mkdir(parents=True, exist_ok=True)
        (out / "campaign.toml").write_text(spec.text)
        (out / "inputs" / "scenario.toml").write_text(spec.scenario.source_text)
        (out / "inputs" / "vehicle.toml").write_text(spec.vehicle.source_text)
        (out / "inputs" / "gains.toml").write_text(spec.gains.source_text)
        manifest.write_text(json.dumps({"name": spec.name, "draws": spec.draws, "seed": spec.seed,
                                        "batch_size": spec.batch_size, "source": spec.label, "fingerprint": fp,
                                        "version": __version__, "parameters": spec.parameter_names}, indent=1))
    (out / RESULTS).mkdir(exist_ok=True)
    return [r for r in batches(spec) if not batch_path(out, r.start).exists()]


def load_folder(out: str | Path) -> CampaignSpec:
    """The campaign a folder holds, from its own copies of the files."""
    out = Path(out)
    if not (out / "manifest.json").exists():
        raise CampaignError(f"{out}: not a campaign folder (no manifest.json)")
    i = out / "inputs"
    return load_campaign(text=(out / "campaign.toml").read_text(), label=str(out / "campaign.toml"),
                         scenario_path=i / "scenario.toml", vehicle_path=i / "vehicle.toml", gains_path=i / "gains.toml")


class Progress:
    """A one-line progress bar on stderr (a line per update when stderr is not a terminal)."""

    def __init__(self, total_draws: int, done_draws: int, stream=None):
        self.total, self.done, self.t0 = total_draws, done_draws, time.monotonic()
        self.start_done = done_draws
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.show()

    def add(self, n: int) -> None:
        self.done += n
        self.show()

    def show(self) -> None:
        frac = self.done / self.total if self.total else 1.0
        el = time.monotonic() - self.t0
        rate = (self.done - self.start_done) / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        bar = "#" * int(30 * frac)
        line = f"[{bar:<30}] {self.done}/{self.total} draws, {el:.0f} s" + (
            f", about {eta:.0f} s left" if eta == eta and self.done < self.total else "")
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


@dataclass
class RunInfo:
    out: Path
    flown_batches: int
    skipped_batches: int
    wall_s: float
    workers: int
    scheduler: str


def _client(scheduler: str | None, workers: int | None):
    from dask.distributed import Client, LocalCluster

    if scheduler:
        client = Client(scheduler, timeout="20s")
        return client, None, scheduler
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=40)
    return Client(cluster), cluster, f"local cluster, {n} worker processes"


def run_campaign(spec: CampaignSpec, out: str | Path, scheduler: str | None = None, workers: int | None = None,
                 resume: bool = False, progress: bool = True) -> RunInfo:
    """Fly every draw not yet in ``out``; each finished batch is written as soon as it arrives."""
    out = Path(out)
    todo = prepare_folder(spec, out, resume)
    all_batches = batches(spec)
    t0 = time.monotonic()
    if not todo:
        return RunInfo(out, 0, len(all_batches), 0.0, 0, scheduler or "none")
    from dask.distributed import as_completed

    client, cluster, where = _client(scheduler, workers)
    bar = None
    try:
        n_workers = len(client.scheduler_info().get("workers", {}))
        done = spec.draws - sum(len(r) for r in todo)
        bar = Progress(spec.draws, done) if progress else None
        futures = {client.submit(run_batch, spec, r.start, len(r), pure=False): r for r in todo}
        for fut in as_completed(futures):
            r = futures[fut]
            cols, track = fut.result()
            write_track(out / RESULTS / f"track-{r.start:06d}.npz", track)
            write_table(batch_path(out, r.start), cols)
            if bar:
                bar.add(len(r))
    finally:
        if bar:
            bar.close()
        client.close()
        if cluster is not None:
            cluster.close()
    return RunInfo(out, len(todo), len(all_batches) - len(todo), time.monotonic() - t0, n_workers, where)


def default_out(spec: CampaignSpec) -> Path:
    return Path("flights") / f"campaign-{spec.name}-{time.strftime('%Y%m%d-%H%M%S')}"


def campaign(spec_source: str, out: str | Path | None = None, scheduler: str | None = None,
             workers: int | None = None, resume: bool = False, plots: bool = True, progress: bool = True) -> dict:
    """``fcstack campaign``: fly the campaign (or what is missing of it), then write the table, the summary
    and the plots into ``out``. Returns the summary."""
    from fcstack.campaign.summary import format_summary, plot_campaign, summarize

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
        s["plots"] = [str(p) for p in plot_campaign(spec, cols, s, out / "plots", out)]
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
