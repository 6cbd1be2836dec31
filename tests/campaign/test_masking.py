"""A vehicle that diverges or goes non-finite is frozen; the others fly on exactly as without it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from campaign_helpers import small_spec

from fcstack.campaign.engine import fly_batch
from fcstack.core.params import Pulse


def _fly(spec, draws):
    return fly_batch(spec.vehicle, spec.gains, [d.vehicle for d in draws], [d.scenario for d in draws],
                     [d.noise_seed for d in draws], spec.criteria, spec.duration_s, record=True)


def test_a_diverging_and_a_non_finite_vehicle_leave_the_others_untouched():
    spec = small_spec(duration=6.0, draws=8)
    good = [spec.draw(i) for i in (1, 2)]
    # a moment pulse far beyond what the motors can answer: the vehicle tumbles
    wild = spec.draw(3)
    p = wild.scenario.pulses
    wild = replace(wild, scenario=replace(wild.scenario, pulses=p[:1] + (Pulse("moment_body", (40.0, 25.0, 0.0), 1.0, 1.0),)
                                          + p[2:]))
    # a vehicle whose plant produces NaN at once
    broken = spec.draw(4)
    broken = replace(broken, vehicle=replace(broken.vehicle, cdv=float("nan")))
    m_all, tr_all = _fly(spec, [good[0], wild, good[1], broken])
    m_ref, tr_ref = _fly(spec, good)
    assert m_all["diverged"][1] and m_all["flown_s"][1] < spec.duration_s
    assert m_all["nonfinite"][3] and m_all["diverged"][3] and m_all["flown_s"][3] <= 0.01
    assert not m_all["nonfinite"][[0, 2]].any()
    for lane, ref in ((0, 0), (2, 1)):
        assert np.array_equal(tr_all.pos[:, :, lane], tr_ref.pos[:, :, ref])
        for k in ("pos_err_max_m", "xi_max", "saturated_fraction", "stable", "passed"):
            assert m_all[k][lane] == m_ref[k][ref], k
    # frozen: the tumbling vehicle's state stops changing once it is declared diverged
    stop = int(tr_all.moving[:, 1].sum())
    assert np.array_equal(tr_all.pos[stop, :, 1], tr_all.pos[-1, :, 1])
