"""The board link without I/O: a MAVLink 2 codec (bytes in, messages out), navigation-sample assembly, the
board's motor-command check and signing. Transports live in ``fcstack.transport``.

Typical use (companion side)::

    codec = MavlinkCodec(*COMPANION, peer=BOARD)       # fcstack.core.wire
    nav = NavAssembler()
    for msg in codec.feed(datagram):
        sample = nav.push(msg)
"""
