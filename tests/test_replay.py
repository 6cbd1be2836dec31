"""Replay reproduces a logged run exactly with the logged configuration, and shows a what-if otherwise."""

import math
import platform

import pytest

import fcstack.control.feedforward
import fcstack.control.position
import fcstack.core.quat
import fcstack.replay
from fcstack.app.caselog import CaseLogs
from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.logs import LogError
from fcstack.replay import PLATFORM_NOTE, format_replay, replay
from fcstack.sim.cases import run_case


@pytest.fixture(scope="module")
def case_b_log(tmp_path_factory):
    vehicle, gains = load_vehicle(), load_gains()
    sc = load_scenario("case-b")
    path = tmp_path_factory.mktemp("logs") / "b.mcap"
    logs = CaseLogs(str(path), "B", vehicle, gains, sc.source_text, sc.control_hz, sc.mode, sc.trajectory)
    from fcstack.sim.run import run_scenario

    rec = logs.recorder("B", "quaternion", "improved")
    result = run_scenario(vehicle, gains, sc, duration_s=25.0, recorder=rec)  # through the first pulse
    logs.close()
    return path, result


def test_replay_with_logged_configuration_is_exact(case_b_log):
    path, result = case_b_log
    r = replay(path)
    assert r["complete"]
    assert r["samples"] == r["compared"] == len(result.commands)
    assert r["max_abs_diff_rad_s"] == 0.0
    assert r["flown_on"] == r["replayed_on"] == f"{platform.platform()} Python {platform.python_version()}"
    assert "flown on" not in format_replay(r)  # nothing to explain


class _OtherLibm:
    """The math module as another C library might round it: sin, cos and atan2 one ulp up for every
    argument whose last mantissa bit is set (about half the calls; musl and glibc differ in 3-19 %)."""

    def __getattr__(self, name):
        return getattr(math, name)

    @staticmethod
    def _nudge(x, y):
        return math.nextafter(y, math.inf) if math.frexp(x)[0] * 2**53 % 2 else y

    def sin(self, x):
        return self._nudge(x, math.sin(x))

    def cos(self, x):
        return self._nudge(x, math.cos(x))

    def atan2(self, y, x):
        return self._nudge(y, math.atan2(y, x))


def test_a_math_library_one_ulp_apart_differs_in_the_last_bits_and_the_replay_says_where_it_was_flown(
        case_b_log, monkeypatch):
    path, _ = case_b_log
    for module in (fcstack.control.position, fcstack.control.feedforward, fcstack.core.quat):
        monkeypatch.setattr(module, "math", _OtherLibm())
    monkeypatch.setattr(fcstack.replay, "this_platform", lambda: "Linux-6.6-aarch64-with-musl Python 3.11.9")
    r = replay(path)
    assert 0.0 < r["max_abs_diff_rad_s"] < 1e-9  # the last bits, against motor speeds of about 500 rad/s
    assert r["as_logged"]
    text = format_replay(r)
    assert f"flown on    {platform.platform()}" in text
    assert "replayed on Linux-6.6-aarch64-with-musl" in text
    assert PLATFORM_NOTE in text


def test_what_if_traditional_differs_and_is_written(case_b_log, tmp_path):
    path, _ = case_b_log
    out = tmp_path / "whatif.mcap"
    r = replay(path, structure="traditional", out_path=out)
    assert r["structure"] == "traditional"
    assert r["max_abs_diff_rad_s"] > 0.01
    again = replay(out)
    assert again["max_abs_diff_rad_s"] == 0.0 and again["structure"] == "traditional"


def test_what_if_other_gains(case_b_log, tmp_path):
    from importlib import resources

    text = resources.files("fcstack.data").joinpath("gains.toml").read_text()
    g = tmp_path / "g.toml"
    g.write_text(text.replace("wn_rad_s = [4.8, 4.8, 4.8]", "wn_rad_s = [6.0, 6.0, 6.0]"))
    r = replay(case_b_log[0], gains_path=g)
    assert r["max_abs_diff_rad_s"] > 0.0 and r["gains"] == str(g)


def test_case_a_logs_replay_exactly(tmp_path):
    vehicle, gains = load_vehicle(), load_gains()
    sc = load_scenario("case-a")
    logs = CaseLogs(str(tmp_path / "a.mcap"), "A", vehicle, gains, sc.source_text, sc.control_hz, sc.mode,
                    sc.trajectory)
    run_case("A", vehicle, gains, sc, logs.recorder)
    logs.close()
    assert len(logs.paths) == 2
    for p in logs.paths:
        assert replay(p)["max_abs_diff_rad_s"] == 0.0


def test_replay_of_a_log_without_run_metadata_is_a_clear_error(tmp_path):
    from fcstack.logs import FlightLogWriter

    p = tmp_path / "bare.mcap"
    FlightLogWriter(p, {}, {}, time_base="real time: monotonic clock").close()
    with pytest.raises(LogError, match="run"):
        replay(p)


def test_a_partial_gains_file_overrides_only_what_it_names_and_its_structure_counts(case_b_log, tmp_path):
    path, _ = case_b_log
    same = tmp_path / "same.toml"
    same.write_text("[attitude.inner]\nwn_rad_s = [4.8, 4.8, 4.8]\n")  # the logged value
    assert replay(path, str(same))["max_abs_diff_rad_s"] == 0.0
    faster = tmp_path / "faster.toml"
    faster.write_text('structure = "traditional"\n[attitude.inner]\nwn_rad_s = [6.0, 6.0, 6.0]\n')
    out = tmp_path / "whatif.mcap"
    r = replay(path, str(faster), out_path=out)
    assert r["structure"] == "traditional" and r["max_abs_diff_rad_s"] > 0.01
    again = replay(out)  # the merged set went into the new log: it replays itself exactly
    assert again["max_abs_diff_rad_s"] == 0.0 and again["structure"] == "traditional"
