"""Linearized gain-set analysis: the verdict, the margins against the eigenvalues, the warnings."""

from __future__ import annotations

import dataclasses
import functools
import math

import pytest

from fcstack.config import load_gains, load_vehicle
from fcstack.control.analysis import (
    Delays,
    UnstableGainsError,
    _chain_report,
    _chains,
    check_gains,
    require_stable,
    stability_problem,
)
from fcstack.core.params import LoopGains

VEHICLE = load_vehicle()
PAPER, TRACKING = load_gains(), load_gains("tracking")
CASE_B = Delays(0.5, 0.2, 0.1, 0.02)


@functools.cache
def case_b_report(name: str):
    """check_gains with the Case B delays, once per shipped set (a few seconds each)."""
    return check_gains(VEHICLE, {"paper": PAPER, "tracking": TRACKING}[name], CASE_B)


def loops(report, chain):
    return {lp.loop: lp for lp in report.loops if lp.chain == chain}


@pytest.mark.parametrize("name", ["paper", "tracking"])
def test_shipped_sets_are_stable_with_case_b_delays(name):
    gains = {"paper": PAPER, "tracking": TRACKING}[name]
    r = case_b_report(name)
    assert r.stable and all(c.max_real_part < 0.0 for c in r.chains)
    assert stability_problem(VEHICLE, gains, CASE_B) is None
    assert {lp.chain for lp in r.loops} == {"x/pitch", "y/roll", "z", "yaw"}
    assert all(lp.delay_margin_s > 0.0 for lp in r.loops)


def test_tracking_set_keeps_separation_and_has_more_rate_delay_margin_than_the_paper():
    r, p = case_b_report("tracking"), case_b_report("paper")
    assert r.warnings == ()
    assert all(ratio >= 3.0 - 1e-9 for _, ratio in r.separations)
    for chain in ("x/pitch", "yaw"):
        assert loops(r, chain)["rate"].delay_margin_s > 1.3 * loops(p, chain)["rate"].delay_margin_s


@pytest.mark.parametrize("chain_index, loop", [(0, "rate"), (0, "attitude"), (3, "rate")])
def test_delay_margin_agrees_with_the_eigenvalues(chain_index, loop):
    """The frequency-domain delay margin of a loop, added to that loop's sensor delay, is where the closed
    loop's eigenvalues cross into the right half-plane (5 % either side)."""
    r = case_b_report("paper")
    chain = ["x/pitch", "y/roll", "z", "yaw"][chain_index]
    margin = loops(r, chain)[loop].delay_margin_s
    field = {"rate": "rate_s", "attitude": "attitude_s"}[loop]

    def stable(extra):
        d = dataclasses.replace(CASE_B, **{field: getattr(CASE_B, field) + extra})
        return _chain_report(_chains(VEHICLE, PAPER, d, 250)[chain_index]).stable

    assert stable(0.95 * margin)
    assert not stable(1.05 * margin)


def test_rate_loop_beyond_the_motors_is_refused():
    fast = dataclasses.replace(PAPER, attitude_inner=LoopGains((40.0, 40.0, 40.0), (1.414, 1.414, 1.414)))
    problem = stability_problem(VEHICLE, fast)
    assert problem is not None and "unstable" in problem and "x/pitch" in problem
    with pytest.raises(UnstableGainsError, match="unstable"):
        require_stable(VEHICLE, fast)
    assert not check_gains(VEHICLE, fast).stable


def test_fast_outer_loops_are_refused_with_the_case_b_delays():
    """Position, velocity and attitude loops 6x, 4.5x and 3.4x the paper's: stable without sensor delays,
    unstable with Table 3's."""
    fast = dataclasses.replace(PAPER, position_outer=LoopGains((0.3, 0.3, 0.3), (1.0, 1.0, 1.0)),
                               position_inner=LoopGains((0.9, 0.9, 0.9), (1.0, 1.0, 1.0)),
                               attitude_outer=LoopGains((2.7, 2.7, 2.7), (1.0, 1.0, 1.0)),
                               attitude_inner=LoopGains((4.8, 4.8, 4.8), (1.0, 1.0, 1.0)))
    assert stability_problem(VEHICLE, fast) is None
    assert stability_problem(VEHICLE, fast, CASE_B) is not None


def test_low_separation_warns():
    close_loops = dataclasses.replace(PAPER, attitude_outer=LoopGains((0.4, 0.4, 0.4), (1.0, 1.0, 1.0)))
    r = check_gains(VEHICLE, close_loops)
    assert any("pitch/velocity x is 2.00" in w for w in r.warnings)
    assert any("rate/attitude roll is 12.00" in w for w in r.warnings) is False


def test_paper_designed_values_are_reported():
    r = check_gains(VEHICLE, PAPER)
    lp = loops(r, "x/pitch")
    assert (lp["position"].wn_rad_s, lp["velocity"].wn_rad_s, lp["attitude"].wn_rad_s, lp["rate"].wn_rad_s) == (
        0.05, 0.2, 0.8, 4.8)
    assert dict(r.separations)["rate/attitude roll"] == pytest.approx(6.0)
    assert dict(r.differentiators)["D_rate/rate"] == pytest.approx(40.0 / 4.8)
    assert not math.isnan(lp["rate"].crossover_rad_s)
