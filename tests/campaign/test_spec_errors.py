"""A bad campaign file is refused with one line that names the file and the key (exit status 2)."""

from __future__ import annotations

import pytest
from campaign_helpers import small_text

from fcstack.campaign.spec import BUILT_IN, load_campaign
from fcstack.cli import main
from fcstack.config import ConfigError

BAD = [
    ("draws = 24", "draws = 0", "draws"),
    ("draws = 24", "draws = 2.5", "draws"),
    ("seed = 7", "seed = 7\nbogus = 1", "unknown key bogus"),
    ('"vehicle.mass_kg" = {', '"vehicle.massy" = {', "dispersions.vehicle.massy"),
    ('dist = "uniform", low = 0.9', 'dist = "uniformish", low = 0.9', "dispersions.vehicle.mass_kg.dist"),
    ('low = 0.9, high = 1.1', 'low = 1.1, high = 0.9', "dispersions.vehicle.mass_kg.high"),
    ('low = 0.9, high = 1.1', 'low = -0.1, high = 1.1', "dispersions.vehicle.mass_kg"),
    ('mean = 1.0, std = 0.1, low = 0.7', 'mean = 1.0, std = 0.1', "dispersions.vehicle.jxx"),
    ('values = [0.0, 0.02, 0.03]', 'values = []', "dispersions.delay.rate.values"),
    ('direction = "sphere"', 'direction = "up"', "pulse[0].direction"),
    ('kind = "force_earth"', 'kind = "force"', "pulse[0].kind"),
    ("steps = 6", "steps = 0", "gust.steps"),
    ("max_position_error_m = 8.0", "max_position_error_m = -1", "criteria.max_position_error_m"),
    ('scenario = "case-b"', 'scenario = "case-a"', "scenario"),
    ('low = 0.9, high = 1.1', 'low = 0.9, high = 8.0', "cannot hover"),
]


@pytest.mark.parametrize("old,new,key", BAD)
def test_bad_campaign_files_name_the_key(tmp_path, capsys, old, new, key):
    text = small_text()
    assert old in text
    p = tmp_path / "bad.toml"
    p.write_text(text.replace(old, new, 1))
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        load_campaign(str(p))
    assert main(["campaign", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(p) in err and key.split(".")[-1].split(" ")[-1] in err
    assert not (tmp_path / "out").exists()


def test_missing_file_and_bad_rerun_arguments(tmp_path, capsys):
    assert main(["campaign", str(tmp_path / "nope.toml")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["campaign", "rerun", str(tmp_path), "x", "--log", str(tmp_path / "l.mcap")]) == 2
    assert "INDEX" in capsys.readouterr().err
    assert main(["campaign", "rerun", str(tmp_path), "3", "--log", str(tmp_path / "l.mcap")]) == 2
    assert "not a campaign folder" in capsys.readouterr().err


@pytest.mark.parametrize("name", BUILT_IN)
def test_the_shipped_campaigns_load(name):
    spec = load_campaign(name)
    assert spec.draws >= 200 and spec.parameter_names
    d = spec.draw(spec.draws - 1)
    assert d.scenario.noise.enabled and d.scenario.pulses
