"""The paper's cases A, B and C: the closed-loop bounds they must meet."""

import math

import pytest

from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.sim.cases import CASE_SCENARIOS, run_case
from fcstack.sim.metrics import case_a_metrics, case_b_metrics
from fcstack.sim.run import run_scenario

# The paper gains' figures as published in the README: no later change (feedforward, desaturation) may move
# them while no motor saturates. rel 1e-9 allows for another libm, not for another algorithm.
PAPER_FIGURES = {
    "A": {"xi_final": 1.4401787223626435e-07, "xi_max_10_20": 2.8862288390504385e-05,
          "pitch_err_max_deg_10_20": 0.6156282368288147, "motor_max_rad_s": 596.3599853515625},
    "B": {"pos_err_rms_m": 1.1396034846073686, "pos_err_max_m": 2.2938933662304253,
          "vel_err_rms_m_s": 0.34794411104561557, "xi_max": 0.010896641082028265,
          "motor_max_rad_s": 530.8385620117188},
    "C-traditional": {"pos_err_rms_m": 1.2888469231901987, "pos_err_max_m": 2.7753602065066114,
                      "vel_err_rms_m_s": 0.42358405629785834, "xi_max": 0.013053255551054311,
                      "motor_max_rad_s": 528.3201904296875},
}


def assert_figures(got: dict, key: str) -> None:
    assert {k: got[k] for k in PAPER_FIGURES[key]} == pytest.approx(PAPER_FIGURES[key], rel=1e-9, abs=0.0)
    assert got["saturated_steps"] == 0
    assert got["cut_roll_pitch_steps"] == got["cut_yaw_steps"] == got["cut_thrust_steps"] == 0


@pytest.fixture(scope="module")
def vg():
    return load_vehicle(), load_gains()


def test_case_a_quaternion_tracks_through_90_deg_and_euler_baseline_diverges(vg):
    summary, runs = run_case("A", *vg, load_scenario(CASE_SCENARIOS["A"]))
    q, e = summary["quaternion"], summary["euler"]
    assert q["xi_final"] < 1e-3
    assert q["xi_max_10_20"] < 1e-2
    assert not q["diverged"]
    assert q["saturated_steps"] == 0
    assert q["motor_max_rad_s"] < vg[0].omega_max_rad_s
    assert_figures(q, "A")
    assert e["diverged"] and e["diverged_at_s"] is not None
    # every quaternion along the way is a unit quaternion
    assert all(abs(sum(x * x for x in qq) - 1.0) < 1e-12 for qq in runs["quaternion"].trace.q)


def test_euler_baseline_tracks_away_from_the_singularity(vg, tmp_path):
    f = tmp_path / "low.toml"
    f.write_text('name = "low"\nduration_s = 20.0\nmode = "attitude"\n[trajectory]\nkind = "pitch-sine"\n'
                 'pitch_offset_rad = 0.5\n[initial]\nmotors = "thrust"\n')
    m = case_a_metrics(run_scenario(*vg, load_scenario(f), "euler"))
    assert not m["diverged"]
    assert m["xi_max_10_20"] < 1e-3
    assert m["xi_final"] < 1e-3


@pytest.mark.long
def test_case_b_bounds(vg):
    summary, _ = run_case("B", *vg, load_scenario(CASE_SCENARIOS["B"]))
    assert not summary["diverged"]
    assert summary["pos_err_rms_m"] < 1.5
    assert summary["pos_err_max_m"] < 3.0
    assert summary["xi_max"] < 0.05
    assert summary["saturated_steps"] == 0
    assert_figures(summary, "B")


@pytest.mark.long
def test_case_b_without_delays_and_disturbances(vg):
    m = case_b_metrics(run_scenario(*vg, load_scenario("case-b-clean")))
    assert not m["diverged"]
    assert m["pos_err_rms_m"] < 0.5
    # The remaining error is the pseudo-differentiator's lag: about speed * 2 zeta / wn_d.
    speed = 10.6 * 0.25
    assert m["pos_err_max_m"] < 1.2 * speed * 2 * 0.7 / 10.0


@pytest.mark.long
def test_case_c_improved_beats_traditional(vg):
    summary, _ = run_case("C", *vg, load_scenario(CASE_SCENARIOS["C"]))
    imp, trad = summary["improved"], summary["traditional"]
    assert not imp["diverged"] and not trad["diverged"]
    assert imp["pos_err_rms_m"] < trad["pos_err_rms_m"]
    assert imp["vel_err_rms_m_s"] < trad["vel_err_rms_m_s"]
    assert_figures(imp, "B")
    assert_figures(trad, "C-traditional")


def test_hover_with_trim_speeds_stays_put(vg):
    r = run_scenario(*vg, load_scenario("hover"), duration_s=5.0)
    assert max(math.dist(p, (0.0, 0.0, 0.0)) for p in r.trace.pos) < 1e-6
    assert max(max(abs(c - vg[0].hover_omega_rad_s) for c in cmd) for cmd in r.commands) < 1e-3
