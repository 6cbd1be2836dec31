"""Navigation samples from the wire.

``NavAssembler`` pairs ATTITUDE_QUATERNION and LOCAL_POSITION_NED carrying the same ``time_boot_ms``
into one ``NavSample``. Anything unusable is dropped and counted by reason, never raised:
non-finite values, a quaternion whose norm is off by more than ``QUAT_NORM_TOL`` (within it, the
quaternion is renormalised), stamps going backwards, halves that never found their partner.

A half that fails a check poisons its stamp: its other half (already waiting, or still to come) is
never paired, so a forged or corrupted half cannot complete a sample with a genuine one. On datagram
links (``new_datagram``) pairing and poisoning are confined to one datagram.

A complete pair whose stamp equals the last completed sample is a lockstep re-send (the SITL repeats
the pending sample after 100 ms without an answer): it comes back as ``Repeat`` so the caller re-sends
the answer it already computed instead of stepping its controller again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from pymavlink.dialects.v20 import common as mavlink

from fcstack.core.params import DEFAULT_NAV_LIMITS, NavLimits
from fcstack.core.types import NavSample
from fcstack.core.wire import QUAT_NORM_TOL

_ATT_ID = mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
_POS_ID = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_isfinite = math.isfinite


def unit_quaternion(q0: float, q1: float, q2: float, q3: float) -> tuple[float, float, float, float] | None:
    """The received quaternion divided by its norm, or None if the norm is off by more than QUAT_NORM_TOL.

    float32 on the wire: the norm is almost never exactly 1, so it always divides. The in-process
    simulation uses this same function, which is what keeps it bit-exact with a flight over MAVLink.
    """
    norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    if not abs(norm - 1.0) <= QUAT_NORM_TOL:
        return None
    return (q0 / norm, q1 / norm, q2 / norm, q3 / norm)


@dataclass(frozen=True, slots=True)
class Repeat:
    """The sample stamped ``time_boot_ms`` arrived again after it had already been completed."""

    time_boot_ms: int


@dataclass(slots=True)
class NavCounters:
    samples: int = 0  # NavSamples produced
    repeats: int = 0  # Repeat results produced
    non_finite: int = 0
    bad_quaternion_norm: int = 0
    backwards: int = 0  # stamp older than one already seen
    unpaired: int = 0  # half replaced or made stale before its partner arrived
    duplicate: int = 0  # same kind and same stamp as a half still waiting
    future: int = 0  # stamped further ahead than the time since the last sample allows
    implausible: int = 0  # a value beyond the vehicle's navigation limits
    poisoned: int = 0  # a half whose stamp had a rejected or conflicting half: never paired

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class NavAssembler:
    """Feed every received message to ``push``; other message types are ignored (return ``None``)."""

    __slots__ = ("counters", "_att", "_pos", "_rep_att", "_rep_pos", "_newest_ms", "_last_ms", "_bad_ms",
                 "_pos_max", "_vel_max", "_rate_max")

    def __init__(self, limits: NavLimits = DEFAULT_NAV_LIMITS) -> None:
        self.counters = NavCounters()
        self._pos_max, self._vel_max, self._rate_max = limits.position_m, limits.velocity_m_s, limits.rate_rad_s
        self.reset()

    def reset(self) -> None:
        """Forget all stamps (the other end restarted its clock); counters are kept."""
        # Pending halves: (time_boot_ms, vec_a, vec_b) or None.
        self._att: tuple | None = None
        self._pos: tuple | None = None
        # Which halves of a re-send of the last completed sample have arrived.
        self._rep_att = False
        self._rep_pos = False
        self._newest_ms = -1  # newest stamp accepted so far
        self._last_ms = -1  # stamp of the last completed sample
        self._bad_ms = -1  # a stamp with a rejected or conflicting half: its other half is never paired

    @property
    def last_time_boot_ms(self) -> int | None:
        """Stamp of the last completed sample."""
        return self._last_ms if self._last_ms >= 0 else None

    def push(self, msg: mavlink.MAVLink_message, max_stamp_ms: int | None = None) -> NavSample | Repeat | None:
        """``max_stamp_ms``: the latest stamp the caller finds plausible now. A half stamped beyond it is
        dropped (``future``) before it can make every genuine sample after it look like it went back."""
        # The class attribute: STATUSTEXT and others have a payload field called ``id``.
        msg_id = type(msg).id
        if msg_id != _ATT_ID and msg_id != _POS_ID:
            return None
        c = self.counters
        t_ms = msg.time_boot_ms
        if max_stamp_ms is not None and t_ms > max_stamp_ms:
            c.future += 1
            return None
        if t_ms == self._bad_ms:
            c.poisoned += 1
            return None
        if msg_id == _ATT_ID:
            q0, q1, q2, q3 = msg.q1, msg.q2, msg.q3, msg.q4
            p, q, r = msg.rollspeed, msg.pitchspeed, msg.yawspeed
            if not (_isfinite(q0) and _isfinite(q1) and _isfinite(q2) and _isfinite(q3)
                    and _isfinite(p) and _isfinite(q) and _isfinite(r)):
                c.non_finite += 1
                return self._poison(t_ms)
            lim = self._rate_max
            if not (-lim <= p <= lim and -lim <= q <= lim and -lim <= r <= lim):
                c.implausible += 1
                return self._poison(t_ms)
            unit = unit_quaternion(q0, q1, q2, q3)
            if unit is None:
                c.bad_quaternion_norm += 1
                return self._poison(t_ms)
            return self._half(True, t_ms, unit, (p, q, r))
        x, y, z, vx, vy, vz = msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz
        if not (_isfinite(x) and _isfinite(y) and _isfinite(z)
                and _isfinite(vx) and _isfinite(vy) and _isfinite(vz)):
            c.non_finite += 1
            return self._poison(t_ms)
        lp, lv = self._pos_max, self._vel_max
        if not (-lp <= x <= lp and -lp <= y <= lp and -lp <= z <= lp
                and -lv <= vx <= lv and -lv <= vy <= lv and -lv <= vz <= lv):
            c.implausible += 1
            return self._poison(t_ms)
        return self._half(False, t_ms, (x, y, z), (vx, vy, vz))

    def new_datagram(self) -> None:
        """On a datagram link the board sends both halves of a sample in one datagram: halves never pair
        across datagrams, so a forged half in one cannot complete a genuine half in another."""
        c = self.counters
        if self._att is not None:
            c.unpaired += 1
        if self._pos is not None:
            c.unpaired += 1
        if self._rep_att or self._rep_pos:
            c.unpaired += 1
        self._att = self._pos = None
        self._rep_att = self._rep_pos = False
        self._bad_ms = -1

    def _poison(self, t_ms: int) -> None:
        """A half stamped ``t_ms`` was refused: its other half, pending or to come, must not pair."""
        self._bad_ms = t_ms
        if self._att is not None and self._att[0] == t_ms:
            self._att = None
            self.counters.poisoned += 1
        if self._pos is not None and self._pos[0] == t_ms:
            self._pos = None
            self.counters.poisoned += 1
        return None

    def _half(self, is_att: bool, t_ms: int, a: tuple, b: tuple) -> NavSample | Repeat | None:
        c = self.counters
        if t_ms == self._last_ms and self._newest_ms == t_ms:
            return self._repeat_half(is_att, t_ms)
        if t_ms < self._newest_ms or t_ms <= self._last_ms:
            c.backwards += 1
            return None
        if self._rep_att or self._rep_pos:
            # A re-send that never completed; the stream has moved on.
            c.unpaired += 1
            self._rep_att = self._rep_pos = False
        self._newest_ms = t_ms
        mine, other = (self._att, self._pos) if is_att else (self._pos, self._att)
        if mine is not None:
            if mine[0] == t_ms:
                c.duplicate += 1
                if mine[1] != a or mine[2] != b:  # two different halves for one stamp: trust neither
                    return self._poison(t_ms)
                return None
            c.unpaired += 1
        if other is not None and other[0] == t_ms:
            self._att = self._pos = None
            self._last_ms = t_ms
            c.samples += 1
            if is_att:
                return NavSample(t_ms, other[1], other[2], a, b)
            return NavSample(t_ms, a, b, other[1], other[2])
        if other is not None:
            # Older than this stamp (newer ones are rejected above): its partner is not coming.
            c.unpaired += 1
            other = None
        half = (t_ms, a, b)
        if is_att:
            self._att, self._pos = half, other
        else:
            self._pos, self._att = half, other
        return None

    def _repeat_half(self, is_att: bool, t_ms: int) -> Repeat | None:
        c = self.counters
        if is_att:
            if self._rep_att:
                c.duplicate += 1
            self._rep_att = True
        else:
            if self._rep_pos:
                c.duplicate += 1
            self._rep_pos = True
        if self._rep_att and self._rep_pos:
            self._rep_att = self._rep_pos = False
            c.repeats += 1
            return Repeat(t_ms)
        return None
