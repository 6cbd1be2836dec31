"""The command line as a user meets it: JSON output, one-line errors with exit status 2."""

import json
import subprocess
import sys

import pytest


def fcstack(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "fcstack", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_case_a_json_is_one_object_with_the_documented_keys(tmp_path):
    r = fcstack("case", "A", "--json", "--log", str(tmp_path / "a.mcap"))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["case"] == "A"
    assert set(d["quaternion"]) >= {"xi_final", "xi_max_10_20", "pitch_err_max_deg_10_20", "motor_max_rad_s",
                                    "saturated_steps", "diverged"}
    assert set(d["euler"]) >= {"diverged", "diverged_at_s", "xi_max_5_20"}
    assert len(d["logs"]) == 2


BAD = {
    "mass": ("vehicle", "mass_kg = 2.605", "mass_kg = 0.0", "mass_kg"),
    "inertia": ("vehicle", "jyy = 4.87e-2", "jyy = -1.0", "jyy"),
    "zeta": ("gains", "zeta = [1.414, 1.414, 2.0]", "zeta = [1.414, 0.0, 2.0]", "zeta"),
    "unknown": ("gains", 'structure = "improved"', 'structure = "improved"\nspeed = 3', "speed"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_parameter_file_is_a_one_line_error_with_status_2(tmp_path, name):
    from importlib import resources

    kind, old, new, key = BAD[name]
    text = resources.files("fcstack.data").joinpath(f"{kind}.toml").read_text()
    assert old in text
    f = tmp_path / f"{kind}.toml"
    f.write_text(text.replace(old, new, 1))
    r = fcstack("case", "A", "--no-log", f"--{kind}", str(f))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and str(f) in lines[0], r.stderr


def test_rate_that_does_not_divide_the_physics_rate(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('duration_s = 1.0\n[rates]\ncontrol_hz = 300\nphysics_hz = 1000\n[trajectory]\nkind = "hover"\n')
    r = fcstack("case", "B", "--no-log", "--scenario", str(f))
    assert r.returncode == 2
    assert "control_hz" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_unknown_scenario_name():
    r = fcstack("case", "B", "--no-log", "--scenario", "nope")
    assert r.returncode == 2 and "unknown scenario" in r.stderr


def test_log_commands_reject_a_file_that_is_not_mcap(tmp_path):
    f = tmp_path / "x.mcap"
    f.write_text("hello")
    for cmd in (("log", "info", str(f)), ("replay", str(f)), ("plot", str(f), "-o", str(tmp_path / "p"))):
        r = fcstack(*cmd)
        assert r.returncode == 2, (cmd, r.stderr)
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_help_explains_every_command():
    for cmd in ("case", "sitl", "fly", "demo", "bench", "replay", "plot", "board", "campaign", "firmware"):
        r = fcstack(cmd, "--help")
        assert r.returncode == 0 and "usage: fcstack" in r.stdout, cmd


def test_board_firmware_options_are_one_line_errors(tmp_path):
    elf = str(tmp_path / "missing.elf")
    for args, why in ((("board", "--firmware", elf), "--firmware needs --qemu"),
                      (("board", "--qemu", "--firmware", elf), "no such file")):
        r = fcstack(*args, "--no-log")
        assert r.returncode == 2 and why in r.stderr, (args, r.stderr)
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_case_a_writes_its_figures(tmp_path):
    r = fcstack("case", "A", "--no-log", "--json", "--plots", str(tmp_path / "figs"))
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert names == ["fig04-euler-failed.png", "fig05-quaternion.png", "fig06-euler.png", "fig07-rates.png",
                     "fig08-motors.png", "fig09-xi.png"]
    assert len(json.loads(r.stdout)["plots"]) == 6


@pytest.mark.long
def test_bench_quick_reports_every_figure():
    r = fcstack("bench", "--quick", "--json", timeout=300)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    for key in ("controller_step", "setpoint", "encode_nav_sample", "decode_nav_sample", "encode_command", "decode_command",
                "lockstep", "lockstep_logged", "logging_overhead", "real_time", "machine", "targets"):
        assert key in d, key
    assert d["lockstep"]["ok"] and d["lockstep_logged"]["ok"]
    # A real-time flight at normal priority on a busy machine may lose its timing (the bench says so, with
    # the reason); it must never fail for anything else.
    for section in ("real_time", "real_time_logged"):
        rt = d[section]
        assert rt["ok"] is (not rt["failures"]) and rt["latency_us"]["n"] > 0
        for reason in rt["failures"]:
            assert "navigation lost" in reason or "watchdog" in reason, reason
    # Speed is what the bench measures, not what a test asserts: the figures exist and are positive.
    assert d["controller_step"]["median_us"] > 0 and d["lockstep"]["real_time_factor"] > 0
    c = d["campaign"]
    assert set(c["vehicle_s_per_s_per_core"]) == {"1", "64", "512", "2048"} and c["scalar_vehicle_s_per_s"] > 0
    sc = c["scaling"]
    assert sc["speedup_2_vs_1_workers"] > 0 and len(sc["speedup_per_round"]) == sc["rounds"] == 2
    # every worker runs one thread, with the numeric libraries held to one thread too
    assert sc["threads_per_worker"] == [1] and set(sc["worker_threads"]["env"].values()) == {"1"}
