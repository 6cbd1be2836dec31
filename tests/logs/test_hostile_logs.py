"""A log that is valid MCAP with fcstack's metadata but hostile content: replay, plot and log info answer
with one line and exit status 2, never a traceback."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from fcstack.logs import TIME_BASE_LOCKSTEP, FlightLogWriter, read_log
from fcstack.logs.proto import DESCRIPTOR_SET, message_classes

ROOT = Path(__file__).resolve().parents[2]
V1 = ROOT / "tests" / "data" / "logs" / "v1-fly.mcap"


def rewrite(src: Path, dst: Path, nav=None, attachment=None, replace=None) -> Path:
    """``src`` again with every /nav record replaced by ``nav(data)`` (JSON: format 1), every message's
    bytes by ``replace(topic, log_time, data)`` and the gains attachment by ``attachment``: still valid
    MCAP, still fcstack's metadata."""
    with open(src, "rb") as f_in, open(dst, "wb") as f_out:
        reader = make_reader(f_in)
        w = Writer(f_out)
        w.start(profile="", library="test")
        schemas, channels = {}, {}
        for schema, channel, message in reader.iter_messages():
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(channel.topic, channel.message_encoding,
                                                          schemas.get(channel.schema_id, 0), channel.metadata)
            data = message.data
            if channel.topic == "/nav" and nav is not None:
                data = json.dumps(nav(json.loads(data))).encode()
            if replace is not None:
                data = replace(channel.topic, message.log_time, data)
            w.add_message(channels[channel.id], message.log_time, data, message.publish_time)
        for m in reader.iter_metadata():
            w.add_metadata(m.name, m.metadata)
        for a in reader.iter_attachments():
            data = attachment if (attachment is not None and a.name == "gains.toml") else a.data
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, data)
        w.finish()
    return dst


def fcstack(*args: str):
    return subprocess.run([sys.executable, "-m", "fcstack", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("case", ["list", "missing-key", "string-number", "nan-position", "not-utf8"])
def test_hostile_content_is_one_line_and_exit_2(tmp_path, case):
    nav = {"list": lambda d: [1, 2, 3],
           "missing-key": lambda d: {k: v for k, v in d.items() if k != "vel_ned_m_s"},
           "string-number": lambda d: {**d, "pos_ned_m": ["1", "2", "3"]},
           "nan-position": lambda d: {**d, "pos_ned_m": [float("nan"), 0.0, 0.0]}}.get(case)
    log = rewrite(V1, tmp_path / f"{case}.mcap", nav=nav, attachment=b"\xff\xfe bad" if case == "not-utf8" else None)
    for args in (["replay", str(log)], ["plot", str(log), "-o", str(tmp_path / "plots")]):
        if case == "not-utf8" and args[0] == "plot":
            continue  # plots read no parameter file
        run = fcstack(*args)
        assert run.returncode == 2, (args, run.stderr)
        assert run.stderr.startswith("fcstack: error: ") and run.stderr.count("\n") == 1, run.stderr
    assert fcstack("log", "info", str(log)).returncode in (0, 2)  # info reads no /nav field: either is fine


def test_the_unmodified_log_still_replays_as_the_original(tmp_path):
    """Rewritten record by record, the log replays as the stored one does (to rounding: it was flown with
    coefficients from an older, CPU-dependent computation, tests/logs/test_export_and_old_logs.py)."""
    log = rewrite(V1, tmp_path / "same.mcap")
    runs = [fcstack("replay", str(path), "--json") for path in (V1, log)]
    assert all(run.returncode == 0 for run in runs), runs[1].stderr
    original, rewritten = (json.loads(run.stdout) for run in runs)
    assert rewritten["max_abs_diff_rad_s"] == original["max_abs_diff_rad_s"] <= 1e-9
    assert rewritten["rms_diff_rad_s"] == original["rms_diff_rad_s"]


@pytest.mark.parametrize("q", [[0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [float("nan")] * 4, [1e300] * 4],
                         ids=["zero", "three-values", "nan", "huge"])
def test_a_hostile_float32_quaternion_is_read_or_refused_in_one_line(tmp_path, q):
    step = message_classes(DESCRIPTOR_SET)["fcstack.Step"]()
    step.nav.time_boot_ms, step.nav.q_normalize = 4, True
    step.nav.pos_ned_m.extend([0.0] * 3)
    step.nav.vel_ned_m_s.extend([0.0] * 3)
    step.nav.omega_body_rad_s.extend([0.0] * 3)
    step.nav.q_body_to_ned.extend(q)
    src = tmp_path / "a.mcap"
    with FlightLogWriter(src, time_base=TIME_BASE_LOCKSTEP) as w:
        w.write("/step", 1_000, ({"time_boot_ms": 4, "pos_ned_m": (0.0,) * 3, "vel_ned_m_s": (0.0,) * 3,
                                  "q_body_to_ned": (1.0, 0.0, 0.0, 0.0), "omega_body_rad_s": (0.0,) * 3},
                                 None, None, None))
    bad = rewrite(src, tmp_path / "bad.mcap",
                  replace=lambda topic, t, data: step.SerializeToString() if topic == "/step" else data)
    log = read_log(bad)  # never a traceback: the sample read as stored, or the record refused as damaged
    nav = log.topic("/nav")
    if nav:
        assert len(q) == 4 and len(nav) == 1 and len(nav[0].data["q_body_to_ned"]) == 4
    else:
        assert not log.complete and "q_body_to_ned" in log.truncation
