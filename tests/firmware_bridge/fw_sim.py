"""Flying a board in process on a simulated 1 ms clock: the companion stack (TLC) against BoardCore or
the host firmware, for the tests that compare them and for the expected figures of emulated flights."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from fcstack.config import load_gains
from fcstack.control.tlc import TlcController
from fcstack.core.taps import AppliedCommands
from fcstack.runtime.companion import Companion
from fcstack.trajectory import make_reference
from sitl.board import BoardCore


class TruthTrack(AppliedCommands):
    """A ``BoardTap`` that keeps the true state of every period, and every applied command (short runs)."""

    def __init__(self) -> None:
        super().__init__()
        self.states: list = []

    def truth(self, now_s, time_boot_ms, t_s, state) -> None:
        self.states.append((t_s, state))


class PyBoard:
    def __init__(self, core: BoardCore) -> None:
        self.core = core

    @property
    def done(self) -> bool:
        return self.core.done

    def step(self, t_ms: int, now_s: float, companion: bytes = b"") -> bytes:
        self.core.poll(now_s)
        if companion:
            self.core.receive(companion, now_s)
        out = b"".join(self.core.outbox)
        self.core.outbox.clear()
        return out


def fly_in_process(board, lockstep: bool, duration_s: float, scenario, vehicle, inject=None, mute_from_ms=None,
                   drop_at_ms=(), max_ms=20000, codec=None):
    """Fly ``board`` with a companion on a 1 ms clock; the board's messages and the companion."""
    comp = Companion(TlcController(vehicle, load_gains(), scenario.control_hz, "position"),
                     make_reference(scenario.trajectory), duration_s, 0.0, vehicle.omega_max_rad_s, codec=codec)
    down = bytearray()
    to_board = b""
    for t_ms in range(max_ms):
        now_s = t_ms / 1000.0
        out = board.step(t_ms, now_s, to_board)
        down += out
        if board.done:
            break
        if out:
            comp.receive(out, now_s)
        comp.poll(now_s)
        to_board = b"".join(comp.outbox)
        comp.outbox.clear()
        if t_ms in drop_at_ms or (mute_from_ms is not None and t_ms >= mute_from_ms):
            to_board = b""
        if inject is not None:
            to_board = inject(t_ms) + to_board
    return messages(bytes(down)), comp


def messages(data: bytes) -> dict[str, list]:
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    by_type: dict[str, list] = {}
    for msg in mav.parse_buffer(data) or []:
        d = msg.to_dict()
        kind = d.pop("mavpackettype")
        by_type.setdefault(kind, []).append(d)
    return by_type


