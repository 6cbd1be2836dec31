"""Real ``fcstack`` processes for the fault tests: start, watch stderr, signal, collect the JSON summary.

Every wait is bounded; ``Procs`` (a context manager) resumes, kills and reaps whatever is left, so a
failing test never leaves a process behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from rt_procs import REALTIME_ARGS

ROOT = Path(__file__).resolve().parents[2]
# A child's start (imports, sockets) takes well under a second on an idle machine and many on a busy one:
# waits for it are generous, since they bound a failure, not the behaviour under test.
STARTUP_S = 60.0
# PYTHONFAULTHANDLER: a child that hangs is sent SIGABRT, so its stderr shows where it was.
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONFAULTHANDLER": "1"}


class Proc:
    """One ``python -m fcstack ...`` child; stderr is read by a thread into ``lines`` as it comes."""

    def __init__(self, *args: str):
        self.args = args
        self.popen = subprocess.Popen([sys.executable, "-m", "fcstack", *args], stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True, env=ENV, cwd=ROOT)
        self.lines: list[tuple[float, str]] = []  # (monotonic time read, line)
        self._cond = threading.Condition()
        self._out: list[str] = []
        self._readers = [threading.Thread(target=self._read_stderr, daemon=True),
                         threading.Thread(target=lambda: self._out.append(self.popen.stdout.read()), daemon=True)]
        for r in self._readers:
            r.start()
        self.stopped = False
        self.rc: int | None = None
        self.stdout = ""

    def _read_stderr(self) -> None:
        for line in self.popen.stderr:
            with self._cond:
                self.lines.append((time.monotonic(), line.rstrip("\n")))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def stderr(self) -> str:
        return "\n".join(text for _, text in self.lines)

    def wait_line(self, pattern: str, timeout_s: float) -> tuple[float, str]:
        """First stderr line matching ``pattern`` (regex) and when it was read; fails after ``timeout_s``."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for t, text in self.lines:
                    if rx.search(text):
                        return t, text
                left = deadline - time.monotonic()
                if left <= 0 or (self.popen.poll() is not None and not self._readers[0].is_alive()):
                    raise AssertionError(f"no stderr line /{pattern}/ from fcstack {self.args[0]} within "
                                         f"{timeout_s:g} s; stderr so far:\n{self.stderr}")
                self._cond.wait(min(left, 0.05))

    def signal(self, sig: int) -> float:
        """Send ``sig``; return when (monotonic) it was sent."""
        t = time.monotonic()
        os.kill(self.pid, sig)
        if sig == signal.SIGSTOP:
            self.stopped = True
        elif sig == signal.SIGCONT:
            self.stopped = False
        return t

    def finish(self, timeout_s: float) -> tuple[int, dict]:
        """Wait for the exit (bounded: ``timeout_s`` plus the start-up allowance of a busy machine), return
        (exit status, parsed ``--json`` summary or {})."""
        try:
            self.rc = self.popen.wait(timeout=timeout_s + STARTUP_S)
        except subprocess.TimeoutExpired:
            if self.stopped:
                self.signal(signal.SIGCONT)
            os.kill(self.pid, signal.SIGABRT)
            try:
                self.popen.wait(timeout=2)
            except subprocess.TimeoutExpired:
                self.cleanup()
            self._readers[0].join(2)
            raise AssertionError(f"fcstack {self.args[0]} did not exit within {timeout_s:g} s; stderr:\n"
                                 f"{self.stderr}") from None
        for r in self._readers:
            r.join(5)
        self.stdout = "".join(self._out)
        text = self.stdout.strip()
        return self.rc, (json.loads(text) if text else {})

    def cleanup(self) -> None:
        if self.popen.poll() is None:
            if self.stopped:
                os.kill(self.pid, signal.SIGCONT)
            self.popen.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.popen.wait(timeout=5)


class Procs:
    """``with Procs() as ps: p = ps.start("sitl", ...)``: everything started is reaped on the way out."""

    def __init__(self):
        self.all: list[Proc] = []

    def __enter__(self) -> Procs:
        return self

    def __exit__(self, *exc) -> None:
        for p in self.all:
            p.cleanup()

    def start(self, *args: str) -> Proc:
        p = Proc(*args)
        self.all.append(p)
        return p

    def sitl(self, tmp_path: Path, *args: str, port: int = 0) -> tuple[Proc, int]:
        """``fcstack sitl`` on 127.0.0.1 (port 0: a free one); returns it once it listens, with its port."""
        ready = tmp_path / f"ready-{len(self.all)}"
        ready.unlink(missing_ok=True)
        p = self.start("sitl", "--listen", f"udpin:127.0.0.1:{port}", "--ready-file", str(ready),
                       "--no-log", "--json", *REALTIME_ARGS, *args)
        deadline = time.monotonic() + STARTUP_S
        while not (ready.exists() and ready.read_text().strip()):
            if p.popen.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"fcstack sitl did not start; stderr:\n{p.stderr}")
            time.sleep(0.01)
        return p, int(ready.read_text().strip().rsplit(":", 1)[1])

    def fly(self, port: int, *args: str) -> Proc:
        return self.start("fly", "--connect", f"udpout:127.0.0.1:{port}", "--no-log", "--json", *REALTIME_ARGS,
                          *args)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def udp_ports_of(pid: int) -> list[int]:
    """Local ports of the IPv4 UDP sockets a process holds (Linux /proc)."""
    inodes = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    for fd in fd_dir.iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = []
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        cols = line.split()
        if cols[9] in inodes:
            ports.append(int(cols[1].rsplit(":", 1)[1], 16))
    return ports


def events(summary: dict, kind: str | None = None, text: str = "") -> list[dict]:
    return [e for e in summary.get("events", []) if (kind is None or e["kind"] == kind) and text in e["text"]]


def seconds_in(text: str, pattern: str) -> float:
    """The number of seconds a summary message reports, e.g. 'watchdog after 0.201 s'."""
    m = re.search(pattern, text)
    assert m, f"/{pattern}/ not in {text!r}"
    return float(m.group(1))


class UdpProxy:
    """A man in the middle on loopback: ``fcstack fly`` connects to ``port``; datagrams are relayed to and
    from the SITL through one socket, so the SITL takes the proxy for the companion.

    ``to_board(data, proxy)`` / ``to_companion(data, proxy)`` return the datagrams to relay instead
    (default: ``[data]``); ``send_board`` / ``send_companion`` inject from the relaying sockets.
    """

    def __init__(self, board_port: int, to_board=None, to_companion=None):
        self.board_addr = ("127.0.0.1", board_port)
        self.to_board, self.to_companion = to_board, to_companion
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.port = self.front.getsockname()[1]
        self.companion_addr = None
        self.up: list[bytes] = []  # everything the companion sent, as received
        self.down: list[bytes] = []  # everything the board sent, as received
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def send_board(self, data: bytes) -> None:
        self.back.sendto(data, self.board_addr)

    def send_companion(self, data: bytes) -> None:
        if self.companion_addr is not None:
            self.front.sendto(data, self.companion_addr)

    def _run(self) -> None:
        import select

        poller = select.poll()
        poller.register(self.front, select.POLLIN)
        poller.register(self.back, select.POLLIN)
        while not self._stop.is_set():
            for fd, _ in poller.poll(50):
                try:
                    if fd == self.front.fileno():
                        data, self.companion_addr = self.front.recvfrom(65536)
                        self.up.append(data)
                        for d in (self.to_board(data, self) if self.to_board else (data,)):
                            self.send_board(d)
                    else:
                        data, _ = self.back.recvfrom(65536)
                        self.down.append(data)
                        for d in (self.to_companion(data, self) if self.to_companion else (data,)):
                            self.send_companion(d)
                except OSError:  # an end that went away answers with ICMP: nothing to relay
                    continue

    def __enter__(self) -> UdpProxy:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(5)
        self.front.close()
        self.back.close()
