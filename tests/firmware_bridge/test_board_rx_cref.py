"""The C reference of the board's receive path, fed bytes packed by pymavlink itself.

The reference is built once per session; gcc is required (CI has it), so a missing compiler fails here.
"""

from __future__ import annotations

import math
import random
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink

from fcstack.core import wire as w
from fcstack.link.command import check_motor_values
from firmware_bridge.cref import C_REASONS, CrefError, build_cref, find_compiler, run_cref
from firmware_bridge.line import SerialLine


def _f32_neighbour(x: float, steps: int) -> float:
    """The float32 `steps` representable values away from float32(x) (for positive x)."""
    (bits,) = struct.unpack("<I", struct.pack("<f", x))
    return struct.unpack("<f", struct.pack("<I", bits + steps))[0]


F32_MAX_BELOW_1000 = _f32_neighbour(1000.0, -1)
F32_ABOVE_1000 = _f32_neighbour(1000.0, 1)
F32_MIN_SUBNORMAL = _f32_neighbour(0.0, 1)


@pytest.fixture(scope="session")
def cref(tmp_path_factory):
    return build_cref(tmp_path_factory.getbasetemp() / "board_rx_cref")


@pytest.fixture()
def mav():
    return mavlink.MAVLink(None, srcSystem=w.COMPANION[0], srcComponent=w.COMPANION[1])


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def command(mav, time_usec: int, omega, active: int = w.ACTIVE_MASK) -> bytes:
    return mav.actuator_output_status_encode(time_usec, active, list(omega) + [0.0] * 28).pack(mav)


def arm(
    mav,
    param1: float = w.ARM_PARAM1,
    target=(w.BOARD[0], w.BOARD[1]),
    cmd_id: int = w.MAV_CMD_COMPONENT_ARM_DISARM,
) -> bytes:
    return mav.command_long_encode(*target, cmd_id, 0, param1, 0, 0, 0, 0, 0, 0).pack(mav)


def disarm(mav) -> bytes:
    return arm(mav, w.DISARM_PARAM1)


def events_of(lines, *kinds):
    return [line for line in lines if line.kind in kinds]


def final(lines):
    counters, state = lines[-2], lines[-1]
    assert (counters.kind, state.kind) == ("counters", "state")
    return counters.counters, state


def test_missing_compiler_is_a_clear_error(monkeypatch):
    monkeypatch.setenv("CC", "no-such-cc-for-the-board")
    with pytest.raises(CrefError, match="not found on PATH"):
        find_compiler()


def test_build_reuses_the_generated_headers(cref):
    stamp = cref.parent / "mavlink_c" / "stamp.txt"
    before = stamp.stat().st_mtime_ns
    assert build_cref(cref.parent) == cref
    assert stamp.stat().st_mtime_ns == before


def _sweep_value(rng: random.Random) -> float:
    roll = rng.random()
    if roll < 0.6:
        return rng.uniform(0.0, w.DEFAULT_OMEGA_MAX_RAD_S)  # almost never a float32: it rounds
    if roll < 0.75:
        return rng.choice(
            (
                0.0,
                -0.0,
                1000.0,
                1000.00001,
                F32_MAX_BELOW_1000,
                F32_MIN_SUBNORMAL,
                1e-30,
                0.1,
                1.0 / 3.0,
                523.4567891,
            )
        )
    if roll < 0.8:
        return rng.choice((math.nan, math.inf, -math.inf))
    if roll < 0.9:
        return -rng.choice((1e-6, F32_MIN_SUBNORMAL, 1.0, 999.0))
    return rng.choice((F32_ABOVE_1000, 1000.0001, 1500.0, 3.0e38))


def test_seeded_sweep_decodes_every_accepted_command_exactly(cref, mav):
    rng = random.Random(2024)
    events = [(0, arm(mav))]
    expected = [("arm", 0)]
    for k in range(1, 3001):
        omega = [_sweep_value(rng) if rng.random() < 0.3 else rng.uniform(0.0, 1000.0) for _ in range(4)]
        active = w.ACTIVE_MASK if rng.random() < 0.95 else rng.choice((0b0111, 0b11111, 0, 0xFFFFFFFF))
        time_usec = k * 4000 + rng.randrange(4000)
        events.append((k, command(mav, time_usec, omega, active)))
        wire = tuple(f32(w) for w in omega)
        reason = check_motor_values(active, wire, w.DEFAULT_OMEGA_MAX_RAD_S)
        expected.append(("cmd", k, time_usec, wire) if reason is None else ("reject", k, reason))
    lines = run_cref(cref, events)
    got = []
    for line in lines[:-2]:
        if line.kind == "cmd":
            got.append(("cmd", line.t_ms, line.time_usec, line.omega_rad_s))
        elif line.kind == "reject":
            got.append(("reject", line.t_ms, C_REASONS[line.reason]))
        else:
            got.append((line.kind, line.t_ms))
    assert got == expected  # float == float32-rounded float: bit-exact, and -0.0 == 0.0 only in sign
    accepted = [e for e in expected if e[0] == "cmd"]
    for e, line in zip(accepted, events_of(lines, "cmd")):
        assert [math.copysign(1.0, w) for w in line.omega_rad_s] == [math.copysign(1.0, w) for w in e[3]]
    counters, _ = final(lines)
    assert counters["commands"] == len(accepted) and 1500 < len(accepted) < 3000
    assert sum(counters[f"reject_{name}"] for name in C_REASONS) == 3000 - len(accepted)
    assert all(counters[f"reject_{name}"] > 0 for name in C_REASONS)
    assert counters["parse_errors"] == 0 and counters["frames"] == 3001


def test_arm_and_disarm(cref, mav):
    lines = run_cref(
        cref,
        [
            (0, command(mav, 0, [10.0] * 4)),
            (1, arm(mav)),
            (2, command(mav, 2000, [100.0, 200.0, 300.0, 400.0])),
            (3, disarm(mav)),
            (4, command(mav, 4000, [10.0] * 4)),
            (5, arm(mav, 0.5)),
            (6, arm(mav, target=(2, 1))),
            (7, arm(mav, target=(1, 0))),  # addressed to every component of system 1: this board too
            (8, arm(mav)),  # already armed: acknowledged, changes nothing
            (9, arm(mav, cmd_id=mavlink.MAV_CMD_DO_SET_MODE)),
            (10, mav.heartbeat_encode(w.COMPANION_MAV_TYPE, w.COMPANION_AUTOPILOT, 0, 0, 0).pack(mav)),
        ],
    )
    kinds = [(line.kind, line.t_ms, line.reason) for line in lines[:-2]]
    assert kinds == [
        ("reject", 0, "disarmed"),
        ("arm", 1, None),
        ("cmd", 2, None),
        ("disarm", 3, None),
        ("reject", 4, "disarmed"),
        ("reject", 5, "arm_param"),
        ("arm", 7, None),
        ("arm", 8, None),
    ]
    assert events_of(lines, "cmd")[0].omega_rad_s == (100.0, 200.0, 300.0, 400.0)
    counters, state = final(lines)
    assert state.armed and state.omega_rad_s == (0.0, 0.0, 0.0, 0.0)  # the disarm zeroed them
    assert (counters["arms"], counters["disarms"], counters["ignored"]) == (3, 1, 3)
    assert (counters["reject_disarmed"], counters["reject_arm_param"]) == (2, 1)


@pytest.mark.parametrize(
    ("active", "omega", "reason"),
    [
        (0b0111, [1.0, 2.0, 3.0, 4.0], "mask"),
        (0b11111, [1.0, 2.0, 3.0, 4.0], "mask"),
        (0b1111, [1.0, math.nan, 3.0, 4.0], "nonfinite"),
        (0b1111, [1.0, 2.0, math.inf, 4.0], "nonfinite"),
        (0b1111, [-math.inf, 2.0, 3.0, 4.0], "nonfinite"),
        (0b1111, [1.0, 2.0, 3.0, -1e-6], "negative"),
        (0b1111, [1.0, 2.0, 3.0, -F32_MIN_SUBNORMAL], "negative"),
        (0b1111, [F32_ABOVE_1000, 2.0, 3.0, 4.0], "above_max"),
        (0b1111, [1.0, 2.0, 3.0, 600.0], "above_max"),  # with omega_max 500 below
    ],
)
def test_each_rejection_rule_rejects_the_whole_command(cref, mav, active, omega, reason):
    omega_max = 500.0 if omega[3] == 600.0 else 1000.0
    lines = run_cref(
        cref,
        [
            (0, arm(mav)),
            (1, command(mav, 1000, [5.0, 6.0, 7.0, 8.0])),
            (2, command(mav, 2000, omega, active)),
        ],
        omega_max_rad_s=omega_max,
    )
    assert [(x.kind, x.reason) for x in lines[:-2]] == [("arm", None), ("cmd", None), ("reject", reason)]
    counters, state = final(lines)
    assert counters[f"reject_{reason}"] == 1 and counters["commands"] == 1
    assert state.omega_rad_s == (5.0, 6.0, 7.0, 8.0)  # nothing of the bad command was applied


def test_omega_max_itself_is_accepted(cref, mav):
    lines = run_cref(
        cref, [(0, arm(mav)), (1, command(mav, 1, [500.0, 0.0, -0.0, 500.0]))], omega_max_rad_s=500.0
    )
    assert events_of(lines, "cmd")[0].omega_rad_s == (500.0, 0.0, 0.0, 500.0)


def _watchdog_times(lines):
    return [line.t_ms for line in events_of(lines, "watchdog")]


def test_watchdog_fires_at_200_ms_not_199(cref, mav):
    ok = [1.0, 2.0, 3.0, 4.0]
    assert w.COMMAND_WATCHDOG_MS == 200
    quiet = run_cref(cref, [(0, arm(mav)), (0, command(mav, 0, ok)), (199, b"")])
    assert _watchdog_times(quiet) == [] and final(quiet)[1].armed
    fired = run_cref(cref, [(0, arm(mav)), (0, command(mav, 0, ok)), (199, b""), (200, b""), (500, b"")])
    assert _watchdog_times(fired) == [200]
    counters, state = final(fired)
    assert counters["watchdogs"] == 1 and not state.armed and state.omega_rad_s == (0.0,) * 4
    # A command at 199 restarts the count; one arriving at 399 is too late, the board is disarmed.
    late = run_cref(cref, [(0, arm(mav)), (199, command(mav, 1, ok)), (398, b""), (399, command(mav, 2, ok))])
    assert _watchdog_times(late) == [399]
    assert [x.reason for x in events_of(late, "reject")] == ["disarmed"]


def test_watchdog_runs_from_the_arm_and_ignores_rejected_commands(cref, mav):
    never = run_cref(cref, [(10, arm(mav)), (209, b""), (210, b"")])
    assert _watchdog_times(never) == [210]
    bad = [(0, arm(mav)), (0, command(mav, 0, [1.0] * 4))]
    bad += [(t, command(mav, t, [math.nan] * 4)) for t in (50, 100, 150, 199)] + [(200, b"")]
    assert _watchdog_times(run_cref(cref, bad)) == [200]
    disarmed = run_cref(cref, [(0, b""), (10_000, b"")])
    assert _watchdog_times(disarmed) == []


def test_watchdog_survives_the_millisecond_clock_wrap(cref, mav):
    start = 2**32 - 6
    lines = run_cref(cref, [(start, arm(mav)), (2**32 - 1, b""), (0, b""), (193, b""), (194, b"")])
    assert _watchdog_times(lines) == [194]


def test_parser_resynchronises_after_a_flipped_bit_a_cut_frame_and_a_bad_flag(cref, mav):
    frames = [command(mav, k, [float(k)] * 4) for k in range(7)]
    flipped = bytearray(frames[1])
    flipped[20] ^= 0x10  # a payload bit: the CRC catches it
    bad_flags = bytearray(frames[5])
    bad_flags[2] = 0x02  # an incompatibility flag this parser does not know: dropped at the header
    stream = frames[0] + flipped + frames[2] + frames[3][:20] + frames[4] + bad_flags + frames[6]
    lines = run_cref(cref, [(0, arm(mav)), (1, stream), (2, command(mav, 7, [7.0] * 4))])
    # The cut frame 3 takes frame 4's first bytes as its missing payload and fails its CRC; the
    # receive path then parses again from the byte after 3's start and finds frame 4 intact.
    assert [line.time_usec for line in events_of(lines, "cmd")] == [0, 2, 4, 6, 7]
    counters, _ = final(lines)
    assert counters["frames"] == 6 and counters["parse_errors"] >= 3


def test_noisy_line_decodes_intact_commands_exactly_and_accepts_no_corrupted_one(cref, mav):
    line = SerialLine(w.SERIAL_BAUD, bit_error_rate=1e-4, drop_rate=1e-3, seed=11)
    period_s = 1.0 / w.DEFAULT_CONTROL_RATE_HZ
    events = [(0, arm(mav))]
    sent: list[tuple[float, ...]] = []
    intact: list[bool] = []
    rng = random.Random(12)
    for k in range(4000):
        t_s = (k + 1) * period_s
        omega = [rng.uniform(0.0, 1000.0) for _ in range(4)]
        sent.append(tuple(f32(w) for w in omega))
        flips, drops = line.bits_flipped, line.bytes_dropped
        line.write(command(mav, k, omega), t_s)
        intact.append((line.bits_flipped, line.bytes_dropped) == (flips, drops))
        events.append((round(t_s * 1000), line.read(t_s)))
    events.append((round((4001 * period_s) * 1000), line.read(4001 * period_s)))
    lines = run_cref(cref, events)
    decoded = {x.time_usec: x.omega_rad_s for x in events_of(lines, "cmd")}
    assert not events_of(lines, "watchdog", "reject")
    for k, omega in decoded.items():
        assert intact[k], f"corrupted command {k} was accepted"
        assert omega == sent[k]
    # A frame that arrives intact while the parser is idle (its predecessor was decoded) is decoded.
    for k in range(1, 4000):
        if intact[k] and (k - 1) in decoded:
            assert k in decoded, f"intact command {k} after a decoded one was lost"
    # After a corrupted frame the parser is back within one maximum frame (280 bytes = 7 commands).
    for k in range(4000 - 8):
        if not intact[k]:
            assert any(j in decoded for j in range(k + 1, k + 9)), f"no resync after command {k}"
    corrupted = intact.count(False)
    counters, _ = final(lines)
    assert 150 < corrupted < 600  # about 3 % by bit errors, 4 % by drops
    assert len(decoded) >= 4000 - 2 * corrupted
    assert counters["commands"] == counters["frames"] - 1 == len(decoded)
    assert counters["parse_errors"] > corrupted // 2


def test_intact_frames_swallowed_by_a_corrupted_length_are_still_decoded(cref, mav):
    """A flipped length makes one bad frame eat the next ones; parsing again after its CRC failure
    finds them. With the length ending the bad frame exactly on a start byte (the plain parser then
    jumps straight into that frame, skipping the swallowed one), nothing is lost either."""
    frames = [command(mav, k, [float(k) + 0.5] * 4) for k in range(6)]
    assert {len(f) for f in frames} == {40}  # zero-truncated; the offsets below rely on it
    for bad_len in (120, 40 * 2 - 11):  # the plain parser loses frames 1-3, and frame 1
        bad = bytearray(frames[0])
        bad[1] = bad_len
        lines = run_cref(cref, [(0, arm(mav)), (1, bytes(bad) + b"".join(frames[1:]))])
        assert [line.time_usec for line in events_of(lines, "cmd")] == [1, 2, 3, 4, 5], bad_len
        assert [line.omega_rad_s for line in events_of(lines, "cmd")][0] == (1.5,) * 4


@pytest.mark.parametrize("seed", range(4))
def test_on_a_noisy_line_every_intact_command_is_decoded_and_no_corrupted_one(cref, mav, seed):
    """2e-4 bit errors and 0.2 % dropped bytes, 3000 commands: what arrived intact is decoded to the
    bit, nothing else is (all but the last frame's worth of bytes, see the flight test)."""
    rng = random.Random(seed)
    line = SerialLine(921600, bit_error_rate=2e-4, drop_rate=0.002, seed=seed)
    sent, events, t = {}, [], 0.0
    frames = [arm(mav) for _ in range(5)]
    for k in range(1, 3000):
        omega = [rng.uniform(0.0, 1000.0) for _ in range(4)]
        frames.append(command(mav, k * 4000, omega))
    for frame in frames:
        line.write(frame, t)
        t += 0.004
        events.append((int(t * 1000), line.read(t)))
    out = run_cref(cref, events)
    rx = b"".join(data for _, data in events)
    decoded = {ln.time_usec: ln.omega_rad_s for ln in events_of(out, "cmd")}
    plain = mavlink.MAVLink(None)
    must = 0
    for frame in frames[5:]:
        msg = plain.parse_buffer(frame)[0]
        sent[msg.time_usec] = tuple(msg.actuator[:4])
        p = rx.find(frame)
        if 0 <= p <= len(rx) - len(frame) - 280:
            must += 1
            assert msg.time_usec in decoded, msg.time_usec
    assert must > 2000 and line.bits_flipped > 0 and line.bytes_dropped > 0
    for time_usec, omega in decoded.items():
        assert omega == sent[time_usec]  # float32 on both sides: exact
