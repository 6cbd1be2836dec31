"""A campaign's output folder: what was flown, one Parquet file and one track file per finished batch.

Layout::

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
import json
import os
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from fcstack import __version__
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
    tmp = path.with_suffix(".tmp")
    pq.write_table(pa.table({k: np.asarray(v) for k, v in cols.items()}), tmp)
    os.replace(tmp, path)


def read_results(out: Path) -> dict[str, np.ndarray]:
    """Every finished batch of a campaign folder, as columns sorted by draw index."""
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


def default_out(spec: CampaignSpec) -> Path:
    return Path("flights") / f"campaign-{spec.name}-{time.strftime('%Y%m%d-%H%M%S')}"
