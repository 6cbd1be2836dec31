"""Cost of the link layer against plain pymavlink: ``python tests/link/bench_link.py`` from the repo root.

Prints microseconds per call (best of 5 ``timeit`` repeats) for every encoder and for parsing the
frame it produced, then NavAssembler.push, signing and a UDP loopback round trip.
"""

import sys
import timeit
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from fcstack.link import open_link  # noqa: E402
from fcstack.link.codec import MavlinkCodec
from fcstack.link.nav import NavAssembler
from fcstack.link.signing import MavlinkSigning

Q, W = (0.9238795, 0.0, 0.3826834, 0.0), (0.01, -0.02, 0.5)
ACT = [110.5, 220.25, 330.0, 999.9]


def us(fn, number=20000):
    return min(timeit.repeat(fn, number=number, repeat=5)) / number * 1e6


def cases(codec):
    return {
        "heartbeat": (lambda: codec.heartbeat(2, 3, 0, 0, 4),
                      lambda: mavlink.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3)),
        "attitude_quaternion": (lambda: codec.attitude_quaternion(4000, Q, W),
                                lambda: mavlink.MAVLink_attitude_quaternion_message(4000, *Q, *W, [0.0] * 4)),
        "local_position_ned": (lambda: codec.local_position_ned(4000, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3)),
                               lambda: mavlink.MAVLink_local_position_ned_message(4000, 1.0, 2.0, 3.0, 0.1, 0.2, 0.3)),
        "raw_rpm": (lambda: codec.raw_rpm(3, 9549.3), lambda: mavlink.MAVLink_raw_rpm_message(3, 9549.3)),
        "actuator_output_status": (
            lambda: codec.actuator_output_status(4000, ACT),
            lambda: mavlink.MAVLink_actuator_output_status_message(4_000_000, 15, ACT + [0.0] * 28)),
        "command_long_arm": (
            lambda: codec.command_long_arm(True, 1, 1),
            lambda: mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)),
        "command_ack": (lambda: codec.command_ack(400, 0), lambda: mavlink.MAVLink_command_ack_message(400, 0)),
        "statustext": (lambda: codec.statustext("command watchdog: motors off", 2),
                       lambda: mavlink.MAVLink_statustext_message(2, b"command watchdog: motors off")),
    }


def main() -> None:
    print(f"{'message':24s} {'bytes':>5s}  {'pack: pymavlink':>15s} {'fcstack':>8s}   "
          f"{'parse: parse_buffer':>19s} {'feed':>6s}   (us)")
    mav = mavlink.MAVLink(None, 1, 191)
    for name, (ours, theirs) in cases(MavlinkCodec(1, 191)).items():
        frame = theirs().pack(mav)
        pm_rx, rx = mavlink.MAVLink(None, 1, 1), MavlinkCodec(1, 1)
        pack_us = us(lambda theirs=theirs: theirs().pack(mav))
        parse_us = us(lambda pm_rx=pm_rx, frame=frame: pm_rx.parse_buffer(frame))
        feed_us = us(lambda rx=rx, frame=frame: rx.feed(frame))
        print(f"{name:24s} {len(frame):5d}  {pack_us:15.2f} {us(ours):8.2f}   {parse_us:19.2f} {feed_us:6.2f}")

    key = bytes(range(32))
    tx_signed = MavlinkCodec(1, 191, signing=MavlinkSigning(key))
    rx_signed = MavlinkCodec(1, 1, signing=MavlinkSigning(key))
    frames = [tx_signed.actuator_output_status(i, ACT) for i in range(50_000)]
    it = iter(frames)
    print(f"signed actuator_output_status: encode {us(lambda: tx_signed.actuator_output_status(1, ACT)):.2f} us, "
          f"feed {us(lambda: rx_signed.feed(next(it)), number=10_000):.2f} us")

    codec = MavlinkCodec(1, 1)
    rx = MavlinkCodec(1, 191)
    wire = b"".join(codec.attitude_quaternion(t, Q, W) + codec.local_position_ned(t, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3))
                    for t in range(50_000))
    msgs = iter(rx.feed(wire))
    nav = NavAssembler()
    print(f"NavAssembler.push, one attitude + one position -> NavSample: "
          f"{us(lambda: (nav.push(next(msgs)), nav.push(next(msgs))), number=5000):.2f} us")

    with open_link("udpin:127.0.0.1:0") as board, open_link(f"udpout:127.0.0.1:{board.local_address[1]}") as comp:
        frame = codec.actuator_output_status(4, ACT)

        def round_trip():
            comp.send(frame)
            board.recv(1.0)
            board.send(frame)
            comp.recv(1.0)

        print(f"UDP loopback round trip, raw transports: {us(round_trip, number=5000):.2f} us")


if __name__ == "__main__":
    main()
