"""The mission protocol as a sans-I/O machine: upload, download, clear, and the plan it keeps.

Upload: MISSION_COUNT -> MISSION_REQUEST_INT per item -> MISSION_ITEM_INT ... -> MISSION_ACK. Every item
is checked as it arrives (command, frame, parameters, sequence); the first bad one ends the upload
with a MISSION_ACK naming the error and leaves the plan as it was. An upload while a mission flies is
kept aside and replaces the plan only when the operator starts it. Download: MISSION_REQUEST_LIST ->
MISSION_COUNT, MISSION_REQUEST_INT -> MISSION_ITEM_INT (the items as uploaded). Only the mission
type MISSION is kept: fence and rally lists download empty and refuse uploads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink

from fcstack.core.types import Vec3
from fcstack.vehicle.geo import GeoOrigin

UPLOAD_TIMEOUT_S = 5.0  # an upload with no item for this long is abandoned
MAX_ITEMS = 500

SUPPORTED_COMMANDS = frozenset((mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_TAKEOFF, mavlink.MAV_CMD_NAV_LAND,
                                mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH))
LOCAL_FRAMES = frozenset((mavlink.MAV_FRAME_LOCAL_NED,))
RELATIVE_FRAMES = frozenset((mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT))
AMSL_FRAMES = frozenset((mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_INT))
INT_FRAMES = frozenset((mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_FRAME_GLOBAL_INT))
MISSION = mavlink.MAV_MISSION_TYPE_MISSION


@dataclass(frozen=True, slots=True)
class MissionItem:
    seq: int
    frame: int
    command: int
    params: tuple[float, float, float, float]
    x: int | float  # as received: degrees * 1e7 (global) or metres * 1e4 (local) in MISSION_ITEM_INT
    y: int | float
    z: float
    is_int: bool  # came as MISSION_ITEM_INT

    def lat_lon_deg(self) -> tuple[float, float]:
        scale = 1e-7 if self.is_int or self.frame in INT_FRAMES else 1.0
        return self.x * scale, self.y * scale

    def local_xy_m(self) -> tuple[float, float]:
        scale = 1e-4 if self.is_int else 1.0
        return self.x * scale, self.y * scale

    def pos_ned_m(self, origin: GeoOrigin | None, home_ned_m: Vec3) -> Vec3:
        """Where the item is, in NED metres; relative altitudes are above home."""
        if self.frame in LOCAL_FRAMES:
            x, y = self.local_xy_m()
            return (x, y, self.z)
        lat, lon = self.lat_lon_deg()
        n, e, _ = origin.ned_from_global(lat, lon, origin.alt_m)
        if self.frame in RELATIVE_FRAMES:
            return (n, e, home_ned_m[2] - self.z)
        return (n, e, origin.alt_m - self.z)


def check_item(item: MissionItem, origin: GeoOrigin | None) -> int | None:
    """The MAV_MISSION_RESULT error of an item, or None when it can be flown."""
    if item.command not in SUPPORTED_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if item.command != mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        if item.frame not in LOCAL_FRAMES | RELATIVE_FRAMES | AMSL_FRAMES:
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        if item.frame not in LOCAL_FRAMES and origin is None:
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME  # a global frame needs the geodetic origin
    p1, p2, _, p4 = item.params
    if item.command == mavlink.MAV_CMD_NAV_WAYPOINT:
        if not (math.isfinite(p1) and p1 >= 0.0):
            return mavlink.MAV_MISSION_INVALID_PARAM1  # hold time, s
        if not (math.isfinite(p2) and p2 >= 0.0):
            return mavlink.MAV_MISSION_INVALID_PARAM2  # acceptance radius, m
    if not (math.isnan(p4) or math.isfinite(p4)):
        return mavlink.MAV_MISSION_INVALID_PARAM4
    if item.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        return None
    if item.frame in LOCAL_FRAMES:
        if not (math.isfinite(item.x) and math.isfinite(item.y)):
            return mavlink.MAV_MISSION_INVALID_PARAM5
    else:
        lat, lon = item.lat_lon_deg()
        if not (math.isfinite(lat) and abs(lat) <= 90.0):
            return mavlink.MAV_MISSION_INVALID_PARAM5
        if not (math.isfinite(lon) and abs(lon) <= 180.0):
            return mavlink.MAV_MISSION_INVALID_PARAM6
    if not math.isfinite(item.z):
        return mavlink.MAV_MISSION_INVALID_PARAM7
    return None


def item_from_message(msg) -> MissionItem:
    is_int = type(msg).id == mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT
    return MissionItem(int(msg.seq), int(msg.frame), int(msg.command),
                       (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4)),
                       msg.x, msg.y, float(msg.z), is_int)


RESULT_NAMES = {v: k for k, v in vars(mavlink).items() if k.startswith("MAV_MISSION_") and isinstance(v, int)
                and k not in ("MAV_MISSION_TYPE_MISSION", "MAV_MISSION_TYPE_FENCE", "MAV_MISSION_TYPE_RALLY",
                              "MAV_MISSION_TYPE_ALL")}


class MissionProtocol:
    """One plan, one upload at a time. ``handle`` returns the replies for the sender and what changed:
    "uploaded" (the plan was replaced), "pending" (kept aside until started), "cleared", or None."""

    def __init__(self, origin: GeoOrigin | None, counters: dict):
        self.origin = origin
        self.counters = counters
        self.plan: tuple[MissionItem, ...] = ()
        self.pending: tuple[MissionItem, ...] | None = None
        self._items: list[MissionItem] | None = None  # an upload in progress
        self._count = 0
        self._peer: tuple[int, int] | None = None
        self._last_s = 0.0
        self.last_error = ""

    @property
    def uploading(self) -> bool:
        return self._items is not None

    def _ack(self, sender, result: int, mission_type: int = MISSION):
        return mavlink.MAVLink_mission_ack_message(sender[0], sender[1], result, mission_type)

    def _refuse(self, sender, result: int, why: str, mission_type: int = MISSION):
        self.counters["mission_refused"] = self.counters.get("mission_refused", 0) + 1
        self.last_error = why
        return [self._ack(sender, result, mission_type)]

    def expire(self, now_s: float) -> str | None:
        """Abandon an upload that stalled; why, if one was."""
        if self._items is not None and now_s - self._last_s > UPLOAD_TIMEOUT_S:
            self._items = None
            self.counters["mission_refused"] = self.counters.get("mission_refused", 0) + 1
            return f"mission upload abandoned: no item for {UPLOAD_TIMEOUT_S:g} s; plan unchanged"
        return None

    def handle(self, msg, sender: tuple[int, int], now_s: float, flying_mission: bool):
        mid = type(msg).id
        mtype = getattr(msg, "mission_type", MISSION)
        if mid == mavlink.MAVLINK_MSG_ID_MISSION_COUNT:
            if mtype != MISSION:
                return self._refuse(sender, mavlink.MAV_MISSION_UNSUPPORTED, "only mission plans are kept (no fence or "
                                    "rally lists)", mtype), None
            if msg.count > MAX_ITEMS:
                return self._refuse(sender, mavlink.MAV_MISSION_NO_SPACE, f"a mission holds at most {MAX_ITEMS} items"), None
            if msg.count == 0:
                return self._clear(sender, flying_mission)
            self._items, self._count, self._peer, self._last_s = [], int(msg.count), sender, now_s
            return [self._request(sender, 0)], None
        if mid in (mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT, mavlink.MAVLINK_MSG_ID_MISSION_ITEM):
            return self._on_item(msg, sender, now_s, flying_mission)
        if mid == mavlink.MAVLINK_MSG_ID_MISSION_CLEAR_ALL:
            if mtype not in (MISSION, mavlink.MAV_MISSION_TYPE_ALL):
                return [self._ack(sender, mavlink.MAV_MISSION_ACCEPTED, mtype)], None
            return self._clear(sender, flying_mission)
        if mid == mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST:
            n = len(self.plan) if mtype == MISSION else 0
            return [mavlink.MAVLink_mission_count_message(sender[0], sender[1], n, mtype)], None
        if mid in (mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT, mavlink.MAVLINK_MSG_ID_MISSION_REQUEST):
            if mtype != MISSION or not 0 <= msg.seq < len(self.plan):
                return self._refuse(sender, mavlink.MAV_MISSION_INVALID_SEQUENCE,
                                    f"no mission item {msg.seq} (the plan has {len(self.plan)})", mtype), None
            return [self._item_message(self.plan[msg.seq], sender, mid == mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT)], None
        # MISSION_ACK from a ground station ends its download: nothing to answer.
        return [], None

    def _clear(self, sender, flying_mission: bool):
        self._items = None
        if flying_mission:
            self.pending = ()
            return [self._ack(sender, mavlink.MAV_MISSION_ACCEPTED)], "pending"
        self.plan, self.pending = (), None
        return [self._ack(sender, mavlink.MAV_MISSION_ACCEPTED)], "cleared"

    def _request(self, sender, seq: int):
        return mavlink.MAVLink_mission_request_int_message(sender[0], sender[1], seq, MISSION)

    def _on_item(self, msg, sender, now_s: float, flying_mission: bool):
        if self._items is None or sender != self._peer:
            return self._refuse(sender, mavlink.MAV_MISSION_OPERATION_CANCELLED if self._items is None
                                else mavlink.MAV_MISSION_DENIED,
                                "mission item without an upload in progress" if self._items is None
                                else "another ground station is uploading a mission"), None
        if getattr(msg, "mission_type", MISSION) != MISSION:
            self._items = None
            return self._refuse(sender, mavlink.MAV_MISSION_UNSUPPORTED, "only mission plans are kept"), None
        expected = len(self._items)
        if msg.seq == expected - 1:  # our request crossed a resent item: ask again for the next one
            return [self._request(sender, expected)], None
        if msg.seq != expected:
            self._items = None
            return self._refuse(sender, mavlink.MAV_MISSION_INVALID_SEQUENCE,
                                f"mission item {msg.seq} where {expected} was expected: upload refused, plan unchanged"), None
        item = item_from_message(msg)
        error = check_item(item, self.origin)
        if error is not None:
            self._items = None
            what = RESULT_NAMES.get(error, str(error))
            return self._refuse(sender, error, f"mission item {item.seq} (command {item.command}, frame {item.frame}): "
                                f"{what}: upload refused, plan unchanged"), None
        self._items.append(item)
        self._last_s = now_s
        if len(self._items) < self._count:
            return [self._request(sender, len(self._items))], None
        plan, self._items = tuple(self._items), None
        if flying_mission:
            self.pending = plan
            return [self._ack(sender, mavlink.MAV_MISSION_ACCEPTED)], "pending"
        self.plan, self.pending = plan, None
        return [self._ack(sender, mavlink.MAV_MISSION_ACCEPTED)], "uploaded"

    @property
    def next_plan(self) -> tuple[MissionItem, ...]:
        """What a start flies: the plan kept aside while a mission flew (empty if it was a clear), else the plan."""
        return self.plan if self.pending is None else self.pending

    def take_pending(self) -> bool:
        """The operator starts the mission: a plan kept aside replaces the one flown. True if it did."""
        if self.pending is None:
            return False
        self.plan, self.pending = self.pending, None
        return True

    def _item_message(self, it: MissionItem, sender, as_int: bool):
        p = it.params
        if as_int:
            x, y = it.x, it.y
            if not it.is_int:  # a float item asked for as an int one
                scale = 1e4 if it.frame in LOCAL_FRAMES else 1e7
                x, y = round(it.x * scale), round(it.y * scale)
            return mavlink.MAVLink_mission_item_int_message(sender[0], sender[1], it.seq, it.frame, it.command, 0, 1,
                                                            p[0], p[1], p[2], p[3], int(x), int(y), it.z, MISSION)
        x, y = it.lat_lon_deg() if it.frame not in LOCAL_FRAMES else it.local_xy_m()
        return mavlink.MAVLink_mission_item_message(sender[0], sender[1], it.seq, it.frame, it.command, 0, 1,
                                                    p[0], p[1], p[2], p[3], x, y, it.z, MISSION)
