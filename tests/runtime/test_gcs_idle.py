"""Ground stations served in the loop's idle time: a board sample is always taken first, ground-station
requests and telemetry are served while the loop waits, an event's text reaches them whole."""

from __future__ import annotations

import socket
import time

from pymavlink.dialects.v20 import common as mavlink

from fcstack.link.codec import MavlinkCodec
from fcstack.runtime.gcs import GcsLink, GroundStations
from fcstack.runtime.idle import IdleWork
from fcstack.transport import open_gcs_link, open_link
from fcstack.vehicle.groundlink import GroundLink

M = mavlink
TEXT = "failsafe: no ground-station heartbeat for 5 s while in a ground-station mode: hold, then land in 10 s"


class Status:
    armed, custom_mode, base_mode, landed_state = False, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 1
    nav, nav_ok, board_ok, reference, origin, home_ned_m, rotor_rad_s, errors = None, True, True, None, None, None, None, {}


class Vehicle:
    def __init__(self):
        self.outbox, self.heartbeats = [], []

    def handle(self, msg, sender, now_s):
        return []

    def gcs_heartbeat(self, now_s):
        self.heartbeats.append(now_s)

    def status(self):
        return Status()


def udp() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(2.0)
    return s


def drain(sock: socket.socket) -> list:
    codec, out = MavlinkCodec(255, 190), []
    sock.settimeout(0.0)
    try:
        while True:
            out += codec.feed(sock.recvfrom(65536)[0])
    except BlockingIOError:
        pass
    finally:
        sock.settimeout(2.0)
    return out


def rig():
    board, gcs = udp(), udp()
    link = open_link(f"udpout:127.0.0.1:{board.getsockname()[1]}")
    glink = open_gcs_link("udpin:127.0.0.1:0")
    vehicle = Vehicle()
    ground = GroundLink(vehicle, vehicle.status, time.monotonic(), capabilities=0)
    stations = GroundStations([GcsLink("gcs", glink, ground, None)], vehicle, time.monotonic)
    return board, gcs, link, glink, vehicle, stations


def test_a_waiting_board_sample_goes_first_and_ground_stations_are_served_while_the_loop_waits():
    board, gcs, link, glink, vehicle, stations = rig()
    idle = IdleWork(link, stations.work, wake=stations.wake)
    me = MavlinkCodec(255, 190)
    try:
        link.send(b"hello")  # the board learns our address
        board_addr = board.recvfrom(100)[1]
        gcs.sendto(me.encode(M.MAVLink_timesync_message(0, 42)), glink.local_address)
        board.sendto(b"sample", board_addr)
        time.sleep(0.05)
        assert idle.recv(1.0) == b"sample"  # taken before the ground station's request
        assert drain(gcs) == []
        t0 = time.monotonic()
        assert idle.recv(0.3) == b""  # no sample: the wait serves the ground station meanwhile
        assert time.monotonic() - t0 >= 0.29
        got = drain(gcs)
        kinds = [m.get_type() for m in got]
        assert kinds[0] == "TIMESYNC" and got[0].ts1 == 42  # the answer ahead of the telemetry
        assert "HEARTBEAT" in kinds and "SYS_STATUS" in kinds
        # A request arriving during the wait is answered within it, and a sample arriving ends the wait.
        gcs.sendto(me.encode(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3)), glink.local_address)
        board.sendto(b"next", board_addr)
        assert idle.recv(1.0) == b"next"
        assert idle.recv(0.05) == b""
        assert len(vehicle.heartbeats) == 1
    finally:
        for x in (board, gcs, link, glink):
            x.close()


def test_an_event_reaches_every_ground_station_whole():
    board, gcs, link, glink, vehicle, stations = rig()
    me = MavlinkCodec(255, 190)
    try:
        gcs.sendto(me.encode(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, 8, 0, 0, 0, 3)), glink.local_address)
        time.sleep(0.05)
        stations.texts.append((M.MAV_SEVERITY_CRITICAL, TEXT))
        while stations.work():
            pass
        texts = [m for m in drain(gcs) if m.get_type() == "STATUSTEXT"]
        assert "".join(m.text for m in texts) == TEXT
        assert len(texts) == 3 and {m.id for m in texts} == {texts[0].id} and texts[0].id != 0
        assert [m.chunk_seq for m in texts] == [0, 1, 2] and all(m.severity == M.MAV_SEVERITY_CRITICAL for m in texts)
    finally:
        for x in (board, gcs, link, glink):
            x.close()


class Faulty(Vehicle):
    def handle(self, msg, sender, now_s):
        raise ZeroDivisionError("a fault in the vehicle's handler")


def test_a_message_whose_handling_fails_is_answered_failed_and_the_flight_goes_on():
    board, gcs, link, glink, _, _ = rig()
    vehicle, events = Faulty(), []
    ground = GroundLink(vehicle, vehicle.status, time.monotonic(), capabilities=0)
    stations = GroundStations([GcsLink("gcs", glink, ground, None)], vehicle, time.monotonic,
                              log_event=lambda now, kind, text: events.append((kind, text)))
    me = MavlinkCodec(255, 190)
    try:
        arm = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        gcs.sendto(me.encode(arm), glink.local_address)
        gcs.sendto(me.encode(M.MAVLink_timesync_message(0, 7)), glink.local_address)
        time.sleep(0.05)
        while stations.work():
            pass
        got = drain(gcs)
        acks = [m for m in got if m.get_type() == "COMMAND_ACK"]
        assert [(a.command, a.result) for a in acks] == [(M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_RESULT_FAILED)]
        assert any(m.get_type() == "TIMESYNC" and m.ts1 == 7 for m in got)  # the next message is still served
        said = "".join(m.text for m in got if m.get_type() == "STATUSTEXT")
        assert "COMMAND_LONG from 255/190 not handled: ZeroDivisionError" in said
        assert [kind for kind, text in events if "not handled" in text] == ["error"]
        assert stations.summary()["gcs"]["handler_errors"] == 1
    finally:
        for x in (board, gcs, link, glink):
            x.close()
