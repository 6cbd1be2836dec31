"""Watching a run: the flight's channels streamed live to Foxglove, and a terminal status line.

``LiveView`` serves the same channels as the log (``/nav``, ``/foxglove/tf``, ...) over Foxglove's
WebSocket protocol (``foxglove-sdk``'s server). With a log it adds the server to the log writer's
channels, so each record is encoded once, on the writer's side of the queue; without a log it runs
a writer without file for the same purpose. Either way the control loop only appends to a bounded
queue (drops counted in the writer's stats), and the server's own per-client backlog drops the
oldest data for a slow viewer.

``StatusLine`` is a tap: a few times a second it prints simulated time, position error, the rate of
answered samples and the share of saturated steps on stderr (one line rewritten on a terminal, a
line every few seconds in a file or pipe).
"""

from __future__ import annotations

import math
import sys
import time

DEFAULT_FOXGLOVE = "127.0.0.1:8765"


class LiveViewError(ValueError):
    """A bad ``--foxglove`` address, or a server that cannot start; one line."""


def add_view_options(p) -> None:
    """``--foxglove [HOST:PORT]`` and ``--quiet`` for a command that runs a flight."""
    p.add_argument("--foxglove", nargs="?", const=DEFAULT_FOXGLOVE, metavar="HOST:PORT",
                   help=f"stream the flight live to Foxglove over WebSocket (default address {DEFAULT_FOXGLOVE}; "
                   "in Foxglove: Open connection, Foxglove WebSocket, ws://HOST:PORT)")
    p.add_argument("--quiet", action="store_true", help="no status line on stderr during the run")


def check_view_options(args) -> None:
    """Refuse a bad ``--foxglove`` address before anything starts (LiveViewError)."""
    if getattr(args, "foxglove", None):
        parse_address(args.foxglove)


def parse_address(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        host, port = "127.0.0.1", text
    try:
        number = int(port)
    except ValueError:
        raise LiveViewError(f"--foxglove {text}: expected HOST:PORT or PORT") from None
    if not 0 <= number <= 65535:
        raise LiveViewError(f"--foxglove {text}: port {number} is not 0..65535")
    return host, number


class LiveView:
    """A Foxglove WebSocket server fed the flight's records. ``sink``: the writer records go to."""

    def __init__(self, address: str, writer=None, time_base: str = "", name: str = "fcstack"):
        import foxglove

        from fcstack.logs import FlightLogWriter

        host, port = parse_address(address)
        self.own_sink = writer is None
        self.sink = FlightLogWriter(None, time_base=time_base) if writer is None else writer
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, context=self.sink.context)
        except Exception as exc:  # noqa: BLE001 (the SDK raises RuntimeError for a port in use, bad host...)
            if self.own_sink:
                self.sink.close()
            raise LiveViewError(f"--foxglove {address}: cannot start the server: {exc}") from None
        self.address = f"ws://{host}:{self.server.port}"

    def close(self):
        """Stops the server; returns the stats of its own writer (None when it shared the log's)."""
        self.server.stop()
        return self.sink.close() if self.own_sink else None


def open_live_view(args, writer, lockstep: bool, kind: str) -> LiveView | None:
    address = getattr(args, "foxglove", None)
    if not address:
        return None
    from fcstack.logs import TIME_BASE_LOCKSTEP, TIME_BASE_REAL_TIME

    view = LiveView(address, writer, TIME_BASE_LOCKSTEP if lockstep else TIME_BASE_REAL_TIME, name=f"fcstack {kind}")
    print(f"fcstack {kind}: live view on {view.address} (Foxglove: Open connection, Foxglove WebSocket)",
          file=sys.stderr, flush=True)
    return view


def fan_out(*taps):
    """One tap calling each given tap (None entries are skipped); None if there is none."""
    taps = tuple(t for t in taps if t is not None)
    if not taps:
        return None
    if len(taps) == 1:
        return taps[0]

    def tap(kind, now_s, payload):
        for t in taps:
            t(kind, now_s, payload)

    return tap


class StatusLine:
    """A tap printing the run's state on ``stream`` every ``period_s`` of wall time."""

    def __init__(self, label: str, controller=None, stream=None, period_s: float = 0.25,
                 file_period_s: float = 5.0, clock=time.monotonic):
        self.label, self.controller = label, controller
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.period_s = period_s if self.tty else file_period_s
        self.clock = clock
        self._next = clock() + self.period_s
        self._last_wall = clock()
        self._steps = self._sat = self._window_steps = 0
        self._t_s = 0.0
        self._err_m = math.nan
        self._shown = False

    def tap(self, kind: str, now_s: float, payload) -> None:
        if kind == "step":
            nav, ref, t, _cmd = payload
            self._steps += 1
            self._window_steps += 1
            self._t_s = t
            pos = ref.pos_ned_m
            if pos is not None:
                p = nav.pos_ned_m
                self._err_m = math.sqrt((p[0] - pos[0]) ** 2 + (p[1] - pos[1]) ** 2 + (p[2] - pos[2]) ** 2)
            if self.controller is not None and self.controller.motors.saturated:
                self._sat += 1
        elif kind == "truth":
            _stamp, t, _x = payload
            self._steps += 1
            self._window_steps += 1
            self._t_s = t
        else:
            return
        now = self.clock()
        if now >= self._next:
            self._show(now)

    def line(self, now: float) -> str:
        rate = self._window_steps / max(1e-9, now - self._last_wall)
        parts = [f"{self.label}: t {self._t_s:7.2f} s", f"samples {rate:6.0f}/s"]
        if not math.isnan(self._err_m):
            parts.append(f"pos err {self._err_m:6.3f} m")
        if self.controller is not None:
            parts.append(f"saturated {100.0 * self._sat / max(1, self._steps):4.1f} %")
        return "  ".join(parts)

    def _show(self, now: float) -> None:
        text = self.line(now)
        self._last_wall, self._window_steps = now, 0
        self._next = now + self.period_s
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K")
            self._shown = True
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the rewritten line so the summary starts on a line of its own."""
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = False


def open_status_line(args, label: str, controller=None) -> StatusLine | None:
    if getattr(args, "quiet", False):
        return None
    return StatusLine(label, controller)
