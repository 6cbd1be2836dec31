"""The tracking gain set in `fcstack case` runs, and `fcstack gains check` as a user meets it."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from fcstack.config import load_gains

PAPER_CASE_B_RMS_M = 1.1396034846073686  # fcstack case B --json (paper gains), pinned in tests/test_cases.py


def fcstack(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "fcstack", *args], capture_output=True, text=True, timeout=timeout)


def case_b(scenario: str, gains: str = "tracking") -> dict:
    r = fcstack("case", "B", "--gains", gains, "--scenario", scenario, "--json", "--no-log")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_tracking_set_loads_by_name_and_turns_the_feedforward_on():
    g = load_gains("tracking")
    assert g.name == "tracking" and g.analytic_reference_derivatives
    assert load_gains("paper") == load_gains()


@pytest.mark.parametrize("scenario", ["case-b-clean", "circle"])
def test_tracking_set_follows_spiral_and_circle_within_5_mm(scenario):
    d = case_b(scenario)
    assert not d["diverged"]
    assert d["pos_err_rms_m"] < 5e-3
    assert d["pos_err_max_m"] < 2e-2
    assert d["saturated_steps"] == 0


@pytest.mark.long
def test_tracking_set_on_case_b_beats_the_paper_gains_without_saturating():
    d = case_b("case-b")
    assert not d["diverged"]
    assert d["pos_err_rms_m"] <= PAPER_CASE_B_RMS_M
    assert d["saturated_steps"] < 0.01 * 25001


@pytest.mark.long
def test_tracking_set_with_navigation_noise_does_not_saturate():
    """Navigation noise (2 m horizontal, 30 s correlation) is followed by any position loop: the error against the
    true path is the noise's, so the bound is the paper gains' own figure on the same noisy flight."""
    d, paper = case_b("case-b-noise"), case_b("case-b-noise", "paper")
    assert not d["diverged"]
    assert d["saturated_steps"] < 0.01 * 25001
    assert d["pos_err_rms_m"] <= paper["pos_err_rms_m"]


@pytest.mark.parametrize("name", ["paper", "tracking"])
def test_gains_check_prints_the_table_and_passes_the_shipped_sets(name):
    r = fcstack("gains", "check", name, "--scenario", "case-b")
    assert r.returncode == 0, r.stderr
    assert "verdict: stable" in r.stdout
    assert "delay margin" in r.stdout and "x/pitch  rate" in r.stdout


def test_gains_check_refuses_an_unstable_set_with_status_1(tmp_path):
    from importlib import resources

    text = resources.files("fcstack.data").joinpath("gains.toml").read_text()
    assert "wn_rad_s = [4.8, 4.8, 4.8]" in text
    f = tmp_path / "hot.toml"
    f.write_text(text.replace("wn_rad_s = [4.8, 4.8, 4.8]", "wn_rad_s = [40.0, 40.0, 40.0]"))
    r = fcstack("gains", "check", str(f), "--json")
    assert r.returncode == 1
    d = json.loads(r.stdout)
    assert d["stable"] is False and any(not c["stable"] for c in d["chains"])


def test_gains_check_bad_file_is_status_2(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("structure = 3\n")
    r = fcstack("gains", "check", str(f))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "bad.toml" in r.stderr
