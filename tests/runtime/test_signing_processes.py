"""MAVLink 2 signing between real ``fcstack sitl`` and ``fcstack fly`` processes (``--signing-key``).

A relay in the middle (the SITL takes it for the companion) shows that every frame is signed and
injects a forged frame and replayed ones from the companion's address, where the SITL's signing
check, not its address filter, has to catch them.
"""

from __future__ import annotations

import os
import signal

import pytest
from pymavlink.dialects.v20 import common as mavlink
from runtime_procs import Procs, UdpProxy, events

pytestmark = pytest.mark.process

_AOS = mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS
_ATT = mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION


def msg_id(frame: bytes) -> int:
    return frame[7] | frame[8] << 8 | frame[9] << 16


def signed(frame: bytes) -> bool:
    return frame[0] == 0xFD and bool(frame[2] & mavlink.MAVLINK_IFLAG_SIGNED)


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / "link.key"
    path.write_bytes(os.urandom(32))
    return str(path)


def test_signed_lockstep_flight_end_to_end(tmp_path, key_file):
    with Procs() as ps:
        sitl, port = ps.sitl(tmp_path, "--scenario", "case-b", "--lockstep", "--duration", "2",
                             "--signing-key", key_file)
        with UdpProxy(port) as relay:
            fly = ps.fly(relay.port, "--trajectory", "spiral", "--duration", "2", "--signing-key", key_file)
            rc, s = fly.finish(20)
            src, ss = sitl.finish(10)
    assert rc == 0 and s["ok"], s["reason"]
    assert src == 0 and ss["ok"], ss["reason"]
    assert s["samples"] == 501 and ss["commands_applied"] == 501
    assert ss["truth"]["pos_err_max_m"] < 0.5
    assert relay.up and relay.down and all(signed(d) for d in relay.up + relay.down)
    for link in (s["link"], ss["link"]):
        assert link["signature_failures"] == link["unsigned_rejected"] == link["replayed"] == 0


def test_forged_huge_timestamp_and_replays_do_not_lock_out_the_real_sender(tmp_path, key_file):
    """Mid-flight, from the companion's address: a genuine command re-stamped 2**48 - 1 (so its signature
    no longer matches), then an old command replayed; towards the companion, an old sample replayed.
    With pymavlink's own check the forged timestamp alone would have blocked every later genuine frame."""
    up = {"n": 0, "kept": None}
    down = {"n": 0, "kept": None}

    def to_board(d, relay):
        if msg_id(d) == _AOS:
            up["n"] += 1
            if up["n"] == 10:
                up["kept"] = d
            elif up["n"] == 100:
                relay.send_board(d[:-12] + (2**48 - 1).to_bytes(6, "little") + d[-6:])
            elif up["n"] == 200:
                relay.send_board(up["kept"])
        return [d]

    def to_companion(d, relay):
        if msg_id(d) == _ATT:
            down["n"] += 1
            if down["n"] == 10:
                down["kept"] = d
            elif down["n"] == 300:
                return [d, down["kept"]]
        return [d]

    with Procs() as ps:
        sitl, port = ps.sitl(tmp_path, "--scenario", "hover", "--lockstep", "--duration", "2",
                             "--signing-key", key_file)
        with UdpProxy(port, to_board, to_companion) as relay:
            fly = ps.fly(relay.port, "--duration", "2", "--signing-key", key_file)
            rc, s = fly.finish(20)
            src, ss = sitl.finish(10)
    assert up["n"] > 200 and down["n"] > 300  # the injections happened mid-flight
    assert rc == 0 and s["ok"], s["reason"]
    assert src == 0 and ss["ok"] and ss["reason"] == "duration 2 s reached"
    assert ss["commands_applied"] == 501 and ss["commands_stale"] == 0  # neither injection got through
    assert ss["link"]["signature_failures"] == 1 and ss["link"]["replayed"] == 1
    assert s["link"]["replayed"] >= 1 and s["repeats_answered"] == 0 and s["nav_rejected"]["backwards"] == 0


def test_key_on_the_sitl_only_unsigned_companion_is_never_obeyed(tmp_path, key_file):
    """An unsigned heartbeat completes no handshake: the signed SITL never binds the companion, so it sends
    it nothing, and its requests change no state."""
    with Procs() as ps:
        sitl, port = ps.sitl(tmp_path, "--scenario", "hover", "--lockstep", "--duration", "2",
                             "--signing-key", key_file)
        fly = ps.fly(port, "--duration", "2", "--wait", "2.5")
        rc, s = fly.finish(10)
        sitl.signal(signal.SIGTERM)
        src, ss = sitl.finish(10)
    assert src == 130 and ss["reason"] == "interrupted" and not events(ss, "arm")  # SIGTERM: 130
    assert ss["commands_applied"] == 0 and ss["sim_time_s"] == 0.0 and ss["companions"] == 0
    assert ss["link"]["unsigned_rejected"] >= 2  # its heartbeats
    assert ss["link"]["frames_received"] == 0
    assert rc == 1 and s["reason"] == f"no board heartbeat on udpout:127.0.0.1:{port} within 2.5 s"
    assert s["samples"] == 0 and s["link"]["frames_received"] == 0


def test_key_on_the_companion_only_never_finds_the_board(tmp_path, key_file):
    with Procs() as ps:
        sitl, port = ps.sitl(tmp_path, "--scenario", "hover", "--lockstep", "--duration", "2")
        fly = ps.fly(port, "--duration", "2", "--wait", "2.5", "--signing-key", key_file)
        rc, s = fly.finish(10)
        sitl.signal(signal.SIGTERM)
        src, ss = sitl.finish(10)
    assert rc == 1 and s["reason"] == f"no board heartbeat on udpout:127.0.0.1:{port} within 2.5 s"
    assert f"fcstack fly: {s['reason']}" in fly.stderr
    assert s["link"]["frames_received"] == 0  # the unsigned SITL never bound it: it sent it nothing
    assert ss["link"]["signed_unexpected"] >= 2 and ss["companions"] == 0
    assert ss["commands_applied"] == 0 and not events(ss, "arm")
