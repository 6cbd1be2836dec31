"""A run's status line: simulated time, position error, answered samples per second, saturation.

``StatusLine`` is a tap (a ``FlightTap`` on the companion, a ``BoardTap`` on the board): every
``period_s`` of wall time it hands one line of text to ``show``. How the line is shown (rewritten
in place on a terminal, kept now and then in a file) is the caller's business.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from fcstack.core.controller import Controller
from fcstack.core.types import NavSample, PlantState, Reference, Vec4


class StatusLine:
    def __init__(self, show: Callable[[str], None], controller: Controller | None = None, period_s: float = 0.25,
                 clock: Callable[[], float] = time.monotonic):
        self.show, self.controller, self.period_s, self.clock = show, controller, period_s, clock
        self._last_wall = clock()
        self._next = self._last_wall + period_s
        self._steps = self._window_steps = 0
        self._t_s = 0.0
        self._err_m = math.nan

    def step(self, now_s: float, sample: NavSample, ref: Reference, t_s: float, cmd: Vec4) -> None:
        pos = ref.pos_ned_m
        if pos is not None:
            p = sample.pos_ned_m
            self._err_m = math.sqrt((p[0] - pos[0]) ** 2 + (p[1] - pos[1]) ** 2 + (p[2] - pos[2]) ** 2)
        self._count(t_s)

    def truth(self, now_s: float, time_boot_ms: int, t_s: float, state: PlantState) -> None:
        self._count(t_s)

    def rpm(self, now_s: float, index: int, rpm: float) -> None:
        pass

    def gains(self, now_s, time_boot_ms, gains, changes, reset) -> None:
        pass

    def applied(self, now_s: float, time_boot_ms: int, omega_rad_s: Vec4) -> None:
        pass

    def event(self, now_s: float, kind: str, text: str) -> None:
        pass

    def _count(self, t_s: float) -> None:
        self._steps += 1
        self._window_steps += 1
        self._t_s = t_s
        now = self.clock()
        if now >= self._next:
            text = self.line(now)
            self._last_wall, self._window_steps = now, 0
            self._next += self.period_s  # a steady rhythm; after a stall, a period from now
            if self._next <= now:
                self._next = now + self.period_s
            self.show(text)

    def line(self, now: float) -> str:
        rate = self._window_steps / max(1e-9, now - self._last_wall)
        parts = [f"t {self._t_s:7.2f} s", f"samples {rate:6.0f}/s"]
        if not math.isnan(self._err_m):
            parts.append(f"pos err {self._err_m:6.3f} m")
        if self.controller is not None:
            parts.append(f"saturated {100.0 * self.controller.saturated_steps / max(1, self._steps):4.1f} %")
        return "  ".join(parts)
