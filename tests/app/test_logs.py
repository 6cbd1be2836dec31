"""The log commands' work: export needs a target; a SITL log plots from its true state."""

from __future__ import annotations

from pathlib import Path

import pytest

from fcstack.app.logs import export, plot_log
from fcstack.core.errors import InputError

DATA = Path(__file__).resolve().parents[1] / "data" / "logs"


def test_export_without_a_target_is_bad_input(tmp_path):
    with pytest.raises(InputError, match="--tlog OUT, --csv DIR or both"):
        export(str(DATA / "v1-fly.mcap"))


def test_export_writes_both(tmp_path):
    out = export(str(DATA / "v1-fly.mcap"), str(tmp_path / "f.tlog"), str(tmp_path / "csv"))
    assert out["tlog"]["frames_rx"] > 700 and out["tlog"]["frames_tx"] > 370
    assert (tmp_path / "f.tlog").stat().st_size > 0 and str(tmp_path / "csv" / "nav.csv") in out["csv"]


def test_plot_draws_a_sitl_log_from_its_true_state(tmp_path):
    pytest.importorskip("matplotlib")
    files = plot_log(DATA / "v1-sitl.mcap", tmp_path)
    assert any(f.name == "summary.png" for f in files) and all(f.stat().st_size > 1000 for f in files)
