"""The ``fcstack`` command line: parses arguments, prints for people and maps errors to exit codes.

Exit status: 0 success, 1 a flight or run that failed (diverged, watchdog, link lost), 2 bad input
(a bad file, option, device or log), 130 interrupted. Nothing else in the package imports this one.
"""

from __future__ import annotations

import os
import signal
import sys

from fcstack.cli.commands import HANDLERS
from fcstack.cli.parser import build_parser
from fcstack.core import interrupts
from fcstack.core.errors import InputError

GIL_SWITCH_INTERVAL_S = 0.0002


def main(argv: list[str] | None = None) -> int:
    # SIGTERM behaves like Ctrl-C from the first moment, so every stop disarms and closes its log; both
    # wait for the end of a step or a log write in progress (``fcstack.core.interrupts``).
    signal.signal(signal.SIGTERM, interrupts.handler)
    signal.signal(signal.SIGINT, interrupts.handler)
    # The log writer is a thread: with CPython's default 5 ms switch interval it could hold the GIL for
    # a whole period while the control loop waits for it. A short interval bounds that wait.
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    args = build_parser().parse_args(argv)
    try:
        return HANDLERS[args.command](args)
    except InputError as e:
        print(f"fcstack: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fcstack: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (`fcstack log info FILE | head`): stop quietly, and let nothing flush into it.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
