"""``fcstack campaign SPEC ...`` and ``fcstack campaign rerun OUT INDEX --log FILE``: arguments to calls,
the progress bar and the printout."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from fcstack.campaign.rerun import format_rerun, rerun
from fcstack.campaign.runner import campaign
from fcstack.campaign.summary import format_summary
from fcstack.cli.output import print_json
from fcstack.core.errors import InputError


class ProgressBar:
    """A one-line progress bar on stderr (a line per update when stderr is not a terminal)."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.t0 = self.start_done = None

    def __call__(self, done: int, total: int) -> None:
        now = time.monotonic()
        if self.t0 is None:
            self.t0, self.start_done = now, done
        frac = done / total if total else 1.0
        el = now - self.t0
        rate = (done - self.start_done) / el if el > 0 else 0.0
        eta = f", about {(total - done) / rate:.0f} s left" if rate > 0 and done < total else ""
        line = f"[{'#' * int(30 * frac):<30}] {done}/{total} draws, {el:.0f} s{eta}"
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.t0 is not None:
            self.stream.write("\n")
            self.stream.flush()


def cmd_campaign(args) -> int:
    if args.spec == "rerun":
        return _rerun(args)
    if args.rest:
        raise InputError(f"unexpected arguments: {' '.join(args.rest)}")
    if args.log:
        raise InputError("--log goes with `fcstack campaign rerun OUT INDEX --log FILE`")
    bar = ProgressBar()
    try:
        s = campaign(args.spec, args.out, args.scheduler, args.workers, args.resume, progress=bar)
    finally:
        bar.close()
    if "plots_skipped" in s:
        print(f"fcstack campaign: no plots: {s['plots_skipped']}", file=sys.stderr)
    if args.json:
        print_json(s)
    else:
        print(format_summary(s))
        print(f"  table {s['results']}, summary {Path(s['out']) / 'summary.txt'}, plots {Path(s['out']) / 'plots'}")
    return 0


def _rerun(args) -> int:
    if len(args.rest) != 2:
        raise InputError("usage: fcstack campaign rerun OUT INDEX --log FILE")
    out, index = args.rest
    try:
        index = int(index)
    except ValueError:
        raise InputError(f"INDEX must be a whole number, not {index!r}") from None
    if not args.log:
        raise InputError("rerun needs --log FILE (the flight log to write)")
    d = rerun(out, index, args.log)
    if args.json:
        print_json(d)
    else:
        print(format_rerun(d))
    if not d.get("matches_table", True):
        print("fcstack: the scalar flight differs from the results table", file=sys.stderr)
        return 1
    return 0
