"""tlog and CSV export read back by pymavlink; logs of formats 1 and 2 (committed test data) still read, replay, plot."""

from __future__ import annotations

import csv
import os
from collections import Counter
from pathlib import Path

import pytest

from fcstack.app.logs import plot_log
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.logs import LogError, log_info, read_log
from fcstack.logs.export import export_csv, export_tlog
from fcstack.logs.scene import POSE_PERIOD_NS
from fcstack.logs.schema import FORMAT_VERSION, RAW_CAPTURE_FULL, RAW_CAPTURE_NO_STREAM
from fcstack.logs.stream import STREAM_MESSAGES
from fcstack.replay import replay

DATA = Path(__file__).resolve().parents[1] / "data" / "logs"
OLD_FLY, OLD_SITL = DATA / "v1-fly.mcap", DATA / "v1-sitl.mcap"
V2_FLY, V2_SITL = DATA / "v2-fly.mcap", DATA / "v2-sitl.mcap"  # a 1.5 s lockstep demo written by log format 2
V3_FLY, V3_SITL = DATA / "v3-fly.mcap", DATA / "v3-sitl.mcap"  # the same, log format 3 (one /step message a step)


def _tlog_counts(path) -> Counter:
    os.environ["MAVLINK20"] = "1"  # parse MAVLink 2 frames (read once, when mavutil picks its dialect)
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path))
    counts, last = Counter(), 0.0
    while (msg := conn.recv_match()) is not None:
        counts[(msg.get_srcComponent(), msg.get_type())] += 1
        assert msg._timestamp >= last  # time ordered, wall-clock seconds
        last = msg._timestamp
    conn.close()
    assert last > 1.7e9  # 2023 or later: a UTC time, not seconds since the start
    return counts


def _log_counts(log) -> Counter:
    """The log's own raw channels decoded by fcstack's codec (not pymavlink's parser)."""
    counts = Counter()
    for direction, (me, peer) in (("rx", (COMPANION, BOARD)), ("tx", (BOARD, COMPANION))):
        codec = MavlinkCodec(*me, peer=peer)
        for msg in codec.feed(log.raw_stream(direction)):
            counts[(peer[1], msg.get_type())] += 1
    return counts


@pytest.mark.parametrize("path", [OLD_FLY, V2_FLY, V3_FLY], ids=["format-1", "format-2", "format-3"])
def test_tlog_round_trip_has_the_logs_message_counts(path, tmp_path):
    out = tmp_path / "flight.tlog"
    result = export_tlog(path, out)
    counts = _tlog_counts(out)
    log = read_log(path)
    assert counts == _log_counts(log)
    assert sum(counts.values()) == result["frames_rx"] + result["frames_tx"]
    assert counts[(COMPANION[1], "ACTUATOR_OUTPUT_STATUS")] >= len(log.topic("/motor_cmd"))  # + repeats, disarm
    assert counts[(BOARD[1], "ATTITUDE_QUATERNION")] >= len(log.topic("/nav"))
    with pytest.raises(LogError, match="file exists"):
        export_tlog(path, out)


def test_csv_export_has_one_row_per_message(tmp_path):
    files = {p.name: p for p in export_csv(OLD_FLY, tmp_path / "csv")}
    assert {"nav.csv", "reference.csv", "control.csv", "motor_cmd.csv", "events.csv"} <= set(files)
    log = read_log(OLD_FLY)
    with open(files["nav.csv"]) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(log.topic("/nav"))
    first = log.topic("/nav")[0]
    assert int(rows[0]["log_time_ns"]) == first.log_time_ns
    assert float(rows[0]["q_body_to_ned[0]"]) == first.data["q_body_to_ned"][0]


def test_export_of_a_log_without_raw_mavlink_is_a_log_error(tmp_path):
    from fcstack.logs import TIME_BASE_LOCKSTEP, FlightLogWriter

    with FlightLogWriter(tmp_path / "a.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
        w.event(1, "info", "nothing else")
    with pytest.raises(LogError, match="no raw MAVLink"):
        export_tlog(tmp_path / "a.mcap", tmp_path / "x.tlog")
    assert not (tmp_path / "x.tlog").exists()


# The logs of formats 1-3 were flown with the differentiator's coefficients from scipy's expm, whose BLAS
# kernels round differently by CPU type; the coefficients are now the same on every machine
# (fcstack.control.diff), so these old logs replay to within rounding (about 1e-13 rad/s on motor speeds
# of hundreds), and the logs flown now replay exactly (tests/test_replay.py).
OLD_REPLAY_TOLERANCE_RAD_S = 1e-9


def test_format_1_flight_log_still_reads_and_replays_to_rounding():
    info = log_info(OLD_FLY)
    assert info["format_version"] == "1" and info["channels"]["/nav"]["encoding"] == "json"
    r = replay(OLD_FLY)
    assert r["samples"] == r["compared"] == 376 and r["max_abs_diff_rad_s"] <= OLD_REPLAY_TOLERANCE_RAD_S


@pytest.mark.parametrize(("path", "version"), [(V2_FLY, "2"), (V3_FLY, "3")], ids=["format-2", "format-3"])
def test_format_2_and_3_flight_logs_still_read_and_replay_to_rounding(path, version):
    info = log_info(path)
    assert info["format_version"] == version and info["channels"]["/nav"]["encoding"] == "protobuf"
    assert info["channels"]["/control"]["count"] == 376  # every step's controller internals
    r = replay(path)
    assert r["samples"] == r["compared"] == 376 and r["max_abs_diff_rad_s"] <= OLD_REPLAY_TOLERANCE_RAD_S


@pytest.mark.parametrize(("path", "version"), [(V2_SITL, "2"), (V3_SITL, "3")], ids=["format-2", "format-3"])
def test_format_2_and_3_sitl_logs_still_plot_their_true_state(path, version, tmp_path):
    pytest.importorskip("matplotlib")
    sitl = read_log(path)
    assert sitl.info["format_version"] == version and len(sitl.topic("/truth")) >= 370
    assert any(f.name == "summary.png" for f in plot_log(path, tmp_path))


def test_a_replay_written_from_a_format_1_log_is_the_current_format_and_exact(tmp_path):
    out = tmp_path / "again.mcap"
    replay(OLD_FLY, out_path=out)
    log = read_log(out)
    assert log.info["format_version"] == str(FORMAT_VERSION) and log.channels["/nav"] == "protobuf"
    assert log.start_ns > 1.7e18  # UTC, not seconds since the first sample
    again = replay(out)
    assert again["samples"] == 376 and again["max_abs_diff_rad_s"] == 0.0


def _run_demo(out: Path, duration_s: float, *options: str) -> None:
    """A lockstep demo: the SITL and the companion as two processes, both logging."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-m", "fcstack", "demo", "--out", str(out), "--duration", str(duration_s),
                           "--no-plots", "--json", "--quiet", *options], capture_output=True, text=True, cwd=root,
                          env={**os.environ, "PYTHONPATH": str(root)}, timeout=120)
    assert proc.returncode == 0, proc.stderr


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """A 3 s lockstep demo with the default logs."""
    import time

    out = tmp_path_factory.mktemp("demo")
    started_ns = time.time_ns()
    _run_demo(out, 3.0)
    return out, started_ns


_STREAM_NAMES = {m.name for m in STREAM_MESSAGES}


@pytest.mark.process
def test_new_flight_log_exports_a_tlog_with_its_counts_and_replays_exactly(demo, tmp_path):
    out, started_ns = demo
    flight = read_log(out / "flight.mcap")
    assert flight.channels["/mavlink/rx"] == "protobuf" and flight.info["format_version"] == str(FORMAT_VERSION)
    assert started_ns <= flight.start_ns <= started_ns + 60 * 10**9  # log time is UTC in lockstep too
    result = export_tlog(out / "flight.mcap", tmp_path / "f.tlog")
    counts = _tlog_counts(tmp_path / "f.tlog")
    assert counts == _log_counts(flight)
    # By default the raw channels keep every frame but the 250 Hz stream's, whose values /step holds.
    assert counts[(BOARD[1], "HEARTBEAT")] >= 1 and counts[(BOARD[1], "COMMAND_ACK")] >= 1
    assert counts[(COMPANION[1], "COMMAND_LONG")] == 2  # arm, disarm
    assert not {name for _, name in counts} & _STREAM_NAMES
    assert result["raw_capture"] == RAW_CAPTURE_NO_STREAM and "--log-raw" in result["note"]
    assert result["omitted_frames"]["rx"] >= 2 * len(flight.topic("/nav")) == 2 * 751  # both halves of each sample
    assert result["omitted_frames"]["tx"] >= len(flight.topic("/motor_cmd")) == 751
    r = replay(out / "flight.mcap")
    assert r["samples"] == r["compared"] == 751 and r["max_abs_diff_rad_s"] == 0.0


@pytest.mark.process
def test_log_raw_keeps_every_frame_of_the_stream(tmp_path):
    _run_demo(tmp_path, 1.0, "--log-raw")
    flight = read_log(tmp_path / "flight.mcap")
    result = export_tlog(tmp_path / "flight.mcap", tmp_path / "f.tlog")
    counts = _tlog_counts(tmp_path / "f.tlog")
    assert counts == _log_counts(flight)
    assert result["raw_capture"] == RAW_CAPTURE_FULL and result["note"] == ""
    assert counts[(BOARD[1], "ATTITUDE_QUATERNION")] >= len(flight.topic("/nav")) == 251
    assert counts[(BOARD[1], "LOCAL_POSITION_NED")] >= 251 and counts[(BOARD[1], "RAW_RPM")] >= 4 * 50
    assert counts[(COMPANION[1], "ACTUATOR_OUTPUT_STATUS")] >= len(flight.topic("/motor_cmd")) == 251
    sitl = read_log(tmp_path / "sitl.mcap")
    assert log_info(tmp_path / "sitl.mcap")["raw_mavlink"]["raw_capture"] == RAW_CAPTURE_FULL
    assert len(sitl.raw["rx"]) >= 251  # the commands as the board received them
    assert replay(tmp_path / "flight.mcap")["max_abs_diff_rad_s"] == 0.0


@pytest.mark.process
def test_sitl_log_shows_the_true_vehicle_in_foxglove_and_plots(demo, tmp_path):
    pytest.importorskip("matplotlib")

    out, _ = demo
    sitl = read_log(out / "sitl.mcap")
    truth = {r.log_time_ns: r.data for r in sitl.topic("/truth")}
    body = [r for r in sitl.topic("/foxglove/tf") if r.data.child_frame_id == "base_link"]
    assert len(body) >= 0.9 * 3e9 / POSE_PERIOD_NS  # the 3 s flight's poses
    for r in body:
        p = truth[r.log_time_ns]["pos_ned_m"]
        # /truth keeps 15 mantissa bits (plots only); the pose was made from the full value
        assert [r.data.translation.x, r.data.translation.y, r.data.translation.z] == pytest.approx(p, rel=2**-14)
    assert any(f.name == "summary.png" for f in plot_log(out / "sitl.mcap", tmp_path))
