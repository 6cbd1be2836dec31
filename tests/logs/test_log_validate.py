"""The per-topic record checks accept what the writer writes (protobuf leaves unset fields out, JSON holds
null) and refuse wrong content in one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from fcstack.app.caselog import CaseLogs
from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.logs import LogError, read_log
from fcstack.logs.validate import check_record
from fcstack.sim.run import run_scenario

DATA = Path(__file__).resolve().parents[1] / "data" / "logs"


def _check_all(path) -> int:
    log = read_log(path)
    n = 0
    for topic, records in log.messages.items():
        for r in records:
            check_record(path, topic, r.data)
            n += 1
    return n


def test_a_new_case_log_and_logs_of_formats_1_to_3_pass(tmp_path):
    vehicle, gains, sc = load_vehicle(), load_gains("tracking"), load_scenario("case-b")
    logs = CaseLogs(str(tmp_path / "b.mcap"), "B", vehicle, gains, sc.source_text, sc.control_hz, sc.mode,
                    sc.trajectory)
    run_scenario(vehicle, gains, sc, duration_s=1.0, recorder=logs.recorder("B", "quaternion", "improved"))
    logs.close()
    assert "yaw_rad" not in read_log(tmp_path / "b.mcap").topic("/reference")[0].data  # unset: left out
    assert _check_all(tmp_path / "b.mcap") > 3 * 250  # nav, reference and command a step; /control at 50 Hz
    for name in ("v1-fly", "v1-sitl", "v2-fly", "v2-sitl", "v3-fly", "v3-sitl"):
        assert _check_all(DATA / f"{name}.mcap") > 0


@pytest.mark.parametrize(("topic", "data", "why"), [
    ("/nav", [1, 2], "not a table of fields"),
    ("/reference", {"time_boot_ms": 4, "t_s": 0.0, "pos_ned_m": [0.0] * 3}, "no field 'vel_ned_m_s'"),
    ("/reference", {"time_boot_ms": 4, "t_s": 0.0, "pos_ned_m": [0.0] * 3, "vel_ned_m_s": [0.0] * 3,
                    "yaw_rad": "north"}, "field 'yaw_rad'"),
])
def test_wrong_content_is_one_line(topic, data, why):
    with pytest.raises(LogError, match=why):
        check_record("x.mcap", topic, data)
