"""The live view serves the flight's channels over Foxglove's WebSocket protocol; idle work."""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import time

import pytest

from fcstack.logs import TIME_BASE_LOCKSTEP, FlightLogWriter, read_log
from fcstack.runtime.idle import IdleWork
from fcstack.runtime.live import LiveView, LiveViewError, parse_address


class _Ws:
    """The client side of RFC 6455, enough to read a server's first messages."""

    def __init__(self, port: int):
        self.s = socket.create_connection(("127.0.0.1", port), timeout=5)
        key = base64.b64encode(os.urandom(16)).decode()
        self.s.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                        f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                        "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.s.recv(1)
        self.status = head.split(b"\r\n", 1)[0]

    def _exact(self, n: int) -> bytes:
        out = b""
        while len(out) < n:
            chunk = self.s.recv(n - len(out))
            assert chunk, "server closed"
            out += chunk
        return out

    def frame(self) -> tuple[int, bytes]:
        b0, b1 = self._exact(2)
        n = b1 & 0x7F
        if n == 126:
            n = struct.unpack(">H", self._exact(2))[0]
        elif n == 127:
            n = struct.unpack(">Q", self._exact(8))[0]
        return b0 & 0x0F, self._exact(n)

    def json_messages(self, until_op: str) -> dict:
        seen = {}
        deadline = time.monotonic() + 5
        while until_op not in seen and time.monotonic() < deadline:
            opcode, data = self.frame()
            if opcode == 1:
                msg = json.loads(data)
                seen.setdefault(msg["op"], []).append(msg)
        return seen

    def close(self):
        self.s.close()


def test_address_parsing():
    assert parse_address("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_address("9001") == ("127.0.0.1", 9001)
    for bad in ("host:", "host:http", "1:70000"):
        with pytest.raises(LiveViewError, match="--foxglove"):
            parse_address(bad)


@pytest.mark.process
@pytest.mark.parametrize("with_log", [True, False], ids=["beside-the-log", "no-log"])
def test_live_view_advertises_the_flight_channels(tmp_path, with_log):
    writer = FlightLogWriter(tmp_path / "f.mcap", time_base=TIME_BASE_LOCKSTEP) if with_log else None
    view = LiveView("127.0.0.1:0", writer, TIME_BASE_LOCKSTEP)
    ws = _Ws(int(view.address.rsplit(":", 1)[1]))
    try:
        assert b" 101 " in ws.status
        seen = ws.json_messages("advertise")
        topics = {c["topic"]: c for msg in seen["advertise"] for c in msg["channels"]}
        assert {"/nav", "/reference", "/motor_cmd", "/foxglove/tf", "/foxglove/scene", "/foxglove/log"} <= set(topics)
        assert topics["/foxglove/tf"]["schemaName"] == "foxglove.FrameTransform"
        assert topics["/nav"]["encoding"] == "protobuf"
    finally:
        ws.close()
        stats = view.close()
        if writer is not None:
            assert stats is None and writer.close().complete
        else:
            assert stats.path is None and stats.error == ""
    if with_log:
        assert read_log(tmp_path / "f.mcap").complete


def test_a_port_in_use_is_a_one_line_error():
    holder = socket.socket()
    holder.bind(("127.0.0.1", 0))
    holder.listen()
    try:
        with pytest.raises(LiveViewError, match="cannot start the server"):
            LiveView(f"127.0.0.1:{holder.getsockname()[1]}", None, TIME_BASE_LOCKSTEP)
    finally:
        holder.close()


class _Link:
    datagrams = True

    def __init__(self, arrivals):
        self.arrivals = list(arrivals)  # what successive recv calls return
        self.calls = []

    def recv(self, timeout_s):
        self.calls.append(timeout_s)
        return self.arrivals.pop(0) if self.arrivals else b""

    def send(self, data):
        pass

    def close(self):
        pass


def test_idle_work_runs_between_polls_and_never_before_waiting_input():
    pieces = []

    def work():
        if len(pieces) < 3:
            pieces.append(1)
            return True
        return False

    link = _Link([b"sample"])
    assert IdleWork(link, work).recv(0.0) == b"sample" and pieces == []  # input first, no work
    link = _Link([b"", b"", b"", b"late"])  # each call polls before and after its piece
    idle = IdleWork(link, work)
    assert idle.recv(0.0) == b"" and len(pieces) == 1  # a spinning loop: one piece per poll
    assert idle.recv(0.0) == b"late" and len(pieces) == 2
    link = _Link([])
    idle = IdleWork(link, work)
    assert idle.recv(0.01) == b"" and len(pieces) == 3
    assert link.calls[-1] > 0.0  # the work done, it waits for the rest of the timeout
