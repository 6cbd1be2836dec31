"""Parameter files: the built-in ones load; every bad value is a ConfigError naming the file and the key."""

from __future__ import annotations

import math
import re
from importlib import resources

import pytest

from fcstack.config import (
    SCENARIO_NAMES,
    ConfigError,
    load_gains,
    load_scenario,
    load_trajectory,
    load_vehicle,
)


def builtin(name: str) -> str:
    return resources.files("fcstack.data").joinpath(name).read_text()


def edited(text: str, pattern: str, replacement: str) -> str:
    out, n = re.subn(pattern, replacement, text, count=1, flags=re.MULTILINE)
    assert n == 1, pattern
    return out


def write(tmp_path, name: str, text: str):
    p = tmp_path / name
    p.write_text(text)
    return p


def expect_error(loader, path, *fragments: str) -> str:
    with pytest.raises(ConfigError) as info:
        loader(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert str(path) in msg, msg
    for f in fragments:
        assert f in msg, msg
    return msg


# --- built-in files -----------------------------------------------------------------------------------


def test_built_in_vehicle_is_the_paper_quadrotor():
    v = load_vehicle()
    assert (v.mass_kg, v.gravity_m_s2, v.jxx, v.jyy, v.jzz, v.jxz) == (2.605, 9.8, 4.88e-2, 4.87e-2, 8.33e-2, 0.0)
    assert (v.kt, v.kd, v.diagonal_m, v.rotor_inertia_kg_m2) == (2.63e-5, 8.02e-7, 0.67, 2.289555e-5)
    assert (v.omega_max_rad_s, v.motor_zeta, v.motor_wn_rad_s, v.cdv) == (1000.0, 0.707, 30.0, 0.01)
    assert v.hover_omega_rad_s == pytest.approx(492.6166, abs=5e-5)
    assert "paper-quadrotor" in v.source_text


def test_built_in_gains_are_tables_1_and_2():
    g = load_gains()
    assert g.structure == "improved"
    assert g.position_outer.wn_rad_s == (0.05, 0.05, 0.05) and g.position_outer.zeta == (1.414, 1.414, 2.0)
    assert g.position_inner.wn_rad_s == (0.2, 0.2, 0.2) and g.position_inner.zeta == (1.414, 1.414, 2.0)
    assert g.attitude_outer.wn_rad_s == (0.8, 0.8, 0.8) and g.attitude_outer.zeta == (1.414,) * 3
    assert g.attitude_inner.wn_rad_s == (4.8, 4.8, 4.8) and g.attitude_inner.zeta == (1.414,) * 3
    assert g.attitude_inner.alpha1 == pytest.approx((23.04,) * 3, rel=1e-15)
    assert g.attitude_inner.alpha2 == pytest.approx((2 * 1.414 * 4.8,) * 3, rel=1e-15)
    assert (g.heading_min_speed_m_s, g.analytic_reference_derivatives) == (0.05, False)


@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_built_in_scenarios_load(name):
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.physics_hz % sc.control_hz == 0
    assert sc.substeps * sc.control_hz == sc.physics_hz
    assert sc.control_period_s == 1.0 / sc.control_hz


def test_case_b_has_table_3_delays_and_the_pulses():
    sc = load_scenario("case-b")
    assert (sc.delay_position_s, sc.delay_velocity_s, sc.delay_attitude_s, sc.delay_rate_s) == (0.5, 0.2, 0.1, 0.02)
    assert [p.kind for p in sc.pulses] == ["force_earth", "moment_body"]
    assert sc.trajectory.kind == "spiral" and sc.trajectory.params["radius_m"] == 10.6


def test_default_scenario_is_hover_and_a_file_path_loads(tmp_path):
    assert load_scenario().name == "hover"
    p = write(tmp_path, "mine.toml", builtin("scenarios/hover.toml").replace('name = "hover"\n', ""))
    assert load_scenario(p).name == "mine"  # the name defaults to the file's stem


def test_trajectory_by_name_and_file(tmp_path):
    assert load_trajectory("spiral").params["radius_m"] == 10.6
    assert load_trajectory("hover").params["pos_ned_m"] == (0.0, 0.0, 0.0)
    p = write(tmp_path, "t.toml", '[trajectory]\nkind = "spiral"\nradius_m = 3.0\n')
    assert load_trajectory(str(p)).params == {"radius_m": 3.0, "rate_rad_s": 0.25, "climb_m_s": 0.2, "ramp_s": 10.0}
    bad = write(tmp_path, "t2.toml", '[trajectory]\nkind = "spiral"\nradius_m = -3.0\n')
    expect_error(load_trajectory, str(bad), "trajectory.radius_m")


# --- vehicle errors -----------------------------------------------------------------------------------

VEHICLE_BAD = [
    ("mass_kg", r"^mass_kg = .*$", "mass_kg = 0.0", "mass_kg"),
    ("negative mass", r"^mass_kg = .*$", "mass_kg = -2.6", "mass_kg"),
    ("jxx", r"^jxx = .*$", "jxx = 0.0", "inertia_kg_m2.jxx"),
    ("jyy", r"^jyy = .*$", "jyy = -4.87e-2", "inertia_kg_m2.jyy"),
    ("jzz", r"^jzz = .*$", "jzz = 0", "inertia_kg_m2.jzz"),
    ("kt", r"^kt_n_s2 = .*$", "kt_n_s2 = 0.0", "rotor.kt_n_s2"),
    ("motor zeta", r"^motor_zeta = .*$", "motor_zeta = 0.0", "rotor.motor_zeta"),
    ("rotor inertia", r"^inertia_kg_m2 = .*$", "inertia_kg_m2 = -1e-5", "rotor.inertia_kg_m2"),
    ("drag", r"^cdv_n_s2_m2 = .*$", "cdv_n_s2_m2 = -0.01", "drag.cdv_n_s2_m2"),
    ("nan", r"^mass_kg = .*$", "mass_kg = nan", "mass_kg"),
    ("string", r"^mass_kg = .*$", 'mass_kg = "heavy"', "mass_kg"),
    ("bool", r"^jxx = .*$", "jxx = true", "inertia_kg_m2.jxx"),
    ("unknown top key", r"^mass_kg = ", "colour = 1\nmass_kg = ", "unknown key colour"),
    ("unknown nested key", r"^jxx = ", "jxy = 0.0\njxx = ", "unknown key inertia_kg_m2.jxy"),
    ("missing key", r"^gravity_m_s2 = .*$", "", "missing key gravity_m_s2"),
    ("missing nested key", r"^kd_n_m_s2 = .*$", "", "missing key rotor.kd_n_m_s2"),
    ("missing table", r"^\[drag\]$", "[dragg]", "missing key drag"),
    ("indefinite inertia", r"^jxz = .*$", "jxz = 0.07", "inertia_kg_m2"),
    ("cannot hover", r"^omega_max_rad_s = .*$", "omega_max_rad_s = 400.0", "rotor.omega_max_rad_s"),
]


@pytest.mark.parametrize("label, pattern, replacement, key", VEHICLE_BAD, ids=[b[0] for b in VEHICLE_BAD])
def test_bad_vehicle_file_names_file_and_key(tmp_path, label, pattern, replacement, key):
    p = write(tmp_path, "vehicle.toml", edited(builtin("vehicle.toml"), pattern, replacement))
    expect_error(load_vehicle, p, key)


def test_vehicle_file_problems(tmp_path):
    expect_error(load_vehicle, tmp_path / "absent.toml", "no such file")
    expect_error(load_vehicle, write(tmp_path, "broken.toml", "mass_kg = = 2\n"), "not valid TOML")
    expect_error(load_vehicle, write(tmp_path, "empty.toml", ""), "missing key")


def test_the_edited_vehicle_file_is_otherwise_valid(tmp_path):
    """The error cases above start from a file that loads: the error is the edit's."""
    v = load_vehicle(write(tmp_path, "ok.toml", edited(builtin("vehicle.toml"), r"^mass_kg = .*$", "mass_kg = 2.0")))
    assert v.mass_kg == 2.0


# --- gains errors -------------------------------------------------------------------------------------

GAINS_BAD = [
    ("zeta zero", r"^zeta = \[1.414, 1.414, 2.0\]$", "zeta = [1.414, 0.0, 2.0]", "position.outer.zeta"),
    ("zeta negative", r"^zeta = \[1.414, 1.414, 1.414\]$", "zeta = [-1.0, 1.414, 1.414]", "attitude.outer.zeta"),
    ("wn zero", r"^wn_rad_s = \[4.8, 4.8, 4.8\]$", "wn_rad_s = [4.8, 0, 4.8]", "attitude.inner.wn_rad_s"),
    ("two entries", r"^wn_rad_s = \[0.8, 0.8, 0.8\]$", "wn_rad_s = [0.8, 0.8]", "attitude.outer.wn_rad_s"),
    ("diff zeta", r"^zeta = 0.7$", "zeta = 0.0", "differentiator.zeta"),
    ("diff wn", r"^rate_wn_rad_s = .*$", "rate_wn_rad_s = -40.0", "differentiator.rate_wn_rad_s"),
    ("structure", r'^structure = "improved"$', 'structure = "better"', "structure"),
    ("unknown key", r"^\[differentiator\]$", "[differentiator]\norder = 2", "unknown key differentiator.order"),
    ("unknown loop key", r"^wn_rad_s = \[0.2, 0.2, 0.2\]$", "wn_rad_s = [0.2, 0.2, 0.2]\nki = 1",
     "unknown key position.inner.ki"),
    ("missing key", r"^velocity_wn_rad_s = .*$", "", "missing key differentiator.velocity_wn_rad_s"),
    ("missing loop", r"^\[position.inner\]$", "[position.inn]", "missing key position.inner"),
    ("option type", r"^heading_min_speed_m_s = .*$", 'heading_min_speed_m_s = "slow"', "options.heading_min_speed_m_s"),
]


@pytest.mark.parametrize("label, pattern, replacement, key", GAINS_BAD, ids=[b[0] for b in GAINS_BAD])
def test_bad_gains_file_names_file_and_key(tmp_path, label, pattern, replacement, key):
    p = write(tmp_path, "gains.toml", edited(builtin("gains.toml"), pattern, replacement))
    expect_error(load_gains, p, key)


# --- scenario errors ----------------------------------------------------------------------------------

HOVER = builtin("scenarios/hover.toml")


@pytest.mark.parametrize("control_hz, physics_hz, fragment", [
    (300, 1000, "does not divide"),
    (250, 900, "does not divide"),
    (400, 800, "milliseconds"),
    (0, 1000, "must be > 0"),
])
def test_control_rate_must_divide_physics_rate(tmp_path, control_hz, physics_hz, fragment):
    p = write(tmp_path, "s.toml", HOVER + f"\n[rates]\ncontrol_hz = {control_hz}\nphysics_hz = {physics_hz}\n")
    expect_error(load_scenario, p, "rates.control_hz", fragment)


def test_rates_that_divide_load(tmp_path):
    sc = load_scenario(write(tmp_path, "s.toml", HOVER + "\n[rates]\ncontrol_hz = 500\nphysics_hz = 2000\n"))
    assert (sc.control_hz, sc.physics_hz, sc.substeps) == (500, 2000, 4)


SCENARIO_BAD = [
    ("duration", "duration_s = 20.0", "duration_s = 0.0", "duration_s"),
    ("unknown key", 'mode = "position"', 'mode = "position"\nwind = 3', "unknown key wind"),
    ("mode", 'mode = "position"', 'mode = "acro"', "mode"),
    ("missing trajectory", '[trajectory]\nkind = "hover"', "", "missing key trajectory"),
    ("trajectory kind", 'kind = "hover"', 'kind = "loop"', "trajectory.kind"),
    ("attitude needs pitch-sine", 'mode = "position"', 'mode = "attitude"', "trajectory"),
    ("negative delay", 'kind = "hover"', 'kind = "hover"\n[delays_s]\nposition = -0.1', "delays_s.position"),
    ("noise sigma", 'kind = "hover"', 'kind = "hover"\n[noise]\nvertical_m = -1.0', "noise.vertical_m"),
    ("unknown noise key", 'kind = "hover"', 'kind = "hover"\n[noise]\nbias = 1.0', "unknown key noise.bias"),
    ("pulse kind", 'kind = "hover"',
     'kind = "hover"\n[[pulse]]\nkind = "torque"\nvalue = [1.0, 0.0, 0.0]\nstart_s = 1.0\nduration_s = 1.0',
     "pulse[0].kind"),
    ("pulse duration", 'kind = "hover"',
     'kind = "hover"\n[[pulse]]\nkind = "force_earth"\nvalue = [1.0, 0.0, 0.0]\nstart_s = 1.0\nduration_s = 0.0',
     "pulse[0].duration_s"),
    ("initial motors", 'kind = "hover"', 'kind = "hover"\n[initial]\nmotors = "fast"', "initial.motors"),
]


@pytest.mark.parametrize("label, old, new, key", SCENARIO_BAD, ids=[b[0] for b in SCENARIO_BAD])
def test_bad_scenario_names_file_and_key(tmp_path, label, old, new, key):
    assert old in HOVER
    p = write(tmp_path, "s.toml", HOVER.replace(old, new, 1))
    expect_error(load_scenario, p, key)


def test_unknown_scenario_name():
    with pytest.raises(ConfigError, match="unknown scenario 'nowhere'"):
        load_scenario("nowhere")


def test_noise_defaults_are_the_section_4_2_accuracies(tmp_path):
    sc = load_scenario(write(tmp_path, "s.toml", HOVER + "\n[noise]\nenabled = true\nseed = 7\n"))
    n = sc.noise
    assert (n.enabled, n.seed, n.horizontal_m, n.vertical_m, n.velocity_m_s) == (True, 7, 2.0, 0.8, 0.1)
    assert n.roll_pitch_rad == math.radians(0.5) and n.yaw_rad == math.radians(1.0)
