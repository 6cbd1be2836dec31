"""Files that are not fcstack logs give one-line LogErrors; files cut anywhere read as a clean prefix."""

from __future__ import annotations

import time

import pytest
from mcap.writer import Writer

from fcstack.logs import TIME_BASE_REAL_TIME, FlightLogWriter, LogError, log_info, read_log


def _one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text and "Traceback" not in text
    return text


def test_missing_file(tmp_path):
    with pytest.raises(LogError) as exc:
        read_log(tmp_path / "nope.mcap")
    assert "nope.mcap: cannot read: No such file or directory" in _one_line(exc)


def test_empty_file(tmp_path):
    (tmp_path / "e.mcap").write_bytes(b"")
    with pytest.raises(LogError) as exc:
        read_log(tmp_path / "e.mcap")
    assert _one_line(exc).endswith("e.mcap: empty file (0 bytes), not a flight log")


@pytest.mark.parametrize("content", [b"hello, this is not a log\n", b"\x89PNG\r\n\x1a\n" + bytes(100), b"x"])
def test_not_mcap(tmp_path, content):
    (tmp_path / "n.mcap").write_bytes(content)
    with pytest.raises(LogError) as exc:
        log_info(tmp_path / "n.mcap")
    assert _one_line(exc).endswith("n.mcap: not an MCAP file (bad magic bytes)")


def test_mcap_without_our_metadata(tmp_path):
    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("robot", {"name": "someone else"})
        schema = w.register_schema("x", "jsonschema", b"{}")
        channel = w.register_channel("/x", "json", schema)
        w.add_message(channel, 1, b"{}", 1)
        w.finish()
    with pytest.raises(LogError) as exc:
        read_log(path)
    assert _one_line(exc).endswith(
        "other.mcap: MCAP file without fcstack metadata (no 'fcstack' record): not an fcstack flight log"
    )


def test_mcap_metadata_of_an_unknown_format(tmp_path):
    path = tmp_path / "fake.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("fcstack", {"format": "something-else", "format_version": "1", "time_base": "x"})
        w.finish()
    with pytest.raises(LogError, match="names format 'something-else'"):
        read_log(path)


def test_newer_format_version_is_refused(tmp_path):
    path = tmp_path / "new.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("fcstack", {"format": "fcstack-flight-log", "format_version": "99", "time_base": "x"})
        w.finish()
    with pytest.raises(LogError, match="format version 99 is newer"):
        read_log(path)


def test_magic_only_is_cut_before_header(tmp_path):
    (tmp_path / "m.mcap").write_bytes(b"\x89MCAP0\r\n")
    with pytest.raises(LogError, match="cut short before its header"):
        read_log(tmp_path / "m.mcap")
    (tmp_path / "h.mcap").write_bytes(b"\x89MCA")
    with pytest.raises(LogError, match="cut short inside its magic"):
        read_log(tmp_path / "h.mcap")


def test_a_log_cut_at_any_byte_reads_as_a_prefix_or_a_clear_error(tmp_path):
    full = tmp_path / "full.mcap"
    # flush_interval_s=0 closes a chunk at every poll, so the file has many chunks to cut between.
    with FlightLogWriter(
        full,
        {"vehicle": {"name": "v"}},
        {"a.toml": b"x = 1\n"},
        time_base=TIME_BASE_REAL_TIME,
        flush_interval_s=0.0,
        poll_s=0.001,
    ) as w:
        for i in range(60):
            w.write("/link", i, {"i": i})
            w.write_raw("rx", i, bytes([i]) * 20)
            if i % 10 == 0:
                time.sleep(0.01)  # let the writer thread close a chunk
    data = full.read_bytes()
    reference = read_log(full)
    assert reference.complete
    metadata_end = data.index(b"x = 1\n") + 6 + 4  # the attachment record ends with a 4-byte CRC
    outcomes = set()
    for cut in range(8, len(data), 7):
        part = tmp_path / "part.mcap"
        part.write_bytes(data[:cut])
        try:
            log = read_log(part)
        except LogError as exc:
            assert cut < metadata_end, (cut, str(exc))
            outcomes.add("error")
            continue
        assert not log.complete and log.truncation
        n = len(log.topic("/link"))
        assert [r.data["i"] for r in log.topic("/link")] == list(range(n))
        assert [f.data for f in log.raw["rx"]] == [bytes([i]) * 20 for i in range(len(log.raw["rx"]))]
        if cut >= metadata_end:
            assert log.metadata["vehicle"] == {"name": "v"} and log.attachments == {"a.toml": b"x = 1\n"}
        outcomes.add("empty" if n == 0 else ("partial" if n < 60 else "all"))
    assert outcomes == {"error", "empty", "partial", "all"}


def _format_2_log(path, nav_data: bytes, schema_data: bytes | None = None):
    from importlib import resources

    from fcstack.logs.proto import DESCRIPTOR_SET

    data = resources.files("fcstack.data")

    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("fcstack", {"format": "fcstack-flight-log", "format_version": "2", "time_base": "x"})
        w.add_metadata("run", {"control_hz": "250"})
        for name in ("vehicle.toml", "gains.toml"):
            w.add_attachment(0, 0, name, "application/toml", data.joinpath(name).read_bytes())
        schema = w.register_schema("fcstack.Nav", "protobuf", DESCRIPTOR_SET if schema_data is None else schema_data)
        nav = w.register_channel("/nav", "protobuf", schema)
        raw = w.register_channel("/mavlink/rx", "protobuf", schema)
        w.add_message(nav, 1, nav_data, 1)
        w.add_message(raw, 2, b"\xff\xff\xff", 2)
        w.finish()


@pytest.mark.parametrize(
    ("nav_data", "schema_data"),
    [(b"\xff\xff\xff\xff", None), (b"\x0a\x40" + bytes(3), None), (b"\x0d\x01\x00\x00\x00", b"not a descriptor")],
    ids=["bad-varint", "short-field", "bad-descriptor"],
)
def test_damaged_protobuf_messages_read_as_undecodable_and_replay_refuses_cleanly(tmp_path, nav_data, schema_data):
    from fcstack.replay import replay

    path = tmp_path / "hostile.mcap"
    _format_2_log(path, nav_data, schema_data)
    log = read_log(path)
    assert log.complete and log.raw["rx"] == [] and log.counts["/mavlink/rx"] == 1
    (nav,) = log.topic("/nav")
    assert nav.data == {"undecodable": nav_data.hex()}
    with pytest.raises(LogError) as exc:
        replay(path)
    assert "hostile.mcap" in _one_line(exc)
    from fcstack.logtrace import trace_from_log

    with pytest.raises(LogError, match="damaged or incomplete"):
        trace_from_log(path)
