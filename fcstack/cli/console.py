"""Progress lines and a run's status line on stderr.

On a terminal the status line is rewritten in place (a few times a second, as the run hands it over)
and a progress line first ends it; in a file or a pipe one status line is kept every
``FILE_STATUS_EVERY_S``, so a captured log stays short.
"""

from __future__ import annotations

import sys
import time

FILE_STATUS_EVERY_S = 5.0


class Console:
    def __init__(self, command: str, stream=None, clock=time.monotonic, file_every_s: float = FILE_STATUS_EVERY_S):
        self.prefix = f"fcstack {command}: "
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.clock, self.file_every_s = clock, file_every_s
        self._next_file_line = clock() + file_every_s
        self._shown = False  # a status line is on the terminal, not yet ended

    def progress(self, text: str) -> None:
        self.close()
        self.stream.write(f"{self.prefix}{text}\n")
        self.stream.flush()

    def status(self, text: str) -> None:
        if self.tty:
            self.stream.write(f"\r{self.prefix}{text}\x1b[K")
            self._shown = True
        else:
            now = self.clock()
            if now < self._next_file_line:
                return
            self._next_file_line = now + self.file_every_s
            self.stream.write(f"{self.prefix}{text}\n")
        self.stream.flush()

    def close(self) -> None:
        """End the rewritten line, so what follows starts on a line of its own."""
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = False
