"""A small campaign end to end through the CLI: two Dask workers, the table, the summary, the plots;
resume after a lost batch; a draw flown again as a flight log that replay reproduces exactly."""

from __future__ import annotations

import json

import numpy as np
import pytest
from campaign_helpers import small_file

from fcstack.campaign.folder import read_results
from fcstack.cli import main
from fcstack.replay import replay

DRAWS = 24

pytestmark = pytest.mark.process


@pytest.fixture(scope="module")
def campaign_out(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("campaign")
    spec = small_file(tmp, duration=3.0, draws=DRAWS, batch=6)
    out = tmp / "out"
    assert main(["campaign", str(spec), "--workers", "2", "--out", str(out)]) == 0
    return spec, out


def test_the_table_summary_and_plots_are_written(campaign_out, capsys):
    import pyarrow.parquet as pq

    _, out = campaign_out
    table = pq.read_table(out / "results.parquet")
    assert table.num_rows == DRAWS
    assert sorted(table.column("index").to_pylist()) == list(range(DRAWS))
    assert {"vehicle.mass_kg", "pulse0.size", "wind.speed_m_s", "pos_err_max_m", "stable", "passed"} <= set(
        table.column_names)
    assert len(list((out / "results").glob("batch-*.parquet"))) == DRAWS // 6
    s = json.loads((out / "summary.json").read_text())
    assert s["completed"] == DRAWS and s["run"]["workers"] == 2
    lo, hi = s["stable"]["ci95"]
    assert lo <= s["stable"]["fraction"] <= hi and 0.0 <= lo < hi <= 1.0
    assert s["percentiles"]["pos_err_max_m"]["p50"] > 0.0
    assert len(s["worst"]) == 5
    for name in ("histograms.png", "pos_err_max_m-vs-parameters.png", "worst-trajectories.png"):
        assert (out / "plots" / name).stat().st_size > 10_000
    assert "stable" in (out / "summary.txt").read_text()


def test_an_existing_folder_needs_resume(campaign_out, capsys):
    spec, out = campaign_out
    assert main(["campaign", str(spec), "--out", str(out)]) == 2
    assert "--resume" in capsys.readouterr().err


def test_resume_flies_only_the_missing_batch_and_gives_the_same_rows(campaign_out, capsys):
    spec, out = campaign_out
    before = read_results(out)
    (out / "results" / "batch-000012.parquet").unlink()  # as if the campaign had been killed
    assert main(["campaign", str(spec), "--workers", "1", "--out", str(out), "--resume", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["run"]["flown_batches"] == 1 and s["run"]["already_done_batches"] == DRAWS // 6 - 1
    after = read_results(out)
    for k, v in before.items():
        assert np.array_equal(v, after[k], equal_nan=True), k


def test_rerun_writes_a_log_that_replays_exactly(campaign_out, tmp_path, capsys):
    _, out = campaign_out
    worst = json.loads((out / "summary.json").read_text())["worst"][0]["index"]
    log = tmp_path / "draw.mcap"
    assert main(["campaign", "rerun", str(out), str(worst), "--log", str(log), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["matches_table"] and d["index"] == worst
    r = replay(log)
    assert r["complete"] and r["compared"] == r["samples"] == d["samples"] > 0
    assert r["max_abs_diff_rad_s"] == 0.0
    from fcstack.config import load_vehicle
    from fcstack.logs import read_log

    lg = read_log(log, topics=())
    plant = load_vehicle(text=lg.attachments["plant-vehicle.toml"].decode(), label="plant")
    nominal = load_vehicle(text=lg.attachments["vehicle.toml"].decode(), label="nominal")
    assert nominal == load_vehicle() and plant != nominal
    assert plant.mass_kg == pytest.approx(d["params"]["vehicle.mass_kg"])
    assert lg.metadata["campaign"]["draw"] == str(worst)
