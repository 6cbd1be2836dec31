"""Draw i depends only on (seed, i): not on the batch it is flown in, its neighbours or the order."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from campaign_helpers import small_spec

from fcstack.campaign.engine import fly_draws
from fcstack.campaign.spec import CampaignError, load_campaign


def test_draw_parameters_depend_only_on_seed_and_index():
    a, b = small_spec(draws=50), small_spec(draws=500, batch=64)
    for i in (0, 7, 49):
        assert a.draw(i).params == b.draw(i).params
        assert a.draw(i).vehicle == b.draw(i).vehicle and a.draw(i).scenario == b.draw(i).scenario
    assert a.draw(1).params != a.draw(2).params
    other = replace(a, seed=8)
    assert other.draw(1).params != a.draw(1).params


def test_a_draw_flies_the_same_alone_or_in_any_batch():
    spec = small_spec(duration=2.0, draws=16)
    together, _ = fly_draws(spec, [5, 9, 2])
    alone, _ = fly_draws(spec, [9])
    for k, v in alone.items():
        assert v[0] == together[k][1] or (isinstance(v[0], float) and math.isnan(v[0]) and math.isnan(together[k][1])), k


def test_dispersions_land_in_their_ranges_and_apply_to_the_plant_only():
    spec = small_spec(draws=400)
    draws = [spec.draw(i) for i in range(400)]
    v0 = spec.vehicle
    mass = np.array([d.vehicle.mass_kg for d in draws])
    assert mass.min() >= 0.9 * v0.mass_kg and mass.max() <= 1.1 * v0.mass_kg
    assert mass.std() > 0.04 * v0.mass_kg  # uniform over +-10 %: std 5.8 %
    assert {d.params["delay.rate"] for d in draws} == {0.0, 0.02, 0.03}
    tau = np.array([1.0 / d.vehicle.motor_wn_rad_s for d in draws])
    assert np.median(tau) == pytest.approx(0.0333, rel=0.05)
    el = np.array([d.params["pulse0.elevation_rad"] for d in draws])
    assert abs(np.mean(np.sin(el))) < 0.1 and np.abs(el).max() <= math.pi / 2  # uniform on the sphere
    for d in draws[:20]:
        f = d.scenario.pulses[0]
        assert math.dist(f.value, (0, 0, 0)) == pytest.approx(d.params["pulse0.size"])
        assert f.start_s == d.params["pulse0.start_s"]
    assert spec.vehicle == load_campaign(text=spec.text, label="x").vehicle  # the controller's stays nominal


def test_a_draw_outside_the_campaign_is_refused():
    with pytest.raises(CampaignError, match="outside"):
        small_spec(draws=4).draw(4)
