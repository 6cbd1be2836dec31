"""Stop signals (Ctrl-C, SIGTERM) that never land halfway through a step, a log write or a datagram.

Python raises ``KeyboardInterrupt`` between any two bytecodes. Raised inside the log writer's encoding it
left a message written twice (a replay that no longer matched) or its lock held (a ``close`` that waited
for ever); raised inside a step it left the controller half-updated. The code that must finish once begun
brackets itself with ``hold()`` / ``release()`` (nestable, cheap enough for every period); a stop signal
arriving in between is noted and raised by the outermost ``release()``. Waiting is never held, so a stop
still comes at once while the loop waits for input.

The command line installs ``handler`` for SIGINT and SIGTERM. Without it (a library caller keeping
Python's default handler) ``hold`` and ``release`` change nothing.
"""

from __future__ import annotations


class _State:
    __slots__ = ("depth", "pending")

    def __init__(self) -> None:
        self.depth = 0
        self.pending = False


_STATE = _State()


def handler(signum, frame) -> None:
    """The signal handler: interrupt now, or at the end of the section being held."""
    if _STATE.depth:
        _STATE.pending = True
        return
    raise KeyboardInterrupt


def hold() -> None:
    """Begin a section that a stop signal must not cut; pair with ``release()`` in a ``finally``."""
    _STATE.depth += 1


def release() -> None:
    """End a held section; the outermost one raises the stop that arrived meanwhile."""
    st = _STATE
    st.depth -= 1
    if st.pending and not st.depth:
        st.pending = False
        raise KeyboardInterrupt


def holding() -> bool:
    """True inside a held section (tests and assertions)."""
    return _STATE.depth > 0
