"""The vectorized engine against the scalar path (``fcstack.sim.run_scenario``), draw by draw.

Over Case B flown with every kind of dispersion and disturbance (mass, inertia, motor time constant,
delays, noise, pulses, gust, wind), each vehicle's position agrees with the scalar run of the same draw
to 1e-9 m at every step, and its campaign metrics are the same numbers.
"""

from __future__ import annotations

import numpy as np
import pytest
from campaign_helpers import small_spec

from fcstack.campaign.engine import FLAG_COLUMNS, METRIC_COLUMNS, fly_draws
from fcstack.campaign.rerun import fly_draw_scalar

DURATION_S = 20.0  # through both pulses, the gust and the controller settling
DRAWS = [0, 3, 5, 8, 13, 21]


@pytest.fixture(scope="module")
def batch():
    spec = small_spec(duration=DURATION_S, draws=32)
    cols, trace = fly_draws(spec, DRAWS, record=True, record_every=1)
    return spec, cols, trace


@pytest.mark.parametrize("lane", range(len(DRAWS)))
def test_every_vehicle_follows_its_scalar_run(batch, lane):
    spec, cols, trace = batch
    draw = spec.draw(DRAWS[lane])
    result, metrics = fly_draw_scalar(spec, draw)
    flown = int(trace.moving[:, lane].sum())  # steps flown, the stopping one included
    scalar = np.array(result.trace.pos[:flown])
    vector = trace.pos[:flown, :, lane]
    assert flown > 0.9 * DURATION_S * 250 or not metrics["stable"]
    assert np.isfinite(vector).all()
    assert np.abs(scalar - vector).max() <= 1e-9
    for k in METRIC_COLUMNS:
        assert cols[k][lane] == pytest.approx(metrics[k], rel=1e-12, abs=1e-12, nan_ok=True), k
    for k in FLAG_COLUMNS:
        assert bool(cols[k][lane]) == metrics[k], k


def test_the_batch_covers_different_draws(batch):
    spec, cols, _ = batch
    for name in spec.parameter_names:
        assert len(set(cols[name].tolist())) > 1 or name == "delay.rate", name


def test_the_tracking_gain_set_with_its_feedforward_matches_too():
    from dataclasses import replace

    from fcstack.config import load_gains

    spec = replace(small_spec(duration=8.0, draws=8), gains=load_gains("tracking"))
    assert spec.gains.analytic_reference_derivatives
    picks = [1, 6]
    _, trace = fly_draws(spec, picks, record=True, record_every=1)
    for lane, i in enumerate(picks):
        result, metrics = fly_draw_scalar(spec, spec.draw(i))
        flown = int(trace.moving[:, lane].sum())
        assert flown == len(result.trace.pos) or not metrics["stable"]
        assert np.abs(np.array(result.trace.pos[:flown]) - trace.pos[:flown, :, lane]).max() <= 1e-9
