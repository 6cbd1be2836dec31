"""Fuzzing every receive path and loader with random and mutated input (hypothesis, fixed seeds).

A few seconds in CI; ``FCSTACK_FUZZ_EXAMPLES=5000 python -m pytest tests/test_fuzz.py`` runs longer. Each
property: no exception escapes, no out-of-range motor command is emitted or applied, and on a datagram
link no genuine navigation sample is lost to a foreign frame (another source, corrupted, cut, MAVLink 1,
or a signature block nobody can verify).
"""

from __future__ import annotations

import math
import os
from importlib import resources

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from fcstack.config import ConfigError, load_gains, load_scenario, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.core.taps import AppliedCommands
from fcstack.core.types import NavSample
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.link.nav import NavAssembler
from fcstack.link.signing import MavlinkSigning
from fcstack.runtime.companion import Companion
from fcstack.trajectory import make_reference
from sitl.board import BoardCore

EXAMPLES = int(os.environ.get("FCSTACK_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=EXAMPLES, derandomize=True, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
VEHICLE = load_vehicle()
OMEGA_MAX = VEHICLE.omega_max_rad_s

_board = MavlinkCodec(*BOARD)
_companion = MavlinkCodec(*COMPANION)
_strangers = [MavlinkCodec(2, 1), MavlinkCodec(1, 2), MavlinkCodec(255, 190)]
# Board-identity frames signed with a key this link does not have: their signature cannot be verified.
_signed_stranger = MavlinkCodec(*BOARD, signing=MavlinkSigning(bytes(range(32)), clock_s=lambda: 1.7e9))
_mav1 = mavlink.MAVLink(None, *BOARD)


def _templates(stamp: int) -> list[bytes]:
    """Well-formed frames of every kind either end may meet."""
    b = _board
    return [
        b.attitude_quaternion(stamp, (1.0, 0.0, 0.0, 0.0), (0.1, 0.2, 0.3)),
        b.local_position_ned(stamp, (1.0, 2.0, -3.0), (0.1, 0.0, 0.0)),
        b.heartbeat(2, 0, 0, 0),
        b.raw_rpm(1, 4000.0),
        b.statustext("x" * 50, 4),
        _companion.actuator_output_status(stamp, (400.0, 410.0, 420.0, 430.0)),
        _companion.command_long_arm(False, *BOARD),
        _companion.heartbeat(18, 8),
    ]


@st.composite
def foreign_datagram(draw) -> bytes:
    """One datagram that must change nothing: noise, a corrupted or cut frame, a stranger's frame, a
    MAVLink 1 frame, or a frame claiming a signature on an unsigned link."""
    stamp = draw(st.integers(0, 2**32 - 1))
    kind = draw(st.sampled_from(["noise", "flip", "cut", "stranger", "mavlink1", "signed", "mix"]))
    if kind == "noise":
        return draw(st.binary(min_size=1, max_size=300))
    frame = bytearray(draw(st.sampled_from(_templates(stamp))))
    if kind == "flip":
        i = draw(st.integers(1, len(frame) - 1))
        frame[i] ^= 1 << draw(st.integers(0, 7))
        return bytes(frame)
    if kind == "cut":
        return bytes(frame[: draw(st.integers(1, len(frame) - 1))])
    if kind == "stranger":
        codec = draw(st.sampled_from(_strangers))
        return codec.attitude_quaternion(stamp, (1.0, 0.0, 0.0, 0.0), (9.0, 0.0, 0.0)) + codec.local_position_ned(
            stamp, (100.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    if kind == "mavlink1":
        return mavlink.MAVLink_heartbeat_message(2, 0, 0, 0, 4, 3).pack(_mav1, force_mavlink1=True)
    if kind == "signed":
        cut = bytes(13) + bytes.fromhex("fd0901000002010000000000000002000004031fea")
        signed = _signed_stranger.attitude_quaternion(stamp, (1.0, 0.0, 0.0, 0.0), (5.0, 0.0, 0.0))
        return cut if draw(st.booleans()) else signed[: draw(st.integers(len(signed) - 13, len(signed)))]
    codec = draw(st.sampled_from(_strangers))
    return draw(st.binary(max_size=40)) + codec.heartbeat(2, 0) + draw(st.binary(max_size=40))


@FUZZ
@given(st.lists(st.lists(foreign_datagram(), max_size=4), min_size=20, max_size=20))
def test_no_genuine_sample_is_lost_to_a_foreign_datagram(foreign):
    rx = MavlinkCodec(*COMPANION, peer=BOARD, datagrams=True)
    nav = NavAssembler()
    genuine = MavlinkCodec(*BOARD)
    got = []
    for k, junk in enumerate(foreign):
        stamp = 4 * (k + 1)
        sample = genuine.attitude_quaternion(stamp, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.01 * k)) + (
            genuine.local_position_ned(stamp, (0.1 * k, 0.0, -1.0), (0.0, 0.0, 0.0)))
        for datagram in (*junk[:2], sample, *junk[2:]):
            nav.new_datagram()
            for msg in rx.feed(datagram):
                out = nav.push(msg)
                if isinstance(out, NavSample):
                    got.append(out.time_boot_ms)
    assert got == [4 * (k + 1) for k in range(20)]


def _flying_companion() -> tuple[Companion, MavlinkCodec]:
    ctrl = TlcController(VEHICLE, load_gains(), 250)
    comp = Companion(ctrl, make_reference(load_scenario("hover").trajectory), 100.0, 0.0, OMEGA_MAX,
                     MavlinkCodec(*COMPANION, peer=BOARD, datagrams=True))
    comp.receive(_board.heartbeat(2, 0, 0, 0), 0.0)
    comp.poll(0.0)
    comp.receive(_board.command_ack(400, mavlink.MAV_RESULT_ACCEPTED, *COMPANION), 0.001)
    assert comp.state.value == "flying"
    return comp, MavlinkCodec(0, 0, monitor=True)


@FUZZ
@given(st.lists(st.one_of(foreign_datagram(), st.binary(max_size=200)), min_size=1, max_size=30),
       st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True, width=32),
                          st.floats(-2.0, 2.0, width=32)), min_size=1, max_size=10))
def test_the_companion_never_raises_nor_sends_an_out_of_range_command(datagrams, values):
    comp, spy = _flying_companion()
    t = 0.002
    for k, d in enumerate(datagrams):
        v, q = values[k % len(values)]
        forged = _board.attitude_quaternion(4 * (k + 1), (q, 0.0, 0.0, 0.0), (v, 0.0, 0.0)) + (
            _board.local_position_ned(4 * (k + 1), (v, 0.0, 0.0), (0.0, v, 0.0)))
        for data in (d, forged):
            comp.receive(data, t)
            comp.poll(t)
            t += 0.001
    for m in spy.feed(b"".join(comp.outbox)):
        if m.get_type() == "ACTUATOR_OUTPUT_STATUS":
            assert all(math.isfinite(w) and 0.0 <= w <= OMEGA_MAX for w in m.actuator[:4])


@FUZZ
@given(st.lists(st.one_of(foreign_datagram(), st.binary(max_size=200)), min_size=1, max_size=30),
       st.lists(st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=4, max_size=4))
def test_the_board_never_raises_nor_applies_an_invalid_command(datagrams, omega):
    applied = AppliedCommands()
    board = BoardCore(VEHICLE, load_scenario("hover"), True, 0.0, 10.0, tap=applied,
                      codec=MavlinkCodec(*BOARD, peer=COMPANION, datagrams=True))
    board.receive(_companion.heartbeat(18, 8), 0.0)
    board.receive(_companion.command_long_arm(True, *BOARD), 0.0)
    assert board.armed
    t = 0.001
    for d in datagrams:
        for data in (d, _companion.actuator_output_status(board.pending_ms, tuple(omega))):
            board.receive(data, t)
            board.poll(t)
            t += 0.001
    assert all(all(math.isfinite(w) and 0.0 <= w <= OMEGA_MAX for w in cmd) for cmd in applied.commands)


_SHIPPED = {name: resources.files("fcstack.data").joinpath(name).read_text()
            for name in ("vehicle.toml", "gains.toml", "scenarios/case-b.toml")}
_LOADERS = {"vehicle.toml": load_vehicle, "gains.toml": load_gains, "scenarios/case-b.toml": load_scenario}
_VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**400, 10**400),
                    st.text(max_size=5), st.booleans(), st.lists(st.floats(), max_size=4))


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, str):
        return '"' + v.encode("unicode_escape").decode().replace('"', "") + '"'
    return str(v)


@FUZZ
@given(st.sampled_from(sorted(_SHIPPED)), st.data())
def test_a_mutated_parameter_file_loads_valid_or_fails_with_one_line(tmp_path_factory, name, data):
    lines = _SHIPPED[name].splitlines()
    keyed = [i for i, ln in enumerate(lines) if "=" in ln and not ln.lstrip().startswith("#")]
    for i in data.draw(st.lists(st.sampled_from(keyed), min_size=1, max_size=3)):
        key = lines[i].split("=", 1)[0]
        lines[i] = f"{key}= {_toml_value(data.draw(_VALUES))}"
    path = tmp_path_factory.mktemp("fuzz") / name.replace("/", "-")
    path.write_text("\n".join(lines) + "\n")
    try:
        loaded = _LOADERS[name](path)
    except ConfigError as e:
        assert "\n" not in str(e) and str(path) in str(e)
        return
    for field in loaded.__slots__:
        value = getattr(loaded, field)
        if isinstance(value, float):
            assert math.isfinite(value), field


@FUZZ
@given(st.text(max_size=400))
def test_any_text_is_a_vehicle_or_a_one_line_error(text):
    try:
        load_vehicle(text=text, label="fuzz")
    except ConfigError as e:
        assert "\n" not in str(e).strip("\n") or "not valid TOML" in str(e)
