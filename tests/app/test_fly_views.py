"""``fly`` watched: the status line through its callback, the live view beside the log, a server that
cannot start refused before the arm."""

from __future__ import annotations

import contextlib
import socket
import threading
import time

import pytest

from fcstack.app.fly import fly
from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.core.wire import BOARD, COMPANION
from fcstack.link.codec import MavlinkCodec
from fcstack.logs import read_log
from fcstack.replay import replay
from fcstack.runtime.live import LiveViewError
from fcstack.runtime.loop import run
from fcstack.trajectory import make_reference
from fcstack.transport import LinkClosed, open_link
from sitl.board import BoardCore


def _serve(link, board):
    with contextlib.suppress(LinkClosed):
        run(link, board)


def _fly(duration_s, **kw):
    vehicle, gains, scenario = load_vehicle(), load_gains(), load_scenario("hover")
    board_link = open_link("udpin:127.0.0.1:0")
    board = BoardCore(vehicle, scenario, True, time.monotonic(), duration_s + 1.0,
                      codec=MavlinkCodec(*BOARD, peer=COMPANION, datagrams=True))
    th = threading.Thread(target=_serve, args=(board_link, board), daemon=True)
    th.start()
    link = open_link(f"udpout:127.0.0.1:{board_link.local_address[1]}")
    try:
        out = fly(link, TlcController(vehicle, gains, 250), make_reference(scenario.trajectory), duration_s,
                  vehicle, None, {"vehicle.toml": vehicle.source_text, "gains.toml": gains.source_text},
                  {"control_hz": 250, "mode": "position", "structure": "improved", "trajectory": "hover"},
                  connect="udpout", lockstep=None, wait_s=10.0, no_log=False, **kw)
    except BaseException:
        board_link.close()  # the board waits for nobody now: end its loop
        raise
    th.join(10)
    board_link.close()
    return out

@pytest.mark.process
def test_status_lines_and_live_view_beside_the_log(tmp_path, monkeypatch):
    monkeypatch.setattr("fcstack.app.common.STATUS_PERIOD_S", 0.0)  # a line a step: the short flight shows many
    said, status = [], []
    out = _fly(2.0, log=str(tmp_path / "f.mcap"), progress=said.append, status=status.append,
               foxglove="127.0.0.1:0")
    assert out["ok"], out
    assert any(s.startswith("live view on ws://127.0.0.1:") for s in said), said
    assert len(status) >= 400  # 2 s at 250 Hz
    assert status[-1].startswith("t    2.00 s") and "pos err" in status[-1] and "saturated" in status[-1]
    log = read_log(tmp_path / "f.mcap")
    assert log.complete and len(log.topic("/nav")) == 501 and log.topic("/foxglove/tf")
    r = replay(tmp_path / "f.mcap")
    assert r["compared"] == 501 and r["max_abs_diff_rad_s"] == 0.0


@pytest.mark.process
def test_a_live_view_that_cannot_start_is_bad_input_before_the_arm(tmp_path):
    holder = socket.socket()
    holder.bind(("127.0.0.1", 0))
    holder.listen()
    try:
        with pytest.raises(LiveViewError, match="cannot start the server"):
            _fly(1.0, log=str(tmp_path / "f.mcap"), foxglove=f"127.0.0.1:{holder.getsockname()[1]}")
    finally:
        holder.close()
    log = read_log(tmp_path / "f.mcap")
    assert log.complete and not log.topic("/nav") and not [e for e in log.events if e.data["kind"] == "arm"]
