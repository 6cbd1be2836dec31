"""Foxglove's well-known messages derived from the flight's own records, for the 3-D and log panels.

Frames: ``ned`` is the local NED frame of the flight (x north, y east, z down); ``world`` is the same
origin in ENU (x east, y north, z up), the z-up convention of Foxglove's 3-D panel, joined by a fixed
transform. ``base_link`` is the vehicle body (FRD), ``reference`` the reference pose. Quaternions:
the project's scalar-first Hamilton body-to-NED ``(w, x, y, z)`` is exactly the rotation of the body
frame in ``ned``, written in Foxglove's ``(x, y, z, w)`` field order.

Rates are in log time and low on purpose (the 3-D view needs no more; the file stays small): poses
25 Hz (since log format 4; they were a fifth of a flight log at 50 Hz), path points 5 Hz, new path segments every second and the whole path every 15 s (a seek shows
it), events as they come.
"""

from __future__ import annotations

import math
import struct

from foxglove import messages as fm

from fcstack.logs.proto import varint

TOPIC_TF = "/foxglove/tf"
TOPIC_POSE = "/foxglove/pose"
TOPIC_REFERENCE_POSE = "/foxglove/reference_pose"
TOPIC_SCENE = "/foxglove/scene"
TOPIC_LOG = "/foxglove/log"

FRAME_WORLD, FRAME_NED, FRAME_BODY, FRAME_REFERENCE = "world", "ned", "base_link", "reference"

# name -> message class; the schema name is the class's (foxglove.FrameTransform, ...)
TOPICS: dict[str, type] = {
    TOPIC_TF: fm.FrameTransform,
    TOPIC_POSE: fm.PoseInFrame,
    TOPIC_REFERENCE_POSE: fm.PoseInFrame,
    TOPIC_SCENE: fm.SceneUpdate,
    TOPIC_LOG: fm.Log,
}

POSE_PERIOD_NS = 40_000_000
POINT_PERIOD_NS = 200_000_000
SEGMENT_PERIOD_NS = 1_000_000_000
FULL_PATH_PERIOD_NS = 15_000_000_000
MAX_PATH_POINTS = 1000  # beyond, every other point is dropped (the path keeps its shape)

_H = math.sqrt(0.5)
# NED axes in ENU: north = +y, east = +x, down = -z: a half turn about (x + y) / sqrt(2).
NED_IN_WORLD = fm.Quaternion(x=_H, y=_H, z=0.0, w=0.0)

_LEVEL = {"arm": fm.LogLevel.Info, "disarm": fm.LogLevel.Info, "info": fm.LogLevel.Info,
          "watchdog": fm.LogLevel.Warning, "rejected": fm.LogLevel.Warning, "error": fm.LogLevel.Error,
          "touchdown": fm.LogLevel.Info, "liftoff": fm.LogLevel.Info}
_COLORS = {"flown": fm.Color(r=0.1, g=0.6, b=1.0, a=1.0), "reference": fm.Color(r=1.0, g=0.55, b=0.0, a=0.9),
           "vehicle": fm.Color(r=0.9, g=0.9, b=0.9, a=1.0), "nose": fm.Color(r=1.0, g=0.2, b=0.2, a=1.0)}


def stamp(log_ns: int) -> fm.Timestamp:
    return fm.Timestamp(sec=log_ns // 1_000_000_000, nsec=log_ns % 1_000_000_000)


def foxglove_quaternion(q_wxyz) -> fm.Quaternion:
    w, x, y, z = (float(v) for v in q_wxyz)
    return fm.Quaternion(x=x, y=y, z=z, w=w)


def yaw_quaternion(yaw_rad: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0))


def euler_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """ZYX (yaw, pitch, roll) Euler angles as a scalar-first body-to-NED quaternion."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


# A pose's two messages (25 Hz, for the vehicle and the reference) are packed here, in protobuf with the
# field numbers of Foxglove's schemas, rather than built as SDK objects: 3.2 us a pose against 4.8, timed
# alone. Zeros are written out where the SDK leaves them out; both decode to the same values
# (tests/logs/test_foxglove_channels.py).
_VECTOR3, _QUATERNION = 27, 36  # bytes of a Vector3 (3 doubles) and a Quaternion (4), with their tags
_FRAME_TRANSFORM_TAIL = struct.Struct("<BB BdBdBd BB BdBdBdBd".replace(" ", ""))
_POSE_IN_FRAME_TAIL = struct.Struct("<BB BB BdBdBd BB BdBdBdBd".replace(" ", ""))


def _string_field(number: int, text: str) -> bytes:
    data = text.encode()
    return bytes((number << 3 | 2, len(data))) + data


def timestamp_field(log_ns: int) -> bytes:
    """Field 1, a ``google.protobuf.Timestamp`` (seconds, nanos), as both pose messages begin."""
    sec, nsec = divmod(log_ns, 1_000_000_000)
    body = bytes((0x08, *varint(sec), 0x10, *varint(nsec)))
    return bytes((0x0A, len(body))) + body


def child_frame_field(name: str) -> bytes:
    """FrameTransform.child_frame_id."""
    return _string_field(3, name)


_NED_FIELD = _string_field(2, FRAME_NED)  # FrameTransform.parent_frame_id, PoseInFrame.frame_id: both field 2
_CHILD_FIELDS = {name: child_frame_field(name) for name in (FRAME_BODY, FRAME_REFERENCE)}


def frame_transform_bytes(timestamp: bytes, child_field: bytes, pos, q_wxyz) -> bytes:
    """``foxglove.FrameTransform`` from ``ned`` to a child frame (``child_field``: ``child_frame_field(name)``)
    at ``timestamp`` (``timestamp_field``): translation ``pos`` (x, y, z) and rotation ``q_wxyz`` (scalar
    first, as everywhere in the project; written in Foxglove's x, y, z, w)."""
    w, x, y, z = q_wxyz
    return (timestamp + _NED_FIELD + child_field + _FRAME_TRANSFORM_TAIL.pack(
        0x22, _VECTOR3, 0x09, pos[0], 0x11, pos[1], 0x19, pos[2],
        0x2A, _QUATERNION, 0x09, x, 0x11, y, 0x19, z, 0x21, w))


def pose_in_frame_bytes(timestamp: bytes, pos, q_wxyz) -> bytes:
    """``foxglove.PoseInFrame`` in ``ned`` at ``timestamp``: position ``pos``, orientation ``q_wxyz`` (scalar first)."""
    w, x, y, z = q_wxyz
    return (timestamp + _NED_FIELD + _POSE_IN_FRAME_TAIL.pack(
        0x1A, 4 + _VECTOR3 + _QUATERNION, 0x0A, _VECTOR3, 0x09, pos[0], 0x11, pos[1], 0x19, pos[2],
        0x12, _QUATERNION, 0x09, x, 0x11, y, 0x19, z, 0x21, w))


def _get(obj, name):
    return obj.get(name) if isinstance(obj, dict) else getattr(obj, name, None)


def _finite(values) -> bool:
    return values is not None and all(map(math.isfinite, values))


class _Path:
    def __init__(self, name: str):
        self.name = name
        self.points: list[tuple[float, float, float]] = []
        self.new_from = 0  # first point not yet sent as a segment
        self.segment = 0
        self.next_point_ns = 0

    def add(self, log_ns: int, pos) -> None:
        if log_ns >= self.next_point_ns and _finite(pos):
            self.points.append((float(pos[0]), float(pos[1]), float(pos[2])))
            self.next_point_ns = log_ns + POINT_PERIOD_NS

    def line(self, entity_id: str, log_ns: int, points) -> fm.SceneEntity:
        return fm.SceneEntity(
            timestamp=stamp(log_ns), frame_id=FRAME_NED, id=entity_id, frame_locked=False,
            lines=[fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, thickness=2.0, scale_invariant=True,
                                    points=[fm.Point3(x=p[0], y=p[1], z=p[2]) for p in points],
                                    color=_COLORS[self.name])])

    def new_segment(self, log_ns: int) -> fm.SceneEntity | None:
        start = max(0, self.new_from - 1)  # overlap one point so the segments join
        if len(self.points) - start < 2:
            return None
        self.new_from = len(self.points)
        self.segment += 1
        return self.line(f"{self.name}/{self.segment}", log_ns, self.points[start:])

    def whole(self, log_ns: int) -> list[fm.SceneEntity]:
        if len(self.points) > MAX_PATH_POINTS:
            self.points = self.points[::2]
        self.new_from = len(self.points)
        return [self.line(f"{self.name}/all", log_ns, self.points)] if len(self.points) >= 2 else []


class FoxgloveScene:
    """Feed it the flight's records in log-time order; it returns the Foxglove messages they imply.

    ``feed(topic, log_ns, record) -> [(foxglove_topic, log_ns, encoded bytes), ...]``. The vehicle is
    ``/nav`` in a flight log and ``/truth`` in a SITL log (whichever comes; a log has one or the other).
    """

    def __init__(self, arm_length_m: float = 0.335):
        self.arm_length_m = arm_length_m
        self.flown, self.reference = _Path("flown"), _Path("reference")
        self._next_pose = {"vehicle": 0, "reference": 0}
        self._next_segment_ns = 0
        self._next_full_ns = 0
        self._yaw = 0.0
        self.quiet_until_ns = 0  # no message is due before this log time (but an event's)

    def feed(self, topic: str, log_ns: int, record) -> list[tuple[str, int, bytes]]:
        out: list[tuple[str, int, bytes]] = []
        if log_ns < self.quiet_until_ns and topic != "/events":
            return out  # nothing due yet: the common case at 250 Hz, kept cheap
        if topic in ("/nav", "/truth"):
            pos, q = _get(record, "pos_ned_m"), _get(record, "q_body_to_ned")
            if _finite(pos) and _finite(q):
                self.flown.add(log_ns, pos)
                self._pose(out, "vehicle", FRAME_BODY, TOPIC_POSE, log_ns, pos, q)
        elif topic == "/reference":
            pos = _get(record, "pos_ned_m")
            euler, yaw = _get(record, "euler_rad"), _get(record, "yaw_rad")
            if euler is not None and _finite(euler):
                q = euler_quaternion(*euler)
            else:
                q = yaw_quaternion(self._heading(yaw, _get(record, "vel_ned_m_s")))
            if _finite(pos):
                self.reference.add(log_ns, pos)
                self._pose(out, "reference", FRAME_REFERENCE, TOPIC_REFERENCE_POSE, log_ns, pos, q)
        elif topic == "/events":
            out.append(self.log_message(log_ns, record))
        else:
            return out
        if log_ns >= self._next_segment_ns:
            self._scene(out, log_ns)
        self.quiet_until_ns = min(self._next_pose["vehicle"], self._next_pose["reference"], self.flown.next_point_ns,
                                self.reference.next_point_ns, self._next_segment_ns)
        return out

    def _heading(self, yaw, vel) -> float:
        """The reference's yaw; without one, the direction of travel (as the controller, eq. 60)."""
        if yaw is not None and math.isfinite(yaw):
            self._yaw = float(yaw)
        elif _finite(vel) and math.hypot(vel[0], vel[1]) > 1e-6:
            self._yaw = math.atan2(vel[1], vel[0])
        return self._yaw

    def log_message(self, log_ns: int, event) -> tuple[str, int, bytes]:
        if isinstance(event, tuple):  # (kind, text, fields) as the writer queues it
            kind, text = event[0], event[1]
        else:
            kind, text = str(_get(event, "kind")), str(_get(event, "text"))
        msg = fm.Log(timestamp=stamp(log_ns), level=_LEVEL.get(kind, fm.LogLevel.Unknown),
                     message=f"{kind}: {text}", name="fcstack")
        return (TOPIC_LOG, log_ns, msg.encode())

    def _pose(self, out, which, child, pose_topic, log_ns, pos, q) -> None:
        if log_ns < self._next_pose[which]:
            return
        self._next_pose[which] = log_ns + POSE_PERIOD_NS
        pos, q = tuple(map(float, pos)), tuple(map(float, q))
        ts = timestamp_field(log_ns)
        out.append((TOPIC_TF, log_ns, frame_transform_bytes(ts, _CHILD_FIELDS[child], pos, q)))
        out.append((pose_topic, log_ns, pose_in_frame_bytes(ts, pos, q)))

    def _scene(self, out, log_ns: int) -> None:
        self._next_segment_ns = log_ns + SEGMENT_PERIOD_NS
        ts = stamp(log_ns)
        out.append((TOPIC_TF, log_ns, fm.FrameTransform(
            timestamp=ts, parent_frame_id=FRAME_WORLD, child_frame_id=FRAME_NED,
            translation=fm.Vector3(x=0.0, y=0.0, z=0.0), rotation=NED_IN_WORLD).encode()))
        entities, deletions = [], []
        if log_ns >= self._next_full_ns:
            self._next_full_ns = log_ns + FULL_PATH_PERIOD_NS
            deletions = [fm.SceneEntityDeletion(timestamp=ts, type=fm.SceneEntityDeletionType.All)]
            entities = [*self.flown.whole(log_ns), *self.reference.whole(log_ns), self._vehicle(log_ns)]
        else:
            entities = [e for e in (self.flown.new_segment(log_ns), self.reference.new_segment(log_ns)) if e]
        if entities or deletions:
            out.append((TOPIC_SCENE, log_ns, fm.SceneUpdate(deletions=deletions, entities=entities).encode()))

    def _vehicle(self, log_ns: int) -> fm.SceneEntity:
        """A quad-X outline attached to ``base_link``: two arms and a red nose (body x, forward)."""
        arm = 2.0 * self.arm_length_m
        cubes = [fm.CubePrimitive(pose=fm.Pose(position=fm.Vector3(x=0.0, y=0.0, z=0.0),
                                               orientation=foxglove_quaternion(yaw_quaternion(a))),
                                  size=fm.Vector3(x=arm, y=0.04, z=0.03), color=_COLORS["vehicle"])
                 for a in (math.pi / 4, -math.pi / 4)]
        nose = fm.ArrowPrimitive(pose=fm.Pose(position=fm.Vector3(x=0.0, y=0.0, z=0.0),
                                              orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)),
                                 shaft_length=0.6 * self.arm_length_m, shaft_diameter=0.03,
                                 head_length=0.12, head_diameter=0.08, color=_COLORS["nose"])
        return fm.SceneEntity(timestamp=stamp(log_ns), frame_id=FRAME_BODY, id="vehicle", frame_locked=True,
                              cubes=cubes, arrows=[nose])
