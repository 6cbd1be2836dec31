"""A step reaches the companion's tap (the flight log) only once its answer is out, and still whole."""

from __future__ import annotations

import pytest
from runtime_rig import Rig

from fcstack.app.fly import DEFAULT_ORIGIN_TEXT, make_autopilot, origin_from_text
from fcstack.config import load_gains
from fcstack.runtime.loop import run
from fcstack.trajectory import make_reference


class StepTap:
    """Remembers each recorded step's command, the controller's telemetry then, and what was sent before."""

    def __init__(self, rig: Rig):
        self.rig, self.steps = rig, []

    def step(self, now_s, sample, ref, t_s, cmd) -> None:
        tel = self.rig.controller.telemetry()
        self.steps.append((sample.time_boot_ms, tuple(cmd), tuple(tel["motor_cmd_rad_s"]), len(self.rig.commands)))

    def rpm(self, now_s, index, rpm) -> None:
        pass

    def event(self, now_s, kind, text) -> None:
        pass


def test_each_step_is_recorded_with_its_own_telemetry_after_its_command_went_out():
    rig = Rig(lockstep=True, duration_s=0.5)
    tap = rig.comp.tap = StepTap(rig)
    rig.run()
    rig.comp.after_send()  # the loop does this after every send and at its end; the rig leaves it to us
    assert len(tap.steps) == rig.comp.stats.samples >= 120
    for stamp, cmd, tel_cmd, sent_before in tap.steps:
        assert tel_cmd == cmd  # the controller had not stepped again: its telemetry is this step's
        assert any(s == stamp for _, s, _ in rig.commands[:sent_before])  # its command was out before
    assert [s for s, *_ in tap.steps] == sorted({s for s, *_ in tap.steps})  # each step once, in order


class _Transport:
    def __init__(self, log, datagrams):
        self.log, self.datagrams = log, list(datagrams)

    def send(self, data):
        self.log.append(("send", data))

    def recv(self, timeout_s):
        return self.datagrams.pop(0) if self.datagrams else b""

    def bind_sender(self):
        pass

    def release_peer(self):
        pass


class _Machine:
    peer_ok = True

    def __init__(self, log, n):
        self.log, self.n, self.outbox, self.answered = log, n, [], False

    @property
    def done(self):
        return self.n == 0

    def receive(self, data, now_s):
        self.n -= 1
        self.outbox.append(b"answer to " + data)
        self.answered = True

    def poll(self, now_s):
        return now_s + 0.001

    def after_send(self):
        self.log.append(("after_send",))


def test_the_loop_calls_after_send_once_the_answer_is_sent():
    log = []
    run(_Transport(log, [b"a", b"b"]), _Machine(log, 2))
    assert log[:4] == [("send", b"answer to a"), ("after_send",), ("send", b"answer to b"), ("after_send",)]
    assert log[4:] == [("after_send",)]  # and once more at the end (nothing left to record then)


def test_the_raw_tap_hears_a_datagram_and_its_answer_once_the_answer_is_sent():
    log = []
    run(_Transport(log, [b"a", b"b"]), _Machine(log, 2), raw_tap=lambda d, now, data: log.append((d, data)))
    assert log[:8] == [("send", b"answer to a"), ("rx", b"a"), ("tx", b"answer to a"), ("after_send",),
                       ("send", b"answer to b"), ("rx", b"b"), ("tx", b"answer to b"), ("after_send",)]


class _Failing(_Machine):
    def receive(self, data, now_s):
        raise RuntimeError("internal error")


def test_a_datagram_the_machine_fails_on_is_still_tapped():
    log = []
    with pytest.raises(RuntimeError):
        run(_Transport(log, [b"bad"]), _Failing(log, 1), raw_tap=lambda d, now, data: log.append((d, data)))
    assert ("rx", b"bad") in log


class RefTap(StepTap):
    def step(self, now_s, sample, ref, t_s, cmd) -> None:
        self.steps.append((sample.time_boot_ms, t_s, ref))


def test_the_next_reference_is_worked_out_after_the_send_and_a_lost_sample_gets_its_own():
    """A scripted reference is a function of time: the next period's is computed while the board takes
    its turn. Every step still flies the reference of its own time, also right after a lost sample."""
    dropped = []

    def lose_every_seventh(d, rig):
        if rig.sample_stamp(d) is not None and len(rig.sample_stamps) % 7 == 0:
            dropped.append(rig.sample_stamp(d))
            return ()
        return (d,)

    rig = Rig(lockstep=False, scenario="case-b", duration_s=1.0, to_companion=lose_every_seventh)
    exact = make_reference(rig.scenario.trajectory)
    asked = []

    def reference(t):
        asked.append(t)
        return exact(t)

    rig.comp.reference = reference
    tap = rig.comp.tap = RefTap(rig)
    rig.run()
    rig.comp.after_send()
    assert len(dropped) > 20 and len(tap.steps) > 200
    for _, t_s, ref in tap.steps:
        assert ref == exact(t_s)
    t0 = tap.steps[0][0]
    lost_t = {(s - t0) / 1000.0 for s in dropped}
    assert lost_t & set(asked)  # references worked out ahead for samples that never came
    assert len(asked) <= len(tap.steps) + len(dropped) + 1  # and otherwise once a step


def test_a_scripted_autopilot_flight_also_flies_each_step_on_the_reference_of_its_own_time():
    rig = Rig(lockstep=True, scenario="case-b", duration_s=0.6)
    exact = make_reference(rig.scenario.trajectory)
    asked = []

    def scripted(t):
        asked.append(t)
        return exact(t)

    rig.comp.autopilot = make_autopilot(rig.vehicle, load_gains(), rig.scenario.control_hz,
                                        origin_from_text(DEFAULT_ORIGIN_TEXT), scripted, 0.6)
    tap = rig.comp.tap = RefTap(rig)
    rig.run()
    rig.comp.after_send()
    assert len(tap.steps) == 151
    for _, t_s, ref in tap.steps:
        assert ref == exact(t_s)
    assert len(asked) == len(tap.steps)  # once a step: worked out ahead, never twice
