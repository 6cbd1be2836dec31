"""A flight log opens in Foxglove as a 3-D scene: well-known schemas that decode to the logged poses."""

from __future__ import annotations

import math

import pytest
from foxglove import messages as fm
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from fcstack.app.caselog import CaseLogs
from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.logs import read_log
from fcstack.logs.scene import (
    FRAME_BODY,
    FRAME_NED,
    FRAME_REFERENCE,
    FRAME_WORLD,
    POSE_PERIOD_NS,
    child_frame_field,
    frame_transform_bytes,
    pose_in_frame_bytes,
    timestamp_field,
)
from fcstack.sim.run import run_scenario

SCHEMAS = {
    "/foxglove/tf": "foxglove.FrameTransform",
    "/foxglove/pose": "foxglove.PoseInFrame",
    "/foxglove/reference_pose": "foxglove.PoseInFrame",
    "/foxglove/scene": "foxglove.SceneUpdate",
    "/foxglove/log": "foxglove.Log",
}


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    vehicle, gains, sc = load_vehicle(), load_gains(), load_scenario("case-b")
    path = tmp_path_factory.mktemp("fox") / "b.mcap"
    logs = CaseLogs(str(path), "B", vehicle, gains, sc.source_text, sc.control_hz, sc.mode, sc.trajectory)
    rec = logs.recorder("B", "quaternion", "improved")
    run_scenario(vehicle, gains, sc, duration_s=12.0, recorder=rec)
    rec.event(0.0, "info", "flight of 12 s complete")
    logs.close()
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        schema_of = {c.topic: reader.get_summary().schemas[c.schema_id].name
                     for c in reader.get_summary().channels.values()}
        decoded = {}
        for _, channel, message, proto in reader.iter_decoded_messages(topics=list(SCHEMAS)):
            decoded.setdefault(channel.topic, []).append((message.log_time, proto))
    return path, schema_of, decoded, read_log(path)


def _rotate(q_xyzw, v):
    x, y, z, w = q_xyzw
    # v' = q v q*, Hamilton
    tx, ty, tz = 2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0])
    return (v[0] + w * tx + y * tz - z * ty, v[1] + w * ty + z * tx - x * tz, v[2] + w * tz + x * ty - y * tx)


def test_foxglove_channels_use_the_well_known_schemas(flight):
    _, schema_of, decoded, _ = flight
    for topic, name in SCHEMAS.items():
        assert schema_of[topic] == name
        assert decoded.get(topic), topic


def test_vehicle_transform_and_pose_are_the_logged_navigation_samples(flight):
    _, _, decoded, log = flight
    nav = {r.log_time_ns: r.data for r in log.topic("/nav")}
    body = [(t, m) for t, m in decoded["/foxglove/tf"] if m.child_frame_id == FRAME_BODY]
    # 25 Hz over 12 s
    assert POSE_PERIOD_NS == 40_000_000 and abs(len(body) - 12.0 * 1e9 / POSE_PERIOD_NS) <= 2
    for t, m in body:
        d = nav[t]
        assert m.parent_frame_id == FRAME_NED
        assert [m.translation.x, m.translation.y, m.translation.z] == d["pos_ned_m"]
        w, x, y, z = d["q_body_to_ned"]
        assert (m.rotation.x, m.rotation.y, m.rotation.z, m.rotation.w) == (x, y, z, w)
        assert m.timestamp.seconds * 10**9 + m.timestamp.nanos == t
    poses = dict(decoded["/foxglove/pose"])
    assert set(poses) == {t for t, _ in body}
    for t, p in poses.items():
        assert p.frame_id == FRAME_NED and [p.pose.position.x, p.pose.position.y, p.pose.position.z] == nav[t]["pos_ned_m"]


def test_reference_pose_is_the_logged_reference_with_its_heading(flight):
    _, _, decoded, log = flight
    ref = {r.log_time_ns: r.data for r in log.topic("/reference")}
    tfs = [(t, m) for t, m in decoded["/foxglove/tf"] if m.child_frame_id == FRAME_REFERENCE]
    assert abs(len(tfs) - 12.0 * 1e9 / POSE_PERIOD_NS) <= 2
    for t, m in tfs:
        d = ref[t]
        assert [m.translation.x, m.translation.y, m.translation.z] == d["pos_ned_m"]
        yaw = 2.0 * math.atan2(m.rotation.z, m.rotation.w)
        assert m.rotation.x == m.rotation.y == 0.0
        if "yaw_rad" in d:
            assert math.remainder(yaw - d["yaw_rad"], math.tau) == pytest.approx(0.0, abs=1e-12)
        elif math.hypot(*d["vel_ned_m_s"][:2]) > 1e-6:  # no yaw in the reference: the direction of travel
            heading = math.atan2(d["vel_ned_m_s"][1], d["vel_ned_m_s"][0])
            assert math.remainder(yaw - heading, math.tau) == pytest.approx(0.0, abs=1e-12)
    assert len(decoded["/foxglove/reference_pose"]) == len(tfs)


def test_ned_sits_in_an_enu_world_frame(flight):
    _, _, decoded, _ = flight
    fixed = [m for _, m in decoded["/foxglove/tf"] if m.child_frame_id == FRAME_NED]
    assert fixed and all(m.parent_frame_id == FRAME_WORLD for m in fixed)
    q = (fixed[0].rotation.x, fixed[0].rotation.y, fixed[0].rotation.z, fixed[0].rotation.w)
    for ned, enu in (((1, 0, 0), (0, 1, 0)), ((0, 1, 0), (1, 0, 0)), ((0, 0, 1), (0, 0, -1))):
        assert _rotate(q, ned) == pytest.approx(enu, abs=1e-12)  # north, east, down in east-north-up


def test_paths_are_lines_through_the_flown_and_reference_positions(flight):
    _, _, decoded, log = flight
    flown = {tuple(r.data["pos_ned_m"]) for r in log.topic("/nav")}
    reference = {tuple(r.data["pos_ned_m"]) for r in log.topic("/reference")}
    seen = {"flown": 0, "reference": 0}
    for _, update in decoded["/foxglove/scene"]:
        for entity in update.entities:
            kind = entity.id.split("/")[0]
            if kind == "vehicle":
                assert entity.frame_id == FRAME_BODY and entity.frame_locked and len(entity.cubes) == 2
                continue
            assert entity.frame_id == FRAME_NED
            (line,) = entity.lines
            points = {(p.x, p.y, p.z) for p in line.points}
            assert len(points) >= 2 and points <= (flown if kind == "flown" else reference)
            seen[kind] += len(line.points)
    assert seen["flown"] > 50 and seen["reference"] > 50


def test_events_are_foxglove_log_messages(flight):
    _, _, decoded, _ = flight
    (t, msg), = decoded["/foxglove/log"]
    assert msg.message == "info: flight of 12 s complete" and msg.level == 2  # INFO


def _decoder(schema):
    """The message class of a Foxglove schema, from the FileDescriptorSet the SDK ships."""
    pool = descriptor_pool.DescriptorPool()
    for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


_finite_floats = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=200, deadline=None)
@given(log_ns=st.integers(0, (1 << 32) * 1_000_000_000 - 1), pos=st.tuples(*[_finite_floats] * 3), q=st.tuples(*[_finite_floats] * 4),
       child=st.sampled_from([FRAME_BODY, FRAME_REFERENCE]))
def test_the_packed_pose_messages_decode_as_the_sdk_builds_them(log_ns, pos, q, child):
    """Over the SDK's range of times (its seconds are 32 bits) and any finite pose."""
    sec, nsec = divmod(log_ns, 1_000_000_000)
    ts = fm.Timestamp(sec=sec, nsec=nsec)
    w, x, y, z = q
    rotation = fm.Quaternion(x=x, y=y, z=z, w=w)
    translation = fm.Vector3(x=pos[0], y=pos[1], z=pos[2])
    tf_sdk = fm.FrameTransform(timestamp=ts, parent_frame_id=FRAME_NED, child_frame_id=child,
                               translation=translation, rotation=rotation).encode()
    pose_sdk = fm.PoseInFrame(timestamp=ts, frame_id=FRAME_NED,
                              pose=fm.Pose(position=translation, orientation=rotation)).encode()
    tf_cls, pose_cls = _decoder(fm.FrameTransform.get_schema()), _decoder(fm.PoseInFrame.get_schema())
    def tf_fields(m):  # values compared as floats: the SDK leaves out -0.0 as a zero, the packer keeps it
        return (m.timestamp.seconds, m.timestamp.nanos, m.parent_frame_id, m.child_frame_id,
                (m.translation.x, m.translation.y, m.translation.z), (m.rotation.w, m.rotation.x, m.rotation.y,
                                                                       m.rotation.z))

    def pose_fields(m):
        p = m.pose
        return (m.timestamp.seconds, m.timestamp.nanos, m.frame_id, (p.position.x, p.position.y, p.position.z),
                (p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z))

    ours = tf_fields(tf_cls.FromString(frame_transform_bytes(timestamp_field(log_ns), child_frame_field(child), pos, q)))
    assert ours == tf_fields(tf_cls.FromString(tf_sdk)) == (sec, nsec, FRAME_NED, child, pos, q)
    ours = pose_fields(pose_cls.FromString(pose_in_frame_bytes(timestamp_field(log_ns), pos, q)))
    assert ours == pose_fields(pose_cls.FromString(pose_sdk)) == (sec, nsec, FRAME_NED, pos, q)
