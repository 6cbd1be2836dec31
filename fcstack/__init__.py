"""fcstack: a MAVLink companion flight-control stack for quadrotors.

The controller is the quaternion trajectory linearization controller (TLC); the bundled plant lives in
the ``sitl`` package, the board side of the wire contract in ``firmware_bridge``.
"""

__version__ = "0.1.0"
