"""What a flight writes to its MCAP log: the adapter between the loop's taps and the log writer."""

from __future__ import annotations

import shlex
import sys
import time
import tomllib

from fcstack import __version__
from fcstack.config import gains_toml
from fcstack.core.types import NavSample, PlantState, Reference
from fcstack.logs import (
    TIME_BASE_LOCKSTEP,
    TIME_BASE_REAL_TIME,
    FlightLogWriter,
    default_log_path,
    params_metadata,
)
from fcstack.logs.schema import CONTROL_PERIOD_MS
from fcstack.logs.steprow import StepRow


def open_log(path, kind: str, config: dict, attachments: dict, lockstep: bool, extra: dict | None = None,
             raw_stream: bool = False) -> FlightLogWriter:
    """``config``: flat strings describing the run (controller settings, trajectory, rates); ``extra``: more
    metadata records (name -> flat string map); ``raw_stream``: keep the 250 Hz stream's raw MAVLink frames
    too (by default only their decoded values are logged, ``fcstack.logs.stream``)."""
    target = path or default_log_path(kind)
    meta = {"fcstack": {"kind": kind, "version": __version__}, "run": {k: str(v) for k, v in config.items()}}
    # The parameter files also as metadata records, so any MCAP tool shows them without unpacking.
    for name in ("vehicle", "gains", "scenario"):
        text = attachments.get(f"{name}.toml")
        if text:
            table = tomllib.loads(text if isinstance(text, str) else text.decode())
            meta[name] = params_metadata(str(table.get("name", name)), table)
    meta.update(extra or {})
    return FlightLogWriter(target, meta, attachments, time_base=TIME_BASE_LOCKSTEP if lockstep else TIME_BASE_REAL_TIME,
                           command_line=shlex.join(sys.argv), raw_stream=raw_stream)


class Recorder:
    """A ``FlightTap`` and a ``BoardTap`` that writes log records.

    Log time is UTC in both modes, read once when the recorder starts: in lockstep that instant plus
    the samples' time since the first sample (the log plays back at the simulated pace), in real time
    plus the monotonic clock's advance (immune to clock steps during the flight). A live view
    (``fcstack.runtime.live.LiveView``) shares the writer, so it gets the same records.

    The controller's internals go with a step every ``CONTROL_PERIOD_MS`` of sample time (50 Hz) and
    with every step whose motors saturate; the other steps carry the replay's inputs and the command.
    """

    def __init__(self, writer: FlightLogWriter, lockstep: bool, controller=None, codec=None):
        self.w, self.lockstep, self.controller = writer, lockstep, controller
        self.codec = codec  # the link's decoder: what it refused stays in the raw log, what it delivered is counted
        self.start_ns = time.time_ns()
        self._mono0 = time.monotonic()
        self._stamp0: int | None = None
        self.last_ns = self.start_ns
        self._control_due: int | None = None  # the stamp from which the next step carries the internals

    def _t(self, now_s: float, stamp_ms: int | None = None) -> int:
        if self.lockstep:
            if stamp_ms is not None:
                if self._stamp0 is None:
                    self._stamp0 = stamp_ms
                self.last_ns = max(self.last_ns, self.start_ns + (stamp_ms - self._stamp0) * 1_000_000)
        else:
            self.last_ns = self.start_ns + int((now_s - self._mono0) * 1e9)
        return self.last_ns

    def step(self, now_s: float, s: NavSample, ref: Reference, t: float, cmd) -> None:
        """One ``/step`` record: the sample, the reference, the controller's internals and the command
        (one message instead of four: a quarter of the MCAP records and index entries)."""
        stamp = s.time_boot_ms
        ns = self._t(now_s, stamp)
        saturated = False
        tel = None
        ctrl = self.controller
        if ctrl is not None:
            saturated = ctrl.saturated
            due = self._control_due
            if saturated or due is None or stamp >= due or stamp < due - CONTROL_PERIOD_MS:  # (a stamp reset)
                self._control_due = stamp + CONTROL_PERIOD_MS
                tel = ctrl.telemetry()
                del tel["saturated"], tel["motor_cmd_rad_s"], tel["t_s"]  # on /motor_cmd and /reference already
                tel["time_boot_ms"] = stamp
        self.w.write("/step", ns, StepRow(stamp, s, ref, t, tel, cmd, saturated))

    def gains(self, now_s: float, time_boot_ms: int, gains, changes: dict, reset: bool) -> None:
        """The gains in force from the step stamped ``time_boot_ms`` on, whole (``fcstack replay`` applies
        them at that step; ``fcstack log gains`` writes the last ones out)."""
        self.w.write("/gains", self._t(now_s), {"time_boot_ms": time_boot_ms, "changes": dict(changes),
                                                "reset": reset, "gains_toml": gains_toml(gains)})

    def rpm(self, now_s: float, index: int, rpm: float) -> None:
        self.w.write("/motor_rpm", self._t(now_s), (index, rpm, rpm * 3.141592653589793 / 30.0))

    def truth(self, now_s: float, time_boot_ms: int, t_s: float, x: PlantState) -> None:
        """Board side: the true state at the start of each period."""
        self.w.write("/truth", self._t(now_s, time_boot_ms), {
            "time_boot_ms": time_boot_ms, "t_s": t_s, "pos_ned_m": x.pos_ned_m, "vel_ned_m_s": x.vel_ned_m_s,
            "q_body_to_ned": x.q_body_to_ned, "omega_body_rad_s": x.omega_body_rad_s,
            "rotor_rad_s": x.rotor_rad_s})

    def applied(self, now_s: float, time_boot_ms: int, omega_rad_s) -> None:
        """Board side: the companion's log has every command already (/motor_cmd)."""

    def event(self, now_s: float, kind: str, text: str) -> None:
        self.w.event(self._t(now_s), kind, text)

    def raw(self, direction: str, now_s: float, data: bytes) -> None:
        codec = self.codec
        delivered = None if codec is None or direction != "rx" else codec.intact is data
        self.w.write_raw(direction, self.last_ns if self.lockstep else self._t(now_s), data, delivered)

    def link(self, now_s: float, counters: dict) -> None:
        self.w.write("/link", self._t(now_s), counters)
