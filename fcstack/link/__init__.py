"""The board link: a sans-I/O MAVLink 2 codec, navigation-sample assembly, signing and transports.

Typical use (companion side)::

    from pymavlink.dialects.v20 import common as mavlink
    with open_link("udpout:127.0.0.1:14550") as link:
        codec = MavlinkCodec(*COMPANION, peer=BOARD)
        nav = NavAssembler()
        link.send(codec.heartbeat(mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID))
        for msg in codec.feed(link.recv(0.1)):
            sample = nav.push(msg)
"""

from fcstack.link.codec import BOARD, COMPANION, LinkCounters, MavlinkCodec, Peer
from fcstack.link.errors import LinkClosed, LinkError
from fcstack.link.nav import (
    QUAT_NORM_TOL,
    CommandRejection,
    NavAssembler,
    NavCounters,
    Repeat,
    validate_motor_command,
)
from fcstack.link.signing import KEY_LEN, MavlinkSigning, SignatureVerdict, load_key
from fcstack.link.transport import (
    DEFAULT_BAUD,
    SerialTransport,
    TcpTransport,
    Transport,
    UdpTransport,
    open_link,
)

__all__ = [
    "BOARD",
    "COMPANION",
    "DEFAULT_BAUD",
    "KEY_LEN",
    "QUAT_NORM_TOL",
    "CommandRejection",
    "LinkClosed",
    "LinkCounters",
    "LinkError",
    "MavlinkCodec",
    "MavlinkSigning",
    "NavAssembler",
    "NavCounters",
    "Peer",
    "Repeat",
    "SerialTransport",
    "SignatureVerdict",
    "TcpTransport",
    "Transport",
    "UdpTransport",
    "load_key",
    "open_link",
    "validate_motor_command",
]
