"""The loop's ``/step`` rows: packed in one call into the bytes the generic step encoder makes of the same
step, for every layout of the reference and both forms of the quaternion, and read back as they went."""

from __future__ import annotations

import math
from collections import Counter

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from fcstack.core.types import NavSample, Reference
from fcstack.logs import TIME_BASE_LOCKSTEP, FlightLogWriter, read_log
from fcstack.logs.proto import StepEncoder
from fcstack.logs.scene import TOPIC_POSE, TOPIC_REFERENCE_POSE
from fcstack.logs.steprow import StepPacker, StepRow, step_parts

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
anything = st.floats(width=64)  # NaN and infinities pack like any double
vec3 = st.tuples(anything, anything, anything)
maybe = lambda s: st.none() | s  # noqa: E731


@st.composite
def quaternions(draw):
    """Unit quaternions as the link makes them (float32 values divided by their norm, in doubles: most
    are kept as float32) and arbitrary ones (kept as doubles)."""
    raw = draw(st.tuples(*[st.floats(-1.0, 1.0, width=32)] * 4).filter(lambda q: any(q)))
    if draw(st.booleans()):
        norm = math.sqrt(sum(v * v for v in raw))
        return tuple(v / norm for v in raw)
    return tuple(draw(finite) for _ in range(4))


@st.composite
def rows(draw):
    stamp = draw(st.integers(0, 2**32 - 1))
    nav = NavSample(stamp, draw(vec3), draw(vec3), draw(quaternions()), draw(vec3))
    ref = Reference(draw(vec3), draw(vec3), draw(maybe(anything)), draw(maybe(vec3)), draw(anything),
                    draw(maybe(vec3)), draw(maybe(vec3)), draw(maybe(anything)))
    small = st.floats(width=32)  # the controller's internals are float32 in the log
    control = draw(st.none() | st.fixed_dictionaries({"time_boot_ms": st.just(stamp),
                                                       "pos_err_m": st.tuples(small, small, small),
                                                       "att_err": st.lists(small, min_size=3, max_size=4)}))
    return StepRow(stamp, nav, ref, draw(anything), control, draw(st.tuples(*[anything] * 4)), draw(st.booleans()))


@settings(max_examples=200, deadline=None)
@given(rows())
def test_a_row_packs_to_the_generic_step_bytes(row):
    assert StepPacker().encode(row) == StepEncoder().encode(step_parts(row))


def test_one_packer_keeps_each_layout_apart():
    """Layouts built one after another on one packer (the cache) give each row its own bytes."""
    q = (1.0, 0.0, 0.0, 0.0)
    odd = (0.5, 0.5, 0.5, 0.5000000000000001)  # not float32-exact: kept as doubles
    refs = [Reference(), Reference(yaw_rad=0.3, acc_ned_m_s2=(1.0, 2.0, 3.0)), Reference(euler_rad=(0.1, 0.2, 0.3)),
            Reference(jerk_ned_m_s3=(0.0, 0.0, 1.0), yaw_rate_rad_s=0.2)]
    packer = StepPacker()
    for _ in range(2):
        for quat in (q, odd):
            for ref in refs:
                row = StepRow(7, NavSample(7, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0), quat, (0.0, 0.0, 0.0)), ref, 0.028,
                              None, (500.0,) * 4, False)
                assert packer.encode(row) == StepEncoder().encode(step_parts(row))


@pytest.mark.parametrize("bad", ["short_position", "lengths_that_add_up", "stamp_out_of_range", "text"])
def test_a_row_that_does_not_fit_is_refused_as_the_generic_encoder_refuses_it(bad):
    pos, vel, stamp, yaw = (1.0, 2.0, 3.0), (0.0, 0.0, 0.0), 7, None
    if bad == "short_position":
        pos = (1.0, 2.0)
    elif bad == "lengths_that_add_up":  # 2 + 4 values where 3 + 3 go: must not pack shifted
        pos, vel = (1.0, 2.0), (3.0, 4.0, 5.0, 6.0)
    elif bad == "stamp_out_of_range":
        stamp = 2**32
    else:
        yaw = "north"
    row = StepRow(stamp, NavSample(stamp, pos, vel, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), Reference(yaw_rad=yaw), 0.0,
                  None, (500.0,) * 4, False)
    with pytest.raises(ValueError) as generic:
        StepEncoder().encode(step_parts(row))
    with pytest.raises(ValueError) as fast:
        StepPacker().encode(row)
    assert str(fast.value) == str(generic.value)


def test_rows_read_back_as_the_steps_they_were(tmp_path):
    """Through the writer (with the Foxglove scene) and the reader: each part as it went in."""
    q = (0.9, 0.1, -0.2, 0.3)
    norm = math.sqrt(sum(v * v for v in q))
    q = tuple(v / norm for v in q)
    sent = []
    with FlightLogWriter(tmp_path / "steps.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
        for k in range(500):
            stamp = 4 * k
            nav = NavSample(stamp, (0.01 * k, 0.0, -1.0), (0.1, 0.0, 0.0), q, (0.0, 0.01, 0.0))
            ref = Reference((0.01 * k, 0.0, -1.0), (0.1, 0.0, 0.0), yaw_rad=0.1 if k % 2 else None)
            control = {"time_boot_ms": stamp, "pos_err_m": (0.0, 0.0, 0.001 * k)} if k % 12 == 0 else None
            row = StepRow(stamp, nav, ref, 0.004 * k, control, (500.0 + k, 501.0, 502.0, 503.0), k % 7 == 0)
            sent.append(row)
            w.write("/step", 1_000_000_000 + 4_000_000 * k, row)
    log = read_log(tmp_path / "steps.mcap")
    navs = [r.data for r in log.messages["/nav"]]
    refs = [r.data for r in log.messages["/reference"]]
    cmds = [r.data for r in log.messages["/motor_cmd"]]
    controls = [r.data for r in log.messages["/control"]]
    assert len(navs) == len(refs) == len(cmds) == 500 and len(controls) == 42
    for row, nav, ref, cmd in zip(sent, navs, refs, cmds):
        assert tuple(nav["q_body_to_ned"]) == row.nav.q_body_to_ned and tuple(nav["pos_ned_m"]) == row.nav.pos_ned_m
        assert ref["t_s"] == row.t_s and ref.get("yaw_rad") == row.ref.yaw_rad
        assert tuple(cmd["omega_rad_s"]) == row.omega_rad_s and cmd["saturated"] == row.saturated
    assert [c["pos_err_m"][2] for c in controls] == pytest.approx([0.001 * k for k in range(0, 500, 12)], rel=1e-3)
    with open(tmp_path / "steps.mcap", "rb") as f:
        counts = Counter(channel.topic for _, channel, _ in make_reader(f).iter_messages(
            topics=[TOPIC_POSE, TOPIC_REFERENCE_POSE]))
    assert counts[TOPIC_POSE] == counts[TOPIC_REFERENCE_POSE] == 50  # 2 s of steps, a pose each 40 ms (25 Hz)


def test_a_bad_row_or_reading_costs_only_itself_and_is_reported_once(tmp_path):
    """The writer's short path for rows and rotor speeds refuses what the general path refuses: a row
    with a 2-value position, a row at a negative log time and a speed that is no number each cost one
    encode error and an error event; the good rows and the round of speeds around them are written."""
    q = (1.0, 0.0, 0.0, 0.0)
    good = [StepRow(4 * k, NavSample(4 * k, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0)),
                    Reference((0.0, 0.0, -1.0), (0.0, 0.0, 0.0)), 0.004 * k, None, (500.0,) * 4, False)
            for k in range(3)]
    short = good[0]._replace(nav=NavSample(4, (0.0, 0.0), (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0)))
    with FlightLogWriter(tmp_path / "bad.mcap", time_base=TIME_BASE_LOCKSTEP) as w:
        w.write("/step", 1_000_000, good[0])
        w.write("/step", 2_000_000, short)
        w.write("/step", -1, good[1])
        w.write("/motor_rpm", 3_000_000, (0, "fast", 1.0))
        for index in range(4):
            w.write("/motor_rpm", 3_000_000 + index, (index, 4700.0, 492.0))
        w.write("/step", 4_000_000, good[2])
    stats = w.close()
    assert stats.encode_errors == 3 and stats.dropped == 0
    log = read_log(tmp_path / "bad.mcap")
    assert [r.data["time_boot_ms"] for r in log.messages["/nav"]] == [0, 8]
    assert [r.data["index"] for r in log.messages["/motor_rpm"]] == [0, 1, 2, 3]
    errors = [e.data["text"] for e in log.events if e.data["kind"] == "error"]
    assert "fcstack.Nav.pos_ned_m needs 3 values, got 2" in errors[0]
    assert "log time -1 ns is outside" in errors[1]
    assert "/motor_rpm" in errors[2] and "a measured speed" in errors[2]
