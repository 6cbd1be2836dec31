"""Faults with two real processes: ``fcstack sitl`` and ``fcstack fly`` over loopback UDP.

A killed or paused end must be noticed by the other within the contract's bounds (real time: 200 ms
command watchdog on the SITL, 100 ms navigation watchdog on the companion, each plus one control
period; lockstep: 2 s without progress), said so in its summary, and end with exit status 1.
"""

from __future__ import annotations

import signal
import time

import pytest
from runtime_procs import STARTUP_S, Procs, events, free_udp_port, seconds_in

pytestmark = pytest.mark.process

PERIOD_S = 0.004
SLACK_S = 0.003  # scheduling slack on a loaded 2-core machine, on top of the contract's bounds


def flying_pair(ps: Procs, tmp_path, lockstep: bool):
    """A hover that would last a minute of wall time (in lockstep ten simulated minutes: a simulated minute
    may pass within a second), once the companion is flying: 0.5 s after it starts arming, which is about
    110 samples answered at 250 Hz on an idle machine and 99 seen beside two CPU hogs (the tests ask 50)."""
    mode = ["--lockstep"] if lockstep else []
    duration = "600" if lockstep else "60"
    sitl, port = ps.sitl(tmp_path, "--scenario", "hover", "--duration", duration, *mode)
    fly = ps.fly(port, "--duration", duration)
    fly.wait_line("arming", STARTUP_S)
    time.sleep(0.5)
    return sitl, fly


def test_killed_companion_real_time_command_watchdog_stops_the_motors(tmp_path):
    with Procs() as ps:
        sitl, fly = flying_pair(ps, tmp_path, lockstep=False)
        t_kill = fly.signal(signal.SIGKILL)
        rc, s = sitl.finish(10)
        t_exit = time.monotonic()
    assert rc == 1 and s["ok"] is False and s["reason"] == "command watchdog: motors stopped and disarmed"
    (wd,) = events(s, "watchdog")
    after_s = seconds_in(wd["text"], r"after ([0-9.]+) s")
    print(f"SITL command watchdog {after_s:.3f} s after the last applied command; "
          f"exit {t_exit - t_kill:.3f} s after the kill")
    assert "motors 0" in wd["text"]
    assert 0.2 <= after_s <= 0.2 + PERIOD_S + SLACK_S
    assert s["commands_applied"] > 50 and s["commands_rejected"] == {}
    assert t_exit - t_kill < 1.5


def test_killed_companion_lockstep_ends_after_2_s_without_progress(tmp_path):
    with Procs() as ps:
        sitl, fly = flying_pair(ps, tmp_path, lockstep=True)
        t_kill = fly.signal(signal.SIGKILL)
        rc, s = sitl.finish(10)
        t_exit = time.monotonic()
    print(f"lockstep SITL exit {t_exit - t_kill:.3f} s after the kill (sim time {s['sim_time_s']:.3f} s)")
    assert rc == 1 and s["ok"] is False
    assert s["reason"] == "lockstep: no valid answer for 2 s: run ended"
    assert events(s, "error", "no valid answer for 2 s")
    assert s["sim_time_s"] > 1.0 and s["resends"] >= 15  # re-sent every 100 ms while waiting
    assert 2.0 - PERIOD_S <= t_exit - t_kill <= 2.0 + 0.5


@pytest.mark.parametrize("sig, lockstep", [
    pytest.param(signal.SIGKILL, False, id="kill-real-time"),
    pytest.param(signal.SIGSTOP, False, id="pause-real-time"),
    pytest.param(signal.SIGKILL, True, id="kill-lockstep", marks=pytest.mark.long),
    pytest.param(signal.SIGSTOP, True, id="pause-lockstep", marks=pytest.mark.long),
])
def test_lost_sitl_companion_stops_commanding_and_exits_non_zero(tmp_path, sig, lockstep):
    with Procs() as ps:
        sitl, fly = flying_pair(ps, tmp_path, lockstep)
        t_sig = sitl.signal(sig)
        rc, s = fly.finish(10)
        t_exit = time.monotonic()
        if sig == signal.SIGSTOP:
            sitl.signal(signal.SIGCONT)
            src, ss = sitl.finish(10)
            print(f"resumed SITL: exit {src}, {ss['reason']}")
    limit = 2.0 if lockstep else 0.1
    detected_s = seconds_in(s["reason"], r"no complete sample for ([0-9.]+) s")
    print(f"companion ({'lockstep' if lockstep else 'real time'}) saw no sample for {detected_s:.3f} s; "
          f"exit {t_exit - t_sig:.3f} s after the signal")
    assert rc == 1 and s["ok"] is False
    assert s["reason"].endswith(f"(limit {limit:g} s); motor commands stopped, disarm sent")
    assert events(s, "error", "navigation lost")
    assert f"fcstack fly: {s['reason']}" in fly.stderr
    assert limit <= detected_s <= limit + PERIOD_S + SLACK_S
    # Every sample was answered once, and nothing was commanded after the loss.
    assert s["commands_sent"] == s["samples"] > 50 and s["commands_suppressed"] == 0
    if sig == signal.SIGSTOP:
        # Resumed, the SITL finds it has been left alone (or disarmed) and ends too.
        assert ss["reason"] and ss["commands_rejected"] == {}
        assert src == (0 if ss["ok"] else 1)


def test_fly_started_before_sitl_waits_with_a_status_line_then_flies(tmp_path):
    port = free_udp_port()
    with Procs() as ps:
        fly = ps.fly(port, "--duration", "1")
        t_wait, line = fly.wait_line("waiting for the board's heartbeat", STARTUP_S)
        assert f"udpout:127.0.0.1:{port}" in line
        sitl, _ = ps.sitl(tmp_path, "--scenario", "hover", "--lockstep", "--duration", "5", port=port)
        rc, s = fly.finish(15)
        src, ss = sitl.finish(10)
    assert rc == 0 and s["ok"], s["reason"]
    assert s["mode"] == "lockstep" and s["samples"] == 251
    assert src == 0 and ss["reason"].startswith("disarmed by the companion")
    assert fly.stderr.index("waiting for the board") < fly.stderr.index("board found (lockstep); arming")


def test_real_time_hover_flies_and_reports_period_jitter(tmp_path):
    with Procs() as ps:
        sitl, port = ps.sitl(tmp_path, "--scenario", "hover", "--duration", "30")
        fly = ps.fly(port, "--duration", "2")
        rc, s = fly.finish(15)
        src, ss = sitl.finish(10)
    assert rc == 0 and s["ok"] and s["mode"] == "real time", s["reason"]
    assert src == 0 and ss["ok"] and ss["reason"].startswith("disarmed by the companion")
    assert s["samples"] == s["commands_sent"] == ss["commands_applied"] == 501
    assert ss["truth"]["pos_err_max_m"] < 1e-5 and ss["commands_rejected"] == {}
    jit, lat = s["period_jitter_us"], s["latency_us"]
    print(f"real-time hover: period jitter p50/p99/max {jit['p50']:.0f}/{jit['p99']:.0f}/{jit['max']:.0f} us, "
          f"latency p50/p99/max {lat['p50']:.0f}/{lat['p99']:.0f}/{lat['max']:.0f} us, "
          f"SITL late periods {ss['late_periods']}")
    assert lat["n"] == 501
    assert 0 <= jit["p50"] <= jit["p99"] <= jit["max"] < 50_000
    assert ss["late_periods"] < 25
