"""Bad input on the companion's side of the link, fed to the sans-I/O Companion on a fake clock.

Each kind of junk must be dropped, show in the summary (link counters or ``nav_rejected``), never
reach the controller, and leave the flight on the good samples intact; when good samples stop, the
navigation watchdog must end the flight. The hover starts at trim, so a genuine flight tracks to
about 1e-7 m: any junk that reached the controller would show far above the bounds used here.
"""

from __future__ import annotations

import math
import random
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink
from runtime_rig import Rig

from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.core.wire import COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.sim.run import run_scenario

SAMPLES_1S = 251  # samples answered in a 1 s flight at 250 Hz (t = 0 .. 1 s)
PERIOD_S = 0.004
STRANGERS = [MavlinkCodec(2, 1), MavlinkCodec(1, 2), MavlinkCodec(*COMPANION), MavlinkCodec(0, 0, monitor=True)]


def only_nonzero(d: dict) -> dict:
    return {k: v for k, v in d.items() if v}


def noise(rng: random.Random, n_max: int = 120) -> bytes:
    return bytes(rng.randrange(256) for _ in range(rng.randrange(1, n_max)))


# --- the link layer: noise, truncation, CRC, strangers -----------------------------------------------


@pytest.mark.parametrize("lockstep", [False, True], ids=["real-time", "lockstep"])
def test_noise_and_truncated_frames_are_counted_and_the_flight_goes_on(lockstep):
    rng = random.Random(1)

    def hook(d, rig):
        if rig.sample_stamp(d) is None:
            return [d]
        return [noise(rng), d[:30], d, noise(rng)]  # d[:30]: the attitude frame cut short

    rig = Rig(lockstep=lockstep, to_companion=hook).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s = rig.comp.summary()
    assert s["samples"] == SAMPLES_1S
    assert s["link"]["parse_errors"] > 250 and s["link"]["crc_errors"] > 0


def test_crc_errors_cost_only_the_corrupted_samples_in_real_time():
    corrupted = []

    def hook(d, rig):
        stamp = rig.sample_stamp(d)
        if stamp is None or (stamp // 4) % 3:
            return [d]
        corrupted.append(stamp)
        b = bytearray(d)
        b[15] ^= 0x40  # inside the attitude payload: its CRC no longer matches
        return [bytes(b)]

    rig = Rig(to_companion=hook).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s = rig.comp.summary()
    armed = [t for t in corrupted if t >= rig.controller.navs[0].time_boot_ms]
    assert s["link"]["crc_errors"] == len(corrupted)
    assert s["samples"] == SAMPLES_1S - len([t for t in armed if t <= rig.controller.navs[-1].time_boot_ms])
    assert not {n.time_boot_ms for n in rig.controller.navs} & set(corrupted)


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
def test_lockstep_resend_recovers_a_corrupted_sample(signed):
    """The first copy of every 10th sample is corrupted; the resend 100 ms later must be accepted."""
    seen = set()

    def hook(d, rig):
        stamp = rig.sample_stamp(d)
        if stamp is None or stamp in seen or (stamp // 4) % 10 or not rig.board.armed:
            return [d]
        seen.add(stamp)
        b = bytearray(d)
        b[15] ^= 0x40
        return [bytes(b)]

    rig = Rig(lockstep=True, to_companion=hook, key=bytes(range(32)) if signed else None).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s, b = rig.comp.summary(), rig.board.summary()
    assert s["samples"] == SAMPLES_1S
    assert b["resends"] == s["link"]["crc_errors"] == len(seen) > 20
    # A resend is framed anew: no replay verdict, and only the corrupted frames count as lost.
    assert s["link"]["replayed"] == 0 and s["link"]["seq_lost"] == len(seen)


@pytest.mark.parametrize("direction", ["answer", "sample"])
def test_signed_lockstep_survives_one_lost_datagram(direction):
    lost = []

    def drop_once(d, rig):
        wanted = (d[7] | d[8] << 8) == mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS if direction == "answer" \
            else rig.sample_stamp(d) is not None
        if wanted and not lost and len(rig.commands) == 100:
            lost.append(d)
            return []
        return [d]

    hooks = {"to_board": drop_once} if direction == "answer" else {"to_companion": drop_once}
    rig = Rig(lockstep=True, key=bytes(range(32)), **hooks).run()
    assert lost
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    assert rig.board.summary()["resends"] == 1
    assert rig.comp.summary()["link"]["replayed"] == 0


def test_frames_from_other_systems_are_dropped():
    """Strangers send samples far from the truth and disarmed heartbeats; none of it may count."""

    def hook(d, rig):
        stamp = rig.sample_stamp(d)
        if stamp is None:
            return [d]
        out = []
        for c in STRANGERS:
            out.append(c.attitude_quaternion(stamp, (0.0, 1.0, 0.0, 0.0), (5.0, 5.0, 5.0))
                       + c.local_position_ned(stamp, (9.0, 9.0, 9.0), (1.0, 1.0, 1.0)))
            out.append(c.heartbeat(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0))
        return [*out, d]

    rig = Rig(to_companion=hook).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s = rig.comp.summary()
    assert s["samples"] == SAMPLES_1S
    assert s["link"]["wrong_source"] == 3 * len(STRANGERS) * len(rig.sample_stamps)
    assert all(n.q_body_to_ned[0] > 0.999 for n in rig.controller.navs)


# --- the navigation layer: values and stamps ---------------------------------------------------------


def replace_every_other_sample(**values):
    replaced = []

    def hook(d, rig):
        stamp = rig.sample_stamp(d)
        if stamp is None or (stamp // 4) % 2:
            return [d]
        replaced.append(stamp)
        return [rig.sample(stamp, **values)]

    return hook, replaced


@pytest.mark.parametrize("values, counter", [
    ({"q": (math.nan, 0.0, 0.0, 0.0)}, "non_finite"),
    ({"q": (1.0, math.inf, 0.0, 0.0)}, "non_finite"),
    ({"q": (2.0, 0.0, 0.0, 0.0)}, "bad_quaternion_norm"),
    ({"q": (0.0, 0.0, 0.0, 0.0)}, "bad_quaternion_norm"),
    ({"q": (0.99, 0.0, 0.0, 0.0)}, "bad_quaternion_norm"),
    ({"omega": (0.0, math.nan, 0.0)}, "non_finite"),
    ({"omega": (0.0, 0.0, -math.inf)}, "non_finite"),
    ({"pos": (0.0, 0.0, -math.inf)}, "non_finite"),
    ({"pos": (math.nan, 0.0, 0.0)}, "non_finite"),
    ({"vel": (math.nan, 0.0, 0.0)}, "non_finite"),
], ids=["q-nan", "q-inf", "q-norm-2", "q-norm-0", "q-norm-0.99", "rate-nan", "rate-inf", "pos-inf", "pos-nan",
        "vel-nan"])
def test_unusable_samples_are_dropped_counted_and_skipped(values, counter):
    hook, replaced = replace_every_other_sample(**values)
    rig = Rig(to_companion=hook).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s = rig.comp.summary()
    nav = only_nonzero(s["nav_rejected"])
    assert nav[counter] == len(replaced)
    # The good half of each replaced sample is never paired: its stamp had a refused half.
    assert nav["poisoned"] == len(replaced)
    assert s["samples"] + len([t for t in replaced if t >= rig.controller.navs[0].time_boot_ms]) == SAMPLES_1S
    assert not {n.time_boot_ms for n in rig.controller.navs} & set(replaced)


def test_quaternion_slightly_off_unit_norm_is_renormalised_and_used():
    scale = 1.0 + 5e-4  # inside the 1e-3 tolerance

    def hook(d, rig):
        if rig.sample_stamp(d) is None:
            return [d]
        att, pos = rig.messages(d)
        q = (scale * att.q1, scale * att.q2, scale * att.q3, scale * att.q4)
        return [rig.forge.attitude_quaternion(att.time_boot_ms, q, (att.rollspeed, att.pitchspeed, att.yawspeed))
                + rig.forge.local_position_ned(pos.time_boot_ms, (pos.x, pos.y, pos.z), (pos.vx, pos.vy, pos.vz))]

    rig = Rig(to_companion=hook).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s = rig.comp.summary()
    assert s["samples"] == SAMPLES_1S and s["nav_rejected"]["bad_quaternion_norm"] == 0
    for n in rig.controller.navs:
        assert math.sqrt(sum(c * c for c in n.q_body_to_ned)) == pytest.approx(1.0, abs=1e-12)


def test_stamps_going_backwards_are_dropped():
    """After each sample: the previous sample again, and an older one claiming to be 3 m away."""
    prev = []

    def hook(d, rig):
        stamp = rig.sample_stamp(d)
        if stamp is None:
            return [d]
        out = [d, *prev[-1:]]
        if stamp >= 40:
            out.append(rig.sample(stamp - 40, pos=(3.0, 0.0, 0.0)))
        prev.append(d)
        return out

    rig = Rig(to_companion=hook).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s = rig.comp.summary()
    assert s["samples"] == SAMPLES_1S
    assert s["nav_rejected"]["backwards"] > 3 * SAMPLES_1S
    stamps = [n.time_boot_ms for n in rig.controller.navs]
    assert all(b - a == 4 for a, b in zip(stamps, stamps[1:]))


def test_repeated_stamps_are_answered_again_without_stepping_the_controller():
    """Each sample arrives twice, then a third time with the same stamp but other content."""

    def hook(d, rig):
        stamp = rig.sample_stamp(d)
        if stamp is None:
            return [d]
        return [d, d, rig.sample(stamp, pos=(3.0, 0.0, 0.0))]

    rig = Rig(to_companion=hook).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s = rig.comp.summary()
    assert len(rig.controller.navs) == s["samples"] == SAMPLES_1S
    assert s["repeats_answered"] == 2 * SAMPLES_1S - 2  # the last sample ends the flight: no repeats
    by_stamp = {}
    for _, stamp, omega in rig.commands:
        by_stamp.setdefault(stamp, set()).add(omega)
    assert all(len(v) == 1 for v in by_stamp.values())  # a repeat gets the very same answer


def test_position_without_its_attitude_is_dropped():
    """A lone position 1 ms after each sample (claiming 100 m off), and every 5th attitude half lost."""
    lost_att = []

    def hook(d, rig):
        stamp = rig.sample_stamp(d)
        if stamp is None:
            return [d]
        lone = rig.forge.local_position_ned(stamp + 1, (100.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        if (stamp // 4) % 5 == 0:
            lost_att.append(stamp)
            return [d[d[1] + 12:], lone]  # the position half only
        return [d, lone]

    rig = Rig(to_companion=hook).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s = rig.comp.summary()
    assert s["nav_rejected"]["unpaired"] >= len(rig.sample_stamps)
    assert not {n.time_boot_ms for n in rig.controller.navs} & set(lost_att)
    assert s["samples"] + len([t for t in lost_att if t >= rig.controller.navs[0].time_boot_ms]) == SAMPLES_1S


# --- volume, watchdog, controller output ------------------------------------------------------------


def junk_datagrams(rig: Rig, rng: random.Random, stamp: int, k: int) -> bytes:
    """One datagram of junk that is unusable by itself (never a well-formed sample from the board)."""
    kind = k % 8
    if kind == 0:
        return noise(rng, 200)
    if kind == 1:
        b = bytearray(rig.forge.local_position_ned(stamp, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0)))
        b[12] ^= 0xFF
        return bytes(b)
    if kind == 2:
        c = STRANGERS[k % len(STRANGERS)]
        return c.attitude_quaternion(stamp, (1.0, 0.0, 0.0, 0.0), (9.0, 9.0, 9.0)) + c.heartbeat(2, 3)
    if kind == 3:
        return rig.sample(stamp, q=(math.nan, 0.0, 0.0, 0.0), pos=(math.inf, 0.0, 0.0))
    if kind == 4:
        return rig.forge.attitude_quaternion(stamp, (0.5, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    if kind == 5:
        return rig.sample(stamp, omega=(math.nan, 0.0, 0.0), vel=(0.0, math.nan, 0.0))
    if kind == 6:
        return rig.forge.local_position_ned(stamp, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0))[:25]
    return rig.forge.attitude_quaternion(stamp, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))[:-3]


def test_a_burst_of_10000_datagrams_in_one_second():
    rng = random.Random(2)
    sent = [0]

    def hook(d, rig):
        stamp = rig.sample_stamp(d)
        if stamp is None or not 0.2 <= rig.t < 1.2:
            return [d]
        burst = [junk_datagrams(rig, rng, stamp, sent[0] + i) for i in range(40)]
        sent[0] += 40
        return [*burst[:20], d, *burst[20:]]

    t0 = time.perf_counter()
    rig = Rig(to_companion=hook, duration_s=1.5).run()
    cpu_s = time.perf_counter() - t0
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s = rig.comp.summary()
    assert sent[0] == 10_000
    assert s["samples"] == round(1.5 * 250) + 1
    link, nav = s["link"], s["nav_rejected"]
    per_kind = 10_000 // 8
    assert link["wrong_source"] == 2 * per_kind  # two frames in each stranger datagram
    # Of each junk pair the first bad half is counted by its fault; the second then meets a poisoned stamp.
    assert nav["non_finite"] == 2 * per_kind and nav["bad_quaternion_norm"] == per_kind
    assert nav["poisoned"] >= 2 * per_kind
    # Noise, CRC and the two truncations; a cut frame and the datagram after it may count once together.
    assert link["crc_errors"] + link["parse_errors"] + link["truncated"] >= 0.9 * 4 * per_kind
    assert cpu_s < 5.0  # the whole 1.5 s flight with its 10,000 extra datagrams, both ends


@pytest.mark.parametrize("lockstep", [False, True], ids=["real-time", "lockstep"])
def test_navigation_watchdog_ends_the_flight_when_good_samples_stop(lockstep):
    """After 100 answered samples the board falls silent; junk (bad samples included) keeps coming."""
    rng = random.Random(3)
    k = [0]

    def hook(d, rig):
        if len(rig.commands) < 100:
            return [d]
        k[0] += 1
        return [junk_datagrams(rig, rng, rig.sample_stamps[-1] if rig.sample_stamps else 0, k[0])]

    rig = Rig(lockstep=lockstep, to_companion=hook, duration_s=10.0)
    # The silent board keeps polling; junk keeps arriving every 2 ms of the fake clock.
    rig.run(until_s=8.0)
    s = rig.comp.summary()
    limit = 2.0 if lockstep else 0.1
    assert rig.comp.done and s["ok"] is False and rig.comp.exit_code == 1
    assert s["reason"].startswith("navigation lost") and f"limit {limit:g} s" in s["reason"]
    reaction = rig.disarm_sent_s - rig.last_sample_s
    assert limit <= reaction <= limit + PERIOD_S
    assert all(t <= rig.last_sample_s for t, _, _ in rig.commands)  # nothing commanded after the loss
    rig.assert_commands_sane()


@pytest.mark.parametrize("bad", [math.nan, math.inf, -1.0, 1000.001], ids=["nan", "inf", "negative", "above-max"])
def test_controller_output_out_of_range_is_never_sent(bad):
    """From the 101st step on the controller answers garbage: nothing leaves, the board's watchdog acts."""
    rig = Rig(controller_kw={"broken_after": 100, "broken_value": bad}).run()
    s, b = rig.comp.summary(), rig.board.summary()
    rig.assert_commands_sane()
    assert len(rig.commands) == s["commands_sent"] == 100
    assert s["commands_suppressed"] >= 1
    assert b["reason"] == "command watchdog: motors stopped and disarmed" and b["commands_rejected"] == {}
    # The board's STATUSTEXT reaches the companion's events, then its disarmed heartbeat ends the flight.
    assert any(e["text"].startswith("board: command watchdog") for e in s["events"])
    assert s["ok"] is False and s["reason"].startswith("the board disarmed during the flight: command watchdog")


def test_messages_with_a_field_named_id_are_not_taken_for_others():
    """STATUSTEXT and RAW_IMU carry a payload field ``id``; its value must not be read as the message id."""
    rig = Rig()
    rig.run_for(0.2)
    board_codec = MavlinkCodec(1, 1)
    for fake_id in (mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_COMMAND_ACK,
                    mavlink.MAVLINK_MSG_ID_RAW_RPM):
        rig.inject(board_codec.encode(mavlink.MAVLink_statustext_message(6, b"hello", fake_id, 0)))
        if fake_id < 256:
            rig.inject(board_codec.encode(mavlink.MAVLink_raw_imu_message(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, fake_id, 0)))
    assert sum(1 for e in rig.comp.stats.statustext if e == "hello") == 5
    rig.run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)


def test_seeded_sensor_noise_lockstep_does_not_depend_on_the_wait_before_arming(tmp_path):
    scenario = tmp_path / "hover-noise.toml"
    scenario.write_text('name = "hover-noise"\nduration_s = 20.0\nmode = "position"\n[trajectory]\nkind = "hover"\n'
                        "[noise]\nenabled = true\nseed = 7\n")
    prompt = Rig(lockstep=True, scenario=str(scenario)).run()
    late = Rig(lockstep=True, scenario=str(scenario), to_companion=lambda d, rig: [d] if rig.t > 0.5 else []).run()
    assert late.board.summary()["events"][0]["t_wall_s"] > 0.9  # armed at the board's next heartbeat
    ref = run_scenario(load_vehicle(), load_gains(), load_scenario(str(scenario)), duration_s=1.0)
    assert prompt.applied.commands == late.applied.commands == ref.commands[:SAMPLES_1S]


@pytest.mark.parametrize("lockstep", [False, True], ids=["real-time", "lockstep"])
@pytest.mark.parametrize("ahead_ms", [200, 100_000])
def test_a_sample_stamped_far_ahead_is_refused_and_the_flight_goes_on(lockstep, ahead_ms):
    """One CRC-valid sample (or a lone position half) from the future must not end or fake-end the flight."""
    sent = []

    def hook(d, rig):
        stamp = rig.sample_stamp(d)
        if stamp is None or stamp < 400 or sent:
            return [d]
        sent.append(stamp)
        forged = rig.sample(stamp + ahead_ms, pos=(5.0, 0.0, 0.0))
        return [d, forged, rig.forge.local_position_ned(stamp + 2 * ahead_ms, (5.0, 0.0, 0.0), (0.0, 0.0, 0.0))]

    rig = Rig(lockstep=lockstep, to_companion=hook).run()
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    s = rig.comp.summary()
    assert s["samples"] == SAMPLES_1S
    assert s["nav_rejected"]["future"] == 3


@pytest.mark.parametrize("lockstep", [False, True], ids=["real-time", "lockstep"])
def test_a_lost_arm_ack_does_not_lose_the_flight(lockstep):
    """The board's armed heartbeat stands for a lost ACK; in lockstep the re-sent first sample is flown."""
    dropped = []

    def hook(d, rig):
        msgs = rig.messages(d)
        if not dropped and any(type(m).id == mavlink.MAVLINK_MSG_ID_COMMAND_ACK for m in msgs):
            dropped.append(rig.t)
            return []
        return [d]

    rig = Rig(lockstep=lockstep, to_companion=hook).run()
    assert dropped
    rig.assert_flew_ok(pos_err_max_m=1e-5)
    assert rig.comp.summary()["samples"] >= SAMPLES_1S - 1
