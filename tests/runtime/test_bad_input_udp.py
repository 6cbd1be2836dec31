"""Bad input over real UDP sockets against real ``fcstack`` processes.

1. The test plays the board (a BoardCore behind a raw UDP socket) for ``fcstack fly`` and sends junk
   after every sample from the same address; after 1 s of flight it stops the samples (junk goes on):
   the companion must disarm within 100 ms + one period and exit non-zero.
2. ``fcstack sitl`` and ``fcstack fly`` fly a real-time hover while a third socket sprays the
   companion's port with 10,000 datagrams in one second.
"""

from __future__ import annotations

import math
import random
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink
from runtime_procs import STARTUP_S, Procs, seconds_in, udp_ports_of
from runtime_rig import Rig

from fcstack.config import load_scenario, load_vehicle
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.sim.metrics import TruthGrader
from fcstack.trajectory import make_reference
from fcstack.transport import open_link
from sitl.board import BoardCore

pytestmark = pytest.mark.process

PERIOD_S = 0.004
# Scheduling slack on top of the contract's bounds: a loaded 2-core machine wakes a process late.
SLACK_S = 0.003


class JunkyBoardLink:
    """The board's UDP link: junk from the same address after every sample; samples cut after ``cut_at_s``."""

    def __init__(self, link, board: BoardCore, cut_at_s: float):
        self.link, self.board, self.cut_at_s = link, board, cut_at_s
        self.forge = MavlinkCodec(*BOARD)
        self.stranger = MavlinkCodec(2, 1)
        self.spy = MavlinkCodec(0, 0, monitor=True)
        self.rng = random.Random(5)
        self.received: list[tuple[float, object]] = []  # (monotonic, message) from the companion
        self.k = 0
        self.cut = False
        self.last_sample_s: float | None = None

    def junk(self, stamp: int, genuine: bytes) -> bytes:
        f, kinds = self.forge, 8 if self.cut else 10  # once cut, nothing that could pass for a sample
        kind = self.k % kinds
        self.k += 1
        if kind == 0:
            return bytes(self.rng.randrange(256) for _ in range(self.rng.randrange(1, 100)))
        if kind == 1:
            return genuine[:20]
        if kind == 2:
            b = bytearray(f.attitude_quaternion(stamp, (0.0, 1.0, 0.0, 0.0), (9.0, 9.0, 9.0)))
            b[14] ^= 0x5A
            return bytes(b)
        if kind == 3:
            s = self.stranger
            return (s.attitude_quaternion(stamp, (0.0, 1.0, 0.0, 0.0), (9.0, 9.0, 9.0))
                    + s.local_position_ned(stamp, (50.0, 50.0, 50.0), (9.0, 9.0, 9.0)) + s.heartbeat(2, 3, 0, 0))
        if kind == 4:
            return (f.attitude_quaternion(stamp, (math.nan, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
                    + f.local_position_ned(stamp, (math.inf, 0.0, 0.0), (0.0, 0.0, 0.0)))
        if kind == 5:
            return f.attitude_quaternion(stamp, (2.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        if kind == 6:
            return (f.attitude_quaternion(stamp, (1.0, 0.0, 0.0, 0.0), (0.0, math.inf, 0.0))
                    + f.local_position_ned(stamp, (0.0, 0.0, 0.0), (math.nan, 0.0, 0.0)))
        if kind == 7:
            return f.local_position_ned(stamp + 1, (100.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # no attitude to pair
        if kind == 8:  # well formed but older than the stream: backwards
            return (f.attitude_quaternion(stamp - 8, (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0))
                    + f.local_position_ned(stamp - 8, (100.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
        return genuine  # the same datagram twice: a repeat

    def send(self, data: bytes) -> None:
        stamp = Rig.sample_stamp(data)
        if stamp is None:
            self.link.send(data)
            return
        if self.board.armed and self.board.world.t_s >= self.cut_at_s:
            self.cut = True
        if not self.cut:
            self.link.send(data)
            self.last_sample_s = time.monotonic()
        self.link.send(self.junk(stamp, data))

    def bind_sender(self) -> None:
        self.link.bind_sender()

    def recv(self, timeout_s):
        data = self.link.recv(timeout_s)
        if data:
            t = time.monotonic()
            self.received += [(t, m) for m in self.spy.feed(data)]
        return data


def serve(link, board: BoardCore, deadline_s: float) -> None:
    """The loop of ``fcstack sitl`` (fcstack.runtime.loop.run), bounded in wall time."""
    while not board.done and time.monotonic() < deadline_s:
        due = board.poll(time.monotonic())
        for d in board.outbox:
            link.send(d)
        board.outbox.clear()
        data = link.recv(max(0.0, min(due, deadline_s) - time.monotonic()))
        if data:
            board.receive(data, time.monotonic())
            if board.peer_ok:
                link.bind_sender()  # the companion completed its handshake: serve it alone
            for d in board.outbox:
                link.send(d)
            board.outbox.clear()


def test_fly_keeps_flying_through_junk_and_disarms_when_samples_stop():
    with Procs() as ps, open_link("udpin:127.0.0.1:0") as link:
        fly = ps.fly(link.local_address[1], "--duration", "5", "--real-time")
        grader = TruthGrader(make_reference(load_scenario("hover").trajectory))
        board = BoardCore(load_vehicle(), load_scenario("hover"), False, time.monotonic(), 10.0, tap=grader)
        junky = JunkyBoardLink(link, board, cut_at_s=1.0)
        serve(junky, board, time.monotonic() + 15.0)
        rc, s = fly.finish(10)

    # Flew on the good samples while the junk was dropped and counted.
    assert rc == 1 and s["ok"] is False
    assert s["reason"].startswith("navigation lost: no complete sample for") and "limit 0.1 s" in s["reason"]
    assert "fcstack fly: navigation lost" in fly.stderr
    assert s["samples"] == 250 and s["tracking_vs_received_nav"]["pos_err_max_m"] < 1e-5
    link_c, nav = s["link"], s["nav_rejected"]
    assert link_c["crc_errors"] > 0 and link_c["parse_errors"] > 0 and link_c["wrong_source"] > 0
    for counter in ("non_finite", "bad_quaternion_norm", "backwards", "unpaired", "repeats"):
        assert nav[counter] > 0, counter
    b = board.summary()
    assert b["commands_rejected"] == {} and grader.summary()["pos_err_max_m"] < 1e-5
    assert b["reason"].startswith("disarmed by the companion")

    # Every command was finite and in range; none came after the disarm.
    commands = [(t, m) for t, m in junky.received if type(m).id == mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS]
    disarms = [t for t, m in junky.received if type(m).id == mavlink.MAVLINK_MSG_ID_COMMAND_LONG and m.param1 == 0]
    assert len(commands) >= 250 and disarms
    assert all(all(math.isfinite(w) and 0.0 <= w <= 1000.0 for w in m.actuator[:4]) for _, m in commands)
    assert all(t < disarms[0] for t, _ in commands)
    reaction_s = disarms[0] - junky.last_sample_s
    detected_s = seconds_in(s["reason"], r"for ([0-9.]+) s")
    print(f"navigation watchdog: detected after {detected_s:.3f} s, disarm seen {reaction_s * 1e3:.1f} ms "
          "after the last good sample")
    assert 0.1 <= detected_s <= 0.1 + PERIOD_S
    assert 0.1 <= reaction_s <= 0.1 + PERIOD_S + SLACK_S


def spray_datagrams(n: int) -> list[bytes]:
    """Junk that is unusable by itself: noise, CRC errors, strangers, bad values, old stamps, cut frames."""
    forge = MavlinkCodec(*BOARD)
    strangers = [MavlinkCodec(2, 1), MavlinkCodec(1, 2), MavlinkCodec(*COMPANION)]
    rng = random.Random(9)
    out = []
    for k in range(n):
        kind = k % 8
        if kind == 0:
            d = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200)))
        elif kind == 1:
            b = bytearray(forge.local_position_ned(k, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0)))
            b[12] ^= 0xFF
            d = bytes(b)
        elif kind == 2:
            c = strangers[k % 3]
            d = c.attitude_quaternion(k, (1.0, 0.0, 0.0, 0.0), (9.0, 9.0, 9.0)) + c.local_position_ned(
                k, (50.0, 50.0, 50.0), (9.0, 9.0, 9.0))
        elif kind == 3:
            d = strangers[k % 3].heartbeat(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0)
        elif kind == 4:
            d = (forge.attitude_quaternion(0, (math.nan, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
                 + forge.local_position_ned(0, (math.inf, 0.0, 0.0), (0.0, 0.0, 0.0)))
        elif kind == 5:
            d = forge.attitude_quaternion(0, (0.5, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        elif kind == 6:
            d = (forge.attitude_quaternion(0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
                 + forge.local_position_ned(0, (100.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
        else:
            d = forge.local_position_ned(0, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0))[:25]
        out.append(d)
    return out


def test_real_time_flight_survives_10000_foreign_datagrams_in_one_second_on_the_companion_port(tmp_path):
    n = 10_000
    spray = spray_datagrams(n)
    with Procs() as ps:
        sitl, port = ps.sitl(tmp_path, "--scenario", "hover", "--duration", "30")
        fly = ps.fly(port, "--duration", "2.5", "--no-gcs")  # its one UDP port is the board link's
        fly.wait_line("arming", STARTUP_S)
        ports = udp_ports_of(fly.pid)
        assert len(ports) == 1
        time.sleep(0.3)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            t0 = time.monotonic()
            for i in range(0, n, 50):
                for d in spray[i:i + 50]:
                    sock.sendto(d, ("127.0.0.1", ports[0]))
                pause = t0 + (i + 50) / n - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
            spray_s = time.monotonic() - t0
        rc, s = fly.finish(15)
        src, ss = sitl.finish(10)

    assert spray_s < 1.2
    assert rc == 0 and s["ok"], s["reason"]
    assert src == 0 and ss["ok"] and ss["reason"].startswith("disarmed by the companion")
    assert s["samples"] == s["commands_sent"] == ss["commands_applied"] == round(2.5 * 250) + 1
    assert ss["commands_rejected"] == {} and ss["truth"]["pos_err_max_m"] < 1e-5
    link_c, nav = s["link"], s["nav_rejected"]
    # The companion hears only the SITL's address: every sprayed datagram is dropped unread (a datagram
    # lost by the kernel would show here as a missing count; loopback should lose none).
    assert link_c["dropped_foreign"] == n
    assert link_c["wrong_source"] == link_c["crc_errors"] == link_c["parse_errors"] == 0
    assert nav["non_finite"] == nav["bad_quaternion_norm"] == nav["backwards"] == 0
    print(f"10,000 datagrams in {spray_s:.3f} s: period jitter p50/p99/max "
          f"{s['period_jitter_us']['p50']:.0f}/{s['period_jitter_us']['p99']:.0f}/{s['period_jitter_us']['max']:.0f} us, "
          f"latency p50/p99 {s['latency_us']['p50']:.0f}/{s['latency_us']['p99']:.0f} us")


def test_sitl_obeys_no_other_address_than_the_companion(tmp_path):
    """A stranger on another port sends well-formed companion frames (disarm, full throttle, NaN)."""
    impostor = MavlinkCodec(*COMPANION)
    frames = [impostor.command_long_arm(False, *BOARD), impostor.actuator_output_status(0, (1000.0,) * 4),
              impostor.actuator_output_status(4, (math.nan,) * 4)]
    n = 3000
    with Procs() as ps:
        sitl, port = ps.sitl(tmp_path, "--scenario", "hover", "--duration", "30")
        fly = ps.fly(port, "--duration", "2")
        fly.wait_line("arming", STARTUP_S)
        time.sleep(0.3)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            t0 = time.monotonic()
            for i in range(0, n, 30):
                for k in range(i, i + 30):
                    sock.sendto(frames[k % 3], ("127.0.0.1", port))
                pause = t0 + (i + 30) / (2 * n) - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
        rc, s = fly.finish(15)
        src, ss = sitl.finish(10)
    assert rc == 0 and s["ok"], s["reason"]
    assert src == 0 and ss["reason"].startswith("disarmed by the companion at t = 2.0")
    assert ss["link"]["dropped_foreign"] == n
    assert ss["commands_rejected"] == {} and ss["commands_applied"] == s["commands_sent"] == 501
    assert ss["truth"]["pos_err_max_m"] < 1e-5
