"""MAVLink 2 message signing with a shared 32-byte key, hardened against timestamp poisoning.

pymavlink 2.4.50's ``check_signature`` stores a frame's timestamp for its stream *before* it checks
the HMAC, so a single forged frame with a huge timestamp makes every later genuine frame look like a
replay. Here the HMAC is checked first, and the per-(sysid, compid, link_id) timestamps only move
after a good signature; pymavlink's own signing state is never used.

Timestamps are in 10 us units since 2015-01-01 00:00:00 UTC (MAVLink 2 signing spec).
"""

from __future__ import annotations

import enum
import hashlib
import hmac
from collections.abc import Callable

from fcstack.core.wire import SIGNING_KEY_LEN as KEY_LEN

_EPOCH_2015_UNIX_S = 1420070400
_TICKS_PER_S = 100_000
# A stream not seen before is accepted only if its timestamp is at most a minute behind ours (spec).
_NEW_STREAM_MAX_LAG_TICKS = 60 * _TICKS_PER_S


class SignatureVerdict(enum.Enum):
    OK = "ok"
    BAD_SIGNATURE = "bad_signature"
    REPLAYED = "replayed"


def unix_to_ticks(unix_s: float) -> int:
    """Unix time in seconds as a signing timestamp (10 us units since 2015-01-01)."""
    return int((unix_s - _EPOCH_2015_UNIX_S) * _TICKS_PER_S)


class MavlinkSigning:
    """Signs outgoing frames and verifies incoming ones for one key and one outgoing ``link_id``.

    ``clock_s`` returns Unix time in seconds: the caller passes its wall clock (``time.time``) or a test clock.
    """

    __slots__ = ("link_id", "_clock_s", "_key_hash", "_tx_ticks", "_stream_ticks", "_link_id_byte")

    def __init__(self, key: bytes, clock_s: Callable[[], float], link_id: int = 0) -> None:
        if len(key) != KEY_LEN:
            raise ValueError(f"signing key must be {KEY_LEN} bytes, got {len(key)}")
        if not 0 <= link_id <= 255:
            raise ValueError(f"signing link_id must be 0..255, got {link_id}")
        self.link_id = link_id
        self._link_id_byte = bytes((link_id,))
        self._clock_s = clock_s
        # The key is hashed once; each frame then costs one copy() and one update().
        self._key_hash = hashlib.sha256(key)
        self._tx_ticks = 0
        self._stream_ticks: dict[tuple[int, int, int], int] = {}

    def _now_ticks(self) -> int:
        return max(self._tx_ticks, unix_to_ticks(self._clock_s()))

    def sign(self, frame: bytes) -> bytes:
        """Append link id, timestamp and signature to a complete frame (signed flag already set, CRC done)."""
        ticks = unix_to_ticks(self._clock_s())
        if ticks <= self._tx_ticks:
            ticks = self._tx_ticks + 1
        self._tx_ticks = ticks
        head = frame + self._link_id_byte + ticks.to_bytes(6, "little")
        h = self._key_hash.copy()
        h.update(head)
        return head + h.digest()[:6]

    def verify(self, frame: bytes, sysid: int, compid: int) -> SignatureVerdict:
        """Check one complete signed frame; stream state changes only if the signature is genuine."""
        h = self._key_hash.copy()
        h.update(frame[:-6])
        if not hmac.compare_digest(h.digest()[:6], frame[-6:]):
            return SignatureVerdict.BAD_SIGNATURE
        ticks = int.from_bytes(frame[-12:-6], "little")
        stream = (sysid, compid, frame[-13])
        last = self._stream_ticks.get(stream)
        if last is None:
            if ticks + _NEW_STREAM_MAX_LAG_TICKS < self._now_ticks():
                return SignatureVerdict.REPLAYED
        elif ticks <= last:
            return SignatureVerdict.REPLAYED
        self._stream_ticks[stream] = ticks
        # Spec: our next timestamp is at least the newest authentic one seen (a peer without a clock).
        if ticks > self._tx_ticks:
            self._tx_ticks = ticks
        return SignatureVerdict.OK
