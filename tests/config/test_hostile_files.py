"""Hostile and careless parameter files: one line naming the file and the key, exit status 2, never a
traceback, a hang, or a value that is flown."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest

from fcstack.config import ConfigError, load_gains, load_scenario, load_trajectory, load_vehicle
from fcstack.config.signing_key import load_key

ROOT = Path(__file__).resolve().parents[2]
DATA = resources.files("fcstack.data")
VEHICLE = DATA.joinpath("vehicle.toml").read_text()
HOVER = DATA.joinpath("scenarios/hover.toml").read_text()


def edited(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new)


@pytest.mark.parametrize(("old", "new", "key"), [
    ("omega_max_rad_s = 1000.0", "omega_max_rad_s = 1e300", "rotor.omega_max_rad_s"),
    ("mass_kg = 2.605", "mass_kg = 1e-300", "mass_kg"),
    ("mass_kg = 2.605", "mass_kg = 99999999999999999999999999999999999999999999999999", "mass_kg"),
    ("jxx = 4.88e-2", "jxx = 1e30", "inertia_kg_m2.jxx"),
    ("motor_wn_rad_s = 30.0", "motor_wn_rad_s = 1e-30", "rotor.motor_wn_rad_s"),
    ("rate_rad_s = 35.0", "rate_rad_s = 0.0", "navigation_limits.rate_rad_s"),
])
def test_vehicle_values_outside_physics_are_refused(tmp_path, old, new, key):
    p = tmp_path / "v.toml"
    p.write_text(edited(VEHICLE, old, new))
    with pytest.raises(ConfigError, match=re.escape(f"{p}: {key}: ")):
        load_vehicle(p)


@pytest.mark.parametrize(("extra", "key"), [
    ("[initial]\npos_ned_m = [1e300, 0.0, 0.0]\n", "initial.pos_ned_m"),
    ("[initial]\nomega_body_rad_s = [0.0, 1e300, 0.0]\n", "initial.omega_body_rad_s"),
    ("[rates]\ncontrol_hz = 250\nphysics_hz = 1000000000\n", "rates.physics_hz"),
    ("[noise]\nenabled = true\nhorizontal_m = 1e300\n", "noise.horizontal_m"),
    ('[[pulse]]\nkind = "force_earth"\nvalue = [1e300, 0.0, 0.0]\nstart_s = 1.0\nduration_s = 1.0\n', "pulse[0].value"),
])
def test_scenario_values_outside_physics_are_refused(tmp_path, extra, key):
    p = tmp_path / "s.toml"
    p.write_text(HOVER + "\n" + extra)
    with pytest.raises(ConfigError, match=re.escape(f"{p}: {key}: ")):
        load_scenario(p)


@pytest.mark.parametrize(("body", "key"), [
    ('kind = "spiral"\nradius_m = 1e308\n', "trajectory.radius_m"),
    ('kind = "hover"\npos_ned_m = [1e30, 0.0, 0.0]\n', "trajectory.pos_ned_m"),
    ('kind = "spiral"\nramp_s = 1e-300\n', "trajectory.ramp_s"),
])
def test_trajectory_values_outside_physics_are_refused(tmp_path, body, key):
    p = tmp_path / "t.toml"
    p.write_text("[trajectory]\n" + body)
    with pytest.raises(ConfigError, match=re.escape(f"{p}: {key}: ")):
        load_trajectory(str(p))


def test_deeply_nested_toml_is_a_config_error(tmp_path):
    p = tmp_path / "deep.toml"
    p.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_gains(p)


@pytest.mark.parametrize("loader", [load_vehicle, load_gains, load_scenario, load_key])
def test_devices_fifos_and_folders_are_refused_without_reading(tmp_path, loader):
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    for path in (Path("/dev/zero"), fifo, tmp_path):
        with pytest.raises(ConfigError, match="not a regular file"):
            loader(path)


def test_oversized_and_binary_files_are_refused(tmp_path):
    big, binary = tmp_path / "big.toml", tmp_path / "bin.toml"
    big.write_text("# " + "x" * (1 << 20) + "\n")
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigError, match="larger than"):
        load_vehicle(big)
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_vehicle(binary)


@pytest.mark.process
def test_the_cli_answers_a_hostile_file_with_one_line_and_exit_2(tmp_path):
    p = tmp_path / "v.toml"
    p.write_text(edited(VEHICLE, "omega_max_rad_s = 1000.0", "omega_max_rad_s = 1e300"))
    fifo = tmp_path / "gains.toml"
    os.mkfifo(fifo)
    for args in (["--vehicle", str(p)], ["--gains", str(fifo)]):
        run = subprocess.run([sys.executable, "-m", "fcstack", "case", "B", "--no-log", *args], cwd=ROOT,
                             capture_output=True, text=True, timeout=60)
        assert run.returncode == 2, run.stderr
        assert run.stderr.count("\n") == 1 and run.stderr.startswith("fcstack: error: ")
