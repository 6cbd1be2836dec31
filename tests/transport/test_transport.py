"""Transports over real loopback sockets and a pty pair; connection-string parsing and errors."""

import os
import socket
import threading
import time

import pytest

from fcstack.link.codec import MavlinkCodec
from fcstack.transport import LinkClosed, LinkError, SerialTransport, TcpTransport, UdpTransport, open_link


def free_port(kind=socket.SOCK_DGRAM):
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def recv_until(link, n, timeout_s=2.0):
    """Read until ``n`` bytes arrived (TCP and serial may split or merge writes)."""
    data, deadline = b"", time.monotonic() + timeout_s
    while len(data) < n and time.monotonic() < deadline:
        data += link.recv(0.05)
    return data


# --------------------------------------------------------------------------------------- parsing


@pytest.mark.parametrize(
    "conn, message",
    [
        ("", "empty connection string"),
        ("udpin:127.0.0.1:port", "is not a number"),
        ("udpin:127.0.0.1", "expected HOST:PORT"),
        ("udpout::14550", "missing host"),
        ("udpout:127.0.0.1:0", "out of range"),
        ("tcp:127.0.0.1:70000", "out of range"),
        ("bogus:127.0.0.1:14550", "unknown link type"),
        ("/dev/ttyS0,fast", "baud rate 'fast' is not a number"),
        ("/dev/fcstack-no-such-device,921600", "no such device"),
        ("udpout:no-such-host.invalid:14550", "cannot resolve host"),
    ],
)
def test_bad_connection_strings_give_one_line_link_errors(conn, message):
    with pytest.raises(LinkError, match=message) as info:
        open_link(conn)
    assert "\n" not in str(info.value)


def test_port_in_use_is_a_link_error():
    with open_link("udpin:127.0.0.1:0") as first:
        port = first.local_address[1]
        with pytest.raises(LinkError, match="address already in use"):
            open_link(f"udpin:127.0.0.1:{port}")
    with open_link("tcpin:127.0.0.1:0") as first:
        port = first.local_address[1]
        with pytest.raises(LinkError, match="address already in use"):
            open_link(f"tcpin:127.0.0.1:{port}")


def test_tcp_connection_refused_is_a_link_error():
    with pytest.raises(LinkError, match="connection refused"):
        open_link(f"tcp:127.0.0.1:{free_port(socket.SOCK_STREAM)}")


# ------------------------------------------------------------------------------------------- UDP


def test_udpin_serves_the_sender_it_is_bound_to_and_drops_others():
    with open_link("udpin:127.0.0.1:0") as board:
        port = board.local_address[1]
        assert isinstance(board, UdpTransport) and board.peer is None and board.datagrams
        board.send(b"nobody to talk to yet")
        assert board.dropped_no_peer == 1
        with open_link(f"udpout:127.0.0.1:{port}") as companion, socket.socket(
            socket.AF_INET, socket.SOCK_DGRAM
        ) as stranger:
            stranger.sendto(b"first, but no handshake", ("127.0.0.1", port))
            assert board.recv(1.0) == b"first, but no handshake"  # delivered, not bound
            companion.send(b"hello")
            assert board.recv(1.0) == b"hello"
            assert board.peer is None
            board.bind_sender()  # the caller found a handshake in that datagram
            assert board.peer[1] == companion.local_address[1]
            stranger.sendto(b"intruder", ("127.0.0.1", port))
            companion.send(b"again")
            assert board.recv(1.0) == b"again"
            assert board.dropped_foreign == 1
            board.send(b"reply")
            assert companion.recv(1.0) == b"reply"
            board.release_peer()
            stranger.sendto(b"now heard", ("127.0.0.1", port))
            assert board.recv(1.0) == b"now heard"


def test_udpout_hears_only_the_address_it_sends_to():
    with open_link("udpin:127.0.0.1:0") as board, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger:
        port = board.local_address[1]
        with open_link(f"udpout:127.0.0.1:{port}") as companion:
            companion.send(b"hello")
            assert board.recv(1.0) == b"hello"
            board.bind_sender()
            stranger.sendto(b"forged heartbeat", ("127.0.0.1", companion.local_address[1]))
            board.send(b"genuine")
            assert companion.recv(1.0) == b"genuine"
            assert companion.recv(0.1) == b"" and companion.dropped_foreign == 1


def test_recv_timeout_returns_empty_without_spinning():
    with open_link("udpin:127.0.0.1:0") as link:
        t0, c0 = time.monotonic(), time.process_time()
        assert link.recv(0.2) == b""
        elapsed, cpu = time.monotonic() - t0, time.process_time() - c0
        assert 0.19 <= elapsed < 0.5
        assert cpu < 0.05
        assert link.recv(0) == b""


def test_closed_link_raises_link_closed():
    link = open_link("udpin:127.0.0.1:0")
    with link:
        pass
    assert link.closed
    with pytest.raises(LinkClosed):
        link.recv(0)
    with pytest.raises(LinkClosed):
        link.send(b"x")


def run_burst(n_burst, pace):
    """Send ``n_burst`` frames udpout -> udpin, then a numbered marker until one gets through."""
    tx_codec, rx_codec = MavlinkCodec(1, 1), MavlinkCodec(1, 191, peer=(1, 1))
    frames = [tx_codec.attitude_quaternion(i, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) for i in range(n_burst)]
    with open_link("udpin:127.0.0.1:0") as rx, open_link(f"udpout:127.0.0.1:{rx.local_address[1]}") as tx:
        got_marker = threading.Event()
        result = {}

        def sender():
            t0 = time.monotonic()
            for k in range(0, n_burst, 250):
                for frame in frames[k:k + 250]:
                    tx.send(frame)
                if pace:
                    time.sleep(0.001)  # lets the receiver thread run, so the kernel queue never fills
            result["burst_s"] = time.monotonic() - t0
            # The marker closes the books: the kernel stamps its drop total on the datagram it delivers.
            for i in range(400):
                if got_marker.is_set():
                    break
                tx.send(tx_codec.heartbeat(2, 3, custom_mode=i))
                time.sleep(0.005)

        thread = threading.Thread(target=sender)
        thread.start()
        n_att, marker = 0, None
        deadline = time.monotonic() + 5.0
        while marker is None and time.monotonic() < deadline:
            for msg in rx_codec.feed(rx.recv(0.05)):
                if msg.get_type() == "ATTITUDE_QUATERNION":
                    n_att += 1
                else:
                    marker = msg.custom_mode
                    got_marker.set()
        got_marker.set()
        thread.join()
        result.update(n_att=n_att, marker=marker, counters=rx_codec.counters, dropped_kernel=rx.dropped_kernel,
                      dropped_send=tx.dropped_send, dropped_foreign=rx.dropped_foreign)
    return result


@pytest.mark.parametrize("pace", [True, False], ids=["paced", "flat-out"])
def test_burst_of_10000_datagrams_received_or_counted(pace):
    r = run_burst(10_000, pace)
    assert r["marker"] is not None
    assert r["burst_s"] < 1.0
    c = r["counters"]
    assert c.frames_received == r["n_att"] + 1
    assert c.crc_errors == c.parse_errors == 0 and r["dropped_foreign"] == 0
    sent = 10_000 + r["marker"] + 1
    lost = r["dropped_kernel"] + r["dropped_send"]
    assert c.frames_received + lost == sent
    # The 8-bit MAVLink seq sees every loss of fewer than 256 frames in a row, never more than happened.
    assert c.seq_lost <= lost
    assert r["n_att"] > 0


# ------------------------------------------------------------------------------------------- TCP


def test_tcp_client_and_server_both_ways_and_hangup_is_link_closed():
    with open_link("tcpin:127.0.0.1:0") as server:
        assert isinstance(server, TcpTransport) and not server.connected
        assert server.recv(0.05) == b""
        port = server.local_address[1]
        client = open_link(f"tcp:127.0.0.1:{port}")
        frame = MavlinkCodec(1, 191).heartbeat(2, 3)
        client.send(frame * 3)
        assert recv_until(server, len(frame) * 3) == frame * 3
        assert server.connected
        server.send(b"ack")
        assert recv_until(client, 3) == b"ack"
        client.close()
        with pytest.raises(LinkClosed, match="peer closed"):
            for _ in range(20):
                server.recv(0.1)


# ---------------------------------------------------------------------------------------- serial


@pytest.fixture
def pty_pair():
    master, slave = os.openpty()
    name = os.ttyname(slave)
    os.close(slave)  # the transport opens the slave by name, like a real device
    state = {"master": master}
    yield name, state
    if state["master"] is not None:
        os.close(state["master"])


def test_serial_over_pty_both_ways(pty_pair):
    name, state = pty_pair
    with open_link(f"{name},115200") as link:
        assert isinstance(link, SerialTransport)
        frame = MavlinkCodec(1, 1).local_position_ned(4, (1, 2, 3), (4, 5, 6))
        os.write(state["master"], frame)
        (msg,) = MavlinkCodec(1, 191).feed(recv_until(link, len(frame)))
        assert msg.time_boot_ms == 4
        link.send(b"\xfd" * 300)
        got = b""
        while len(got) < 300:
            got += os.read(state["master"], 1024)
        assert got == b"\xfd" * 300
        assert link.recv(0.05) == b""


def test_serial_default_baud_and_exclusive_open(pty_pair):
    name, _ = pty_pair
    with open_link(name) as link:
        assert link._port.baudrate == 921600
        assert (link._port.bytesize, link._port.parity, link._port.stopbits) == (8, "N", 1)
        with pytest.raises(LinkError, match="port in use"):
            open_link(name)


def test_closed_pty_is_link_closed_not_a_busy_loop(pty_pair):
    name, state = pty_pair
    with open_link(name) as link:
        os.close(state["master"])
        state["master"] = None
        t0 = time.process_time()
        with pytest.raises(LinkClosed, match="device"):
            link.recv(1.0)
        assert time.process_time() - t0 < 0.1
        with pytest.raises(LinkClosed, match="device gone"):
            link.send(b"\xfd" * 40)
