"""``log info``: the summary dict and its text; default log paths; parameter records."""

from __future__ import annotations

import platform
import re

import numpy as np
import pytest

from fcstack.logs import (
    TIME_BASE_LOCKSTEP,
    FlightLogWriter,
    LogError,
    default_log_path,
    format_info,
    log_info,
    params_metadata,
    read_log,
)
from fcstack.logs.schema import FORMAT_VERSION

NAV = {
    "time_boot_ms": 0,
    "pos_ned_m": [0.0, 0.0, -10.0],
    "vel_ned_m_s": [0.0, 0.0, 0.0],
    "q_body_to_ned": [1.0, 0.0, 0.0, 0.0],
    "omega_body_rad_s": [0.0, 0.0, 0.0],
}


def _flight(path, *, close=True):
    metadata = {
        "vehicle": params_metadata(
            "paper-quadrotor", {"mass_kg": 2.605, "rotor": {"omega_max_rad_s": 1000.0}}
        ),
        "gains": params_metadata(
            "paper-table-1-2", {"structure": "improved", "attitude": {"zeta": [1.414] * 3}}
        ),
        "scenario": params_metadata("case-a", {"duration_s": 2.0}),
        "fcstack": {"kind": "fly"},
    }
    w = FlightLogWriter(
        path,
        metadata,
        {"vehicle.toml": b"mass_kg = 2.605\n"},
        time_base=TIME_BASE_LOCKSTEP,
        command_line="fcstack fly --scenario case-a",
    )
    t0 = 5_000_000_000  # log time need not start at 0
    w.event(t0, "arm", "armed", ack="MAV_RESULT_ACCEPTED")
    for i in range(501):
        t = t0 + i * 4_000_000
        w.write("/nav", t, {**NAV, "time_boot_ms": i * 4})
        w.write("/motor_cmd", t, {"time_boot_ms": i * 4, "omega_rad_s": [600.0] * 4, "saturated": False})
        if i % 5 == 0:
            w.write("/motor_rpm", t, {"index": (i // 5) % 4, "rpm": 5729.6, "omega_rad_s": 600.0})
    w.event(t0 + 1_000_000_000, "rejected", "command rejected", reason="negative speed")
    w.event(t0 + 1_500_000_000, "watchdog", "no navigation sample for 100 ms")
    w.event(t0 + 2_000_000_000, "disarm", "disarmed")
    if close:
        w.close()
    return w


def test_info_of_a_complete_flight(tmp_path):
    _flight(tmp_path / "f.mcap")
    d = log_info(tmp_path / "f.mcap")
    assert d["complete"] is True and d["truncation"] == ""
    assert d["duration_s"] == pytest.approx(2.0)
    assert d["start_time_s"] == pytest.approx(5.0)
    assert d["time_base"] == TIME_BASE_LOCKSTEP
    assert d["command_line"] == "fcstack fly --scenario case-a"
    assert d["flown_on"] == f"{platform.platform()} Python {platform.python_version()}"
    assert d["version"] and d["format_version"] == str(FORMAT_VERSION) and d["extra"] == {"kind": "fly"}
    assert d["channels"]["/nav"]["count"] == 501 and d["channels"]["/nav"]["encoding"] == "protobuf"
    assert d["channels"]["/motor_rpm"]["count"] == 101
    assert "/mavlink/rx" not in d["channels"]  # a channel is recorded with its first message
    assert d["channels"]["/nav"]["rate_hz"] == pytest.approx(250.0)
    assert d["channels"]["/motor_rpm"]["rate_hz"] == pytest.approx(50.0)
    assert d["channels"]["/events"]["rate_hz"] is None
    assert d["channels"]["/events"]["count"] == 4
    assert d["vehicle"]["name"] == "paper-quadrotor" and d["vehicle"]["rotor.omega_max_rad_s"] == "1000.0"
    assert d["gains"]["name"] == "paper-table-1-2" and d["gains"]["attitude.zeta"] == "[1.414, 1.414, 1.414]"
    assert d["scenario"]["name"] == "case-a"
    assert d["attachments"] == {"vehicle.toml": 16}
    assert [(e["kind"], round(e["t_s"], 3)) for e in d["events"]] == [
        ("arm", 0.0),
        ("rejected", 1.0),
        ("watchdog", 1.5),
        ("disarm", 2.0),
    ]
    assert d["events"][1]["fields"] == {"reason": "negative speed"}

    text = format_info(d)
    assert "state      complete" in text
    assert f"time base  {TIME_BASE_LOCKSTEP}" in text
    assert re.search(r"/nav\s+501\s+250\.\d Hz", text)
    assert "vehicle    paper-quadrotor" in text and "gains      paper-table-1-2" in text
    assert "rejected command rejected  [reason=negative speed]" in text
    assert "command    fcstack fly --scenario case-a" in text


def test_info_of_a_cut_flight_says_incomplete(tmp_path):
    _flight(tmp_path / "f.mcap")
    data = (tmp_path / "f.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) * 2 // 3])
    d = log_info(tmp_path / "cut.mcap")
    assert d["complete"] is False and d["truncation"]
    assert d["vehicle"]["name"] == "paper-quadrotor"
    assert "state      INCOMPLETE: " in format_info(d)


def test_info_of_an_empty_log(tmp_path):
    FlightLogWriter(tmp_path / "e.mcap", time_base=TIME_BASE_LOCKSTEP).close()
    d = log_info(tmp_path / "e.mcap")
    assert d["complete"] and d["duration_s"] == 0.0 and d["events"] == []
    assert all(c["count"] == 0 for c in d["channels"].values())
    assert "vehicle    (none)" in format_info(d)


def test_default_log_path_never_reuses_a_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    first = default_log_path("fly")
    assert first.parent.name == "flights" and first.parent.is_dir()
    assert re.fullmatch(r"\d{8}-\d{6}-fly\.mcap", first.name)
    FlightLogWriter(first, time_base=TIME_BASE_LOCKSTEP).close()
    second = default_log_path("fly")
    assert second != first and not second.exists()
    with pytest.raises(LogError, match="log kind"):
        default_log_path("../escape")


def test_params_metadata_flattens_tables():
    record = params_metadata("v", {"a": 1, "b": {"c": [1.0, 2.0], "d": {"e": True}}, "s": "text"})
    assert record == {"name": "v", "a": "1", "b.c": "[1.0, 2.0]", "b.d.e": "true", "s": "text"}


def test_float_digits_shortens_numbers_and_keeps_float32_exact(tmp_path):
    value32 = float(np.float32(0.1))
    with FlightLogWriter(tmp_path / "r.mcap", time_base=TIME_BASE_LOCKSTEP, float_digits=9) as w:
        w.write(
            "/link", 1, {"x": 0.12345678912345, "y32": value32, "n": float("nan"), "v": np.array([1 / 3])}
        )
    data = read_log(tmp_path / "r.mcap").topic("/link")[0].data
    assert data["x"] == 0.123456789 and data["n"] is None and data["v"] == [0.333333333]
    assert np.float32(data["y32"]) == np.float32(0.1)
