"""Every topic, the metadata and the attachments survive a write and a read; messages match their schemas."""

from __future__ import annotations

import json
import math
import platform

import numpy as np
import pytest

from fcstack.core.types import NavSample
from fcstack.logs import (
    TIME_BASE_LOCKSTEP,
    FlightLogWriter,
    LogError,
    params_metadata,
    read_log,
)
from fcstack.logs.proto import Encoder, message_classes
from fcstack.logs.schema import (
    CHANNEL_BY_TOPIC,
    CHANNELS,
    CONTROL_PERIOD_MS,
    EVENT_KINDS,
    FORMAT_VERSION,
    JSON_TOPICS,
    PROTO_MESSAGES,
)

VEHICLE = {
    "name": "paper-quadrotor",
    "mass_kg": 2.605,
    "rotor": {"kt_n_s2": 2.63e-5, "omega_max_rad_s": 1000.0},
}
GAINS = {"structure": "improved", "position": {"outer": {"wn_rad_s": [0.05, 0.05, 0.05]}}}
ATTACHMENTS = {
    "vehicle.toml": b'name = "paper-quadrotor"\nmass_kg = 2.605\n',
    "gains.toml": "structure = 1\n",
}

NAV = NavSample(4, (1.0, -2.0, -10.0), (0.1, 0.2, -0.3), (1.0, 0.0, 0.0, 0.0), (0.01, -0.02, 0.03))
SAMPLES = {
    "/nav": {
        "time_boot_ms": 8,
        "pos_ned_m": [1.5, 2.5, -3.5],
        "vel_ned_m_s": [0.0, 0.0, 0.0],
        "q_body_to_ned": [0.5, 0.5, 0.5, 0.5],
        "omega_body_rad_s": [0.0, 1.0, 2.0],
    },
    "/reference": {
        "time_boot_ms": 8,
        "t_s": 0.008,
        "pos_ned_m": [0.0, 0.0, -10.0],
        "vel_ned_m_s": [1.0, 0.0, 0.0],
        "yaw_rad": 0.5,
        "thrust_n": 25.53,
    },
    # float32 channels keep 11 (/control) or 15 mantissa bits: these values are exact in them
    "/control": {"time_boot_ms": 8, "thrust_com_n": 25.5, "pos_err_m": [0.125, 0.25, -0.5], "q_com": [1.0, 0.0, 0.0, 0.0]},
    "/motor_cmd": {"time_boot_ms": 8, "omega_rad_s": [500.0, 501.0, 502.0, 503.0], "saturated": True},
    "/motor_rpm": {"index": 2, "rpm": 4774.5, "omega_rad_s": 500.0},
    "/truth": {"time_boot_ms": 8, "t_s": 0.008, "pos_ned_m": [1.5, 2.5, -3.5], "vel_ned_m_s": [0.0, 0.125, 0.0],
               "q_body_to_ned": [1.0, 0.0, 0.0, 0.0], "omega_body_rad_s": [0.0, 0.0, 0.0],
               "rotor_rad_s": [492.5, 492.5, 492.5, 492.5]},
    "/link": {"rx_messages": 1200, "tx_messages": 600, "rejected": 0, "rtt_ms": 0.4},
    "/gains": {"time_boot_ms": 8, "changes": {"ATT_I_WN_R": 5.5}, "reset": False, "gains_toml": "name = \"g\"\n"},
}
RAW = {"rx": [b"\xfd\x1c\x00\x00\x01\x01\x01\x1f\x00\x00" + bytes(30), b"\xfd\x09"], "tx": [bytes(range(40))]}


def _write_all(path):
    metadata = {
        "vehicle": params_metadata("paper-quadrotor", VEHICLE),
        "gains": params_metadata("default", GAINS),
    }
    with FlightLogWriter(
        path, metadata, ATTACHMENTS, time_base=TIME_BASE_LOCKSTEP, command_line="fcstack fly x"
    ) as w:
        w.event(1_000_000, "arm", "armed", ack="accepted")
        for i in range(3):
            t = (i + 1) * 4_000_000
            for topic, obj in SAMPLES.items():
                w.write(topic, t, obj)
            w.write_raw("rx", t, RAW["rx"][0])
            w.write_raw("tx", t + 1000, bytearray(RAW["tx"][0]))
        w.write_raw("rx", 20_000_000, memoryview(RAW["rx"][1]))
        w.write("/nav", 24_000_000, NAV)
        for kind in EVENT_KINDS:
            w.event(30_000_000, kind, f"a {kind} event", n=1)
    return w.close()


def test_every_topic_round_trips(tmp_path):
    stats = _write_all(tmp_path / "a.mcap")
    log = read_log(tmp_path / "a.mcap")
    assert log.complete and log.truncation == ""
    assert stats.complete and stats.dropped == 0 and stats.encode_errors == 0
    own = {t: n for t, n in log.counts.items() if not t.startswith("/foxglove/")}
    assert sum(own.values()) == 3 * (len(SAMPLES) + 2) + 1 + 1 + 1 + len(EVENT_KINDS)
    assert stats.messages == sum(log.counts.values())
    for topic, obj in SAMPLES.items():
        got = log.topic(topic)
        assert [r.log_time_ns for r in got[:3]] == [4_000_000, 8_000_000, 12_000_000]
        assert all(r.data == obj for r in got[:3]), topic
    nav = log.topic("/nav")[-1]
    assert nav.log_time_ns == 24_000_000
    assert nav.data == {
        "time_boot_ms": 4,
        "pos_ned_m": [1.0, -2.0, -10.0],
        "vel_ned_m_s": [0.1, 0.2, -0.3],
        "q_body_to_ned": [1.0, 0.0, 0.0, 0.0],
        "omega_body_rad_s": [0.01, -0.02, 0.03],
    }
    assert [f.data for f in log.raw["rx"]] == [RAW["rx"][0]] * 3 + [RAW["rx"][1]]
    assert [f.data for f in log.raw["tx"]] == [RAW["tx"][0]] * 3
    assert log.raw_stream("rx") == RAW["rx"][0] * 3 + RAW["rx"][1]
    assert all(f.direction == "tx" for f in log.raw["tx"])
    kinds = [e.data["kind"] for e in log.events]
    assert kinds == ["arm", *EVENT_KINDS]
    assert log.events[0].data == {"kind": "arm", "text": "armed", "fields": {"ack": "accepted"}}
    assert {c.topic: c.message_encoding for c in CHANNELS if c.topic != "/step"} == log.channels  # no step written


def test_a_step_is_one_message_read_back_as_its_four_topics(tmp_path):
    from mcap.reader import make_reader

    parts = ("/nav", "/reference", "/control", "/motor_cmd")
    with FlightLogWriter(tmp_path / "s.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
        for i in range(3):
            w.write("/step", (i + 1) * 4_000_000, tuple(SAMPLES[t] for t in parts))
        w.write("/step", 16_000_000, (SAMPLES["/nav"], SAMPLES["/reference"], None, SAMPLES["/motor_cmd"]))
        w.write("/step", 20_000_000, (SAMPLES["/nav"], {**SAMPLES["/reference"], "surprise": 1.0}, None, None))
    stats = w.close()
    log = read_log(tmp_path / "s.mcap")
    for topic in parts:
        assert all(r.data == SAMPLES[topic] for r in log.topic(topic)), topic
        assert log.channels[topic] == "protobuf"
    assert [len(log.topic(t)) for t in parts] == [5, 5, 3, 4] and [log.counts[t] for t in parts] == [5, 5, 3, 4]
    assert log.topic("/reference")[-1].log_time_ns == 20_000_000
    assert stats.messages == sum(log.counts.values()) and stats.encode_errors == 0
    assert any("reference.surprise" in e.data["text"] for e in log.events)  # reported, not logged
    with open(tmp_path / "s.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    step = next(c.id for c in summary.channels.values() if c.topic == "/step")
    assert summary.statistics.channel_message_counts[step] == 5
    only = read_log(tmp_path / "s.mcap", topics=["/motor_cmd"])
    assert set(only.messages) == {"/motor_cmd"} and only.counts == log.counts


def test_metadata_and_attachments_read_back(tmp_path):
    _write_all(tmp_path / "a.mcap")
    log = read_log(tmp_path / "a.mcap")
    own = log.metadata["fcstack"]
    assert own["format"] == "fcstack-flight-log" and own["format_version"] == str(FORMAT_VERSION)
    assert own["time_base"] == TIME_BASE_LOCKSTEP == log.time_base
    assert own["command_line"] == "fcstack fly x"
    assert own["version"]
    assert own["python"] == platform.python_version() and own["platform"] == platform.platform()
    vehicle = log.metadata["vehicle"]
    assert vehicle["name"] == "paper-quadrotor"
    assert float(vehicle["rotor.kt_n_s2"]) == 2.63e-5
    assert json.loads(log.metadata["gains"]["position.outer.wn_rad_s"]) == [0.05, 0.05, 0.05]
    assert log.metadata["gains"]["structure"] == "improved"
    assert log.attachments == {"vehicle.toml": ATTACHMENTS["vehicle.toml"], "gains.toml": b"structure = 1\n"}


def test_messages_sorted_by_log_time_even_if_written_out_of_order(tmp_path):
    with FlightLogWriter(tmp_path / "a.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
        for t in (30, 10, 20, 10):
            w.write("/link", t, {"t": t})
    assert [r.data["t"] for r in read_log(tmp_path / "a.mcap").topic("/link")] == [10, 10, 20, 30]


def test_non_finite_and_numpy_values_are_written_as_strict_json(tmp_path):
    with FlightLogWriter(tmp_path / "a.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
        w.write(
            "/link",
            1,
            {"a": math.nan, "b": [1.0, math.inf], "c": np.array([1.5, np.nan]), "d": np.float32(2)},
        )
    log = read_log(tmp_path / "a.mcap")
    assert log.topic("/link")[0].data == {"a": None, "b": [1.0, None], "c": [1.5, None], "d": 2.0}


def test_protobuf_channels_keep_non_finite_values_and_take_numpy(tmp_path):
    control = {**SAMPLES["/control"], "pos_err_m": np.array([math.nan, math.inf, -1.0]), "time_boot_ms": np.uint32(9)}
    with FlightLogWriter(tmp_path / "a.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
        w.write("/control", 1, control)
    got = read_log(tmp_path / "a.mcap").topic("/control")[0].data
    assert math.isnan(got["pos_err_m"][0]) and got["pos_err_m"][1] == math.inf and got["time_boot_ms"] == 9
    # (A NaN in /nav, which replay flies, is hostile content: tests/logs/test_hostile_logs.py.)


def test_unencodable_message_is_reported_not_silently_lost(tmp_path):
    with FlightLogWriter(tmp_path / "a.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
        w.write("/link", 5, {"x": object()})
        w.write("/nav", -1, SAMPLES["/nav"])
        w.write("/nav", 6, {**SAMPLES["/nav"], "q_body_to_ned": [1.0, 0.0, 0.0]})
        w.write("/link", 6, {"x": 1.0})
    stats = w.close()
    assert stats.encode_errors == 3 and stats.dropped == 0
    log = read_log(tmp_path / "a.mcap")
    assert log.topic("/link")[0].data == {"x": 1.0} and log.topic("/nav") == []
    errors = [e.data for e in log.events if e.data["kind"] == "error"]
    assert "/link" in errors[0]["text"] and "/nav" in errors[1]["text"]
    assert "fcstack.Nav.q_body_to_ned needs 4 values, got 3" in errors[2]["text"]
    assert errors[-1]["fields"]["encode_errors"] == 3


def test_keys_outside_the_schema_are_reported_once_and_the_rest_is_logged(tmp_path):
    with FlightLogWriter(tmp_path / "a.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
        for i in range(3):
            w.write("/control", i, {"time_boot_ms": i, "thrust_com_n": 2.5, "new_gain": 1.0})
    log = read_log(tmp_path / "a.mcap")
    assert [r.data for r in log.topic("/control")] == [{"time_boot_ms": i, "thrust_com_n": 2.5} for i in range(3)]
    errors = [e.data for e in log.events if e.data["kind"] == "error"]
    assert len(errors) == 1 and errors[0]["fields"] == {"topic": "/control", "keys": ["new_gain"]}


# A small JSON Schema checker for the keywords the log schemas use (no extra dependency).
_TYPES = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "boolean": lambda v: isinstance(v, bool),
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    "null": lambda v: v is None,
}
_KEYWORDS = {
    "$schema",
    "title",
    "description",
    "type",
    "properties",
    "required",
    "additionalProperties",
    "items",
    "minItems",
    "maxItems",
    "enum",
    "anyOf",
    "minimum",
    "maximum",
}


def _violations(schema: dict, value, where: str = "$") -> list[str]:
    unknown = set(schema) - _KEYWORDS
    if unknown:
        return [f"{where}: schema uses unchecked keywords {sorted(unknown)}"]
    out: list[str] = []
    if "type" in schema:
        types = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        if not any(_TYPES[t](value) for t in types):
            return [f"{where}: {value!r} is not {types}"]
    if "enum" in schema and value not in schema["enum"]:
        out.append(f"{where}: {value!r} not in {schema['enum']}")
    if "anyOf" in schema and all(_violations(s, value, where) for s in schema["anyOf"]):
        out.append(f"{where}: {value!r} matches none of anyOf")
    if "minimum" in schema and value < schema["minimum"]:
        out.append(f"{where}: {value} < {schema['minimum']}")
    if "maximum" in schema and value > schema["maximum"]:
        out.append(f"{where}: {value} > {schema['maximum']}")
    if isinstance(value, list):
        if len(value) < schema.get("minItems", 0) or len(value) > schema.get("maxItems", len(value)):
            out.append(f"{where}: {len(value)} items")
        for i, item in enumerate(value):
            out += _violations(schema.get("items", {}), item, f"{where}[{i}]")
    if isinstance(value, dict):
        props = schema.get("properties", {})
        out += [f"{where}: missing {k!r}" for k in schema.get("required", []) if k not in value]
        extra = schema.get("additionalProperties", True)
        for key, item in value.items():
            if key in props:
                out += _violations(props[key], item, f"{where}.{key}")
            elif extra is False:
                out.append(f"{where}: unexpected {key!r}")
            elif isinstance(extra, dict):
                out += _violations(extra, item, f"{where}.{key}")
    return out


def test_every_message_written_matches_its_schema(tmp_path):
    _write_all(tmp_path / "a.mcap")
    log = read_log(tmp_path / "a.mcap")
    assert set(log.messages) == {c.topic for c in CHANNELS if c.topic not in ("/mavlink/rx", "/mavlink/tx", "/step")}
    for topic in JSON_TOPICS:
        schema = CHANNEL_BY_TOPIC[topic].schema
        for r in log.topic(topic):
            assert _violations(schema, r.data) == [], topic
    for topic in PROTO_MESSAGES:  # decoded by the schema in the file, field for field
        assert [r.data for r in log.topic(topic)[:3]] == [SAMPLES[topic]] * 3, topic


@pytest.mark.parametrize(
    ("topic", "bad"),
    [
        ("/nav", {**SAMPLES["/nav"], "q_body_to_ned": [1.0, 0.0, 0.0]}),
        ("/motor_cmd", {"time_boot_ms": 1, "omega_rad_s": [1.0] * 5}),
        ("/control", {"thrust_com_n": "high"}),
        ("/motor_rpm", {"index": -1, "rpm": 1.0, "omega_rad_s": 0.1}),
        ("/truth", {"pos_ned_m": 1.0}),
    ],
)
def test_protobuf_encoders_reject_malformed_messages(topic, bad):
    with pytest.raises((ValueError, TypeError)):
        Encoder(PROTO_MESSAGES[topic]).encode(bad)


def test_json_schema_rejects_unknown_event_kinds():
    assert _violations(CHANNEL_BY_TOPIC["/events"].schema, {"kind": "crash", "text": "", "fields": {}})


def test_schemas_are_json_schemas_or_descriptor_sets_naming_their_message():
    for spec in CHANNELS:
        if spec.message_encoding == "json":
            doc = json.loads(spec.schema_bytes())
            assert doc["type"] == "object" and doc["$schema"].startswith("https://json-schema.org/")
            assert spec.schema_encoding == "jsonschema" and spec.schema_name.startswith("fcstack.")
            continue
        assert spec.message_encoding == spec.schema_encoding == "protobuf"
        assert spec.schema_name in message_classes(spec.schema_bytes())
        assert spec.schema_name.startswith("fcstack." if not spec.topic.startswith("/foxglove/") else "foxglove.")


def test_writer_refuses_bad_calls_with_log_errors(tmp_path):
    with FlightLogWriter(tmp_path / "a.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
        with pytest.raises(LogError, match="unknown log topic '/bogus'"):
            w.write("/bogus", 0, {})
        with pytest.raises(LogError, match="'rx' or 'tx'"):
            w.write_raw("up", 0, b"")
        with pytest.raises(LogError, match="event kind must be one of"):
            w.event(0, "crash", "boom")
    with pytest.raises(LogError, match="is closed"):
        w.write("/nav", 0, SAMPLES["/nav"])
    with pytest.raises(LogError, match="is closed"):
        w.event(0, "info", "late")
    with pytest.raises(LogError, match="never overwritten"):
        FlightLogWriter(tmp_path / "a.mcap", time_base=TIME_BASE_LOCKSTEP)
    with pytest.raises(LogError, match="no time base"):
        FlightLogWriter(tmp_path / "b.mcap")
    with pytest.raises(LogError, match="cannot create log"):
        FlightLogWriter(tmp_path / "missing" / "c.mcap", time_base=TIME_BASE_LOCKSTEP)
    assert not (tmp_path / "b.mcap").exists()


def test_time_base_may_come_from_metadata_and_close_is_idempotent(tmp_path):
    w = FlightLogWriter(
        tmp_path / "a.mcap", {"fcstack": {"time_base": "real time: monotonic clock", "kind": "fly"}}
    )
    first = w.close()
    assert w.close() is first and first.complete and first.messages == 0
    assert first.size_bytes == (tmp_path / "a.mcap").stat().st_size
    log = read_log(tmp_path / "a.mcap")
    assert log.complete and log.time_base == "real time: monotonic clock" and log.info["kind"] == "fly"


def test_full_queue_is_counted_and_reported(tmp_path):
    # The writer thread sleeps (long poll) while the queue of 5 fills up.
    w = FlightLogWriter(tmp_path / "a.mcap", time_base=TIME_BASE_LOCKSTEP, queue_limit=5, poll_s=30.0)
    for i in range(100):
        w.write("/link", i, {"i": i})
    stats = w.close()
    log = read_log(tmp_path / "a.mcap")
    written = [r.data["i"] for r in log.topic("/link")]
    assert len(written) + stats.dropped == 100
    assert stats.dropped >= 90
    final = log.events[-1].data
    assert final["kind"] == "error" and final["fields"]["dropped"] == stats.dropped
    assert final["fields"]["dropped_by_topic"] == {"/link": stats.dropped}


def test_a_log_that_cannot_be_written_at_start_is_a_log_error():
    with pytest.raises(LogError, match="cannot write log /dev/full: No space left on device"):
        FlightLogWriter("/dev/full", time_base=TIME_BASE_LOCKSTEP, overwrite=True)


def test_a_write_failure_mid_flight_is_reported_and_counted(tmp_path):
    w = FlightLogWriter(tmp_path / "a.mcap", time_base=TIME_BASE_LOCKSTEP, poll_s=30.0)

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    w._file._f.write = disk_full  # the disk fills up after the header
    for i in range(10):
        w.write("/link", i, {"i": i})
    stats = w.close()
    assert not stats.complete and stats.error == w.error
    assert "No space left on device" in stats.error
    assert stats.dropped == 10 and stats.messages == 0


def test_reading_selected_topics_still_counts_all(tmp_path):
    _write_all(tmp_path / "a.mcap")
    full = read_log(tmp_path / "a.mcap")
    part = read_log(tmp_path / "a.mcap", topics=["/nav", "/mavlink/tx"])
    assert set(part.messages) == {"/nav"} and part.raw["rx"] == [] and len(part.raw["tx"]) == 3
    assert part.topic("/nav") == full.topic("/nav")
    assert part.counts == full.counts and part.counts["/mavlink/rx"] == 4 and part.counts["/events"] == 1 + len(EVENT_KINDS)
    assert (part.start_ns, part.end_ns) == (full.start_ns, full.end_ns) == (1_000_000, 30_000_000)


def test_a_complete_log_is_indexed_for_seeking_readers_and_decodes_with_mcap_protobuf(tmp_path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    _write_all(tmp_path / "a.mcap")
    with open(tmp_path / "a.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        topics = {c.id: c.topic for c in summary.channels.values()}
        counts = {topics[cid]: n for cid, n in summary.statistics.channel_message_counts.items()}
        ours = read_log(tmp_path / "a.mcap").counts
        # The raw channels batch their datagrams (MavlinkBatch) and /motor_rpm its readings (MotorRpms): one
        # MCAP message each here, every datagram and reading counted
        assert counts == {**ours, "/mavlink/rx": 1, "/mavlink/tx": 1, "/motor_rpm": 1} and ours["/mavlink/rx"] == 4
        assert ours["/motor_rpm"] == 3
        assert {s.encoding for s in summary.schemas.values()} == {"jsonschema", "protobuf"}
        nav = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/nav"])]
        assert list(nav[0].pos_ned_m) == SAMPLES["/nav"]["pos_ned_m"] and len(nav) == 4
        assert nav[-1].time_boot_ms == 4 and list(nav[-1].omega_body_rad_s) == [0.01, -0.02, 0.03]
        raw = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/mavlink/tx"])]
        assert [list(m.data) for m in raw] == [[RAW["tx"][0]] * 3] and len(raw[0].time_offset_ns) == 3
        assert {m.name for m in reader.iter_metadata()} == {"fcstack", "vehicle", "gains"}
        assert {a.name for a in reader.iter_attachments()} == set(ATTACHMENTS)


def test_reference_derivatives_and_desaturation_cuts_are_logged_and_replay_exactly(tmp_path):
    """The tracking gain set steps on the reference's acceleration and jerk: they are on /reference in
    doubles, so replay gives the same commands; the desaturation cuts are on /control."""
    from fcstack.app.caselog import CaseLogs
    from fcstack.config import load_gains, load_scenario, load_vehicle
    from fcstack.replay import replay
    from fcstack.sim.run import run_scenario

    vehicle, gains, sc = load_vehicle(), load_gains("tracking"), load_scenario("case-b")
    logs = CaseLogs(str(tmp_path / "t.mcap"), "B", vehicle, gains, sc.source_text, sc.control_hz, sc.mode,
                    sc.trajectory)
    rec = logs.recorder("B", "quaternion", "improved")
    run_scenario(vehicle, gains, sc, duration_s=4.0, recorder=rec)
    logs.close()
    log = read_log(tmp_path / "t.mcap")
    assert not [e for e in log.events if e.data["kind"] == "error"]  # every key has its field in the schema
    ref = log.topic("/reference")[500].data
    assert len(ref["acc_ned_m_s2"]) == 3 and len(ref["jerk_ned_m_s3"]) == 3 and any(ref["jerk_ned_m_s3"])
    control = log.topic("/control")
    assert control[100].data["desat_cut_counts"] == [0, 0, 0]
    # The internals every CONTROL_PERIOD_MS of sample time, and at every step that saturated.
    stamps = [r.data["time_boot_ms"] for r in control]
    saturated = {r.data["time_boot_ms"] for r in log.topic("/motor_cmd") if r.data.get("saturated")}
    assert saturated <= set(stamps)
    regular = [s for s in stamps if s not in saturated]
    assert all(b - a >= CONTROL_PERIOD_MS for a, b in zip(regular, regular[1:]))
    assert len(control) >= 4000 // CONTROL_PERIOD_MS
    r = replay(tmp_path / "t.mcap")
    assert r["compared"] == 1001 and r["max_abs_diff_rad_s"] == 0.0


def test_raw_datagrams_are_batched_and_read_back_each_with_its_own_time(tmp_path):
    from mcap.reader import make_reader

    from fcstack.logs.proto import RAW_BATCH

    n = 2 * RAW_BATCH + 5
    frames = [(1_000_000 + 3_999 * k, bytes([k % 256]) * (1 + k % 40)) for k in range(n)]
    with FlightLogWriter(tmp_path / "b.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
        for t, data in frames:
            w.write_raw("rx", t, data)
    log = read_log(tmp_path / "b.mcap")
    assert [(f.log_time_ns, f.data) for f in log.raw["rx"]] == frames
    assert log.counts["/mavlink/rx"] == n and log.spans["/mavlink/rx"] == (frames[0][0], frames[-1][0])
    with open(tmp_path / "b.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    rx = next(c.id for c in summary.channels.values() if c.topic == "/mavlink/rx")
    assert summary.statistics.channel_message_counts[rx] == 3  # two full batches and the rest at close


def test_damaged_steps_and_batches_are_counted_not_passed_on(tmp_path):
    from test_hostile_logs import rewrite

    with FlightLogWriter(tmp_path / "ok.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
        for i in range(3):
            t = (i + 1) * 4_000_000
            w.write("/step", t, (SAMPLES["/nav"], SAMPLES["/reference"], None, SAMPLES["/motor_cmd"]))
            w.write_raw("rx", t, RAW["rx"][0])

    def damage(topic, log_time, data):
        # not protobuf; the three datagrams are one batch, at the first one's time
        return b"\xff\xff\xff" if (topic, log_time) in (("/step", 8_000_000), ("/mavlink/rx", 4_000_000)) else data

    log = read_log(rewrite(tmp_path / "ok.mcap", tmp_path / "bad.mcap", replace=damage))
    assert [r.log_time_ns for r in log.topic("/nav")] == [4_000_000, 12_000_000]
    assert [r.data for r in log.topic("/step")] == [{"undecodable": "ffffff"}]
    assert log.raw["rx"] == [] and log.counts["/mavlink/rx"] == 1  # the damaged batch: counted as one message
