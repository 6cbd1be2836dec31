"""``fcstack campaign SPEC ...`` and ``fcstack campaign rerun OUT INDEX --log FILE``: arguments to calls."""

from __future__ import annotations

import sys
from pathlib import Path

from fcstack.cli import UsageError, print_json

HELP = """\
fly a Monte Carlo campaign of dispersed flights, or one draw of it again

  fcstack campaign SPEC [--scheduler ADDR] [--workers N] [--out DIR] [--resume] [--json]
  fcstack campaign rerun OUT INDEX --log FILE [--json]

SPEC is a campaign file or a built-in campaign (robustness, case-b-spread). Draws are flown in batches,
vectorized, on Dask: by default a local cluster with one worker process per core; --scheduler connects to
a running one (`dask scheduler` and `dask worker tcp://HOST:8786 --nthreads 1` on each machine, with
fcstack installed). Each finished batch is written to OUT/results/ at once, so a stopped campaign
keeps what it finished and --resume completes it. At the end: OUT/results.parquet (one row per draw),
OUT/summary.txt and summary.json, OUT/plots/. `rerun` flies draw INDEX of the campaign in OUT through
the scalar simulation and writes an MCAP flight log that `fcstack replay` reproduces exactly."""


def _missing_dependency(e: ImportError) -> UsageError:
    return UsageError(f"fcstack campaign needs dask[distributed] and pyarrow ({e.name} is missing): "
                      "pip install 'fcstack[campaign]'")


def cmd_campaign(args) -> int:
    from fcstack.campaign.spec import CampaignError

    try:
        if args.spec == "rerun":
            return _rerun(args)
        if args.rest:
            raise UsageError(f"unexpected arguments: {' '.join(args.rest)}")
        if args.log:
            raise UsageError("--log goes with `fcstack campaign rerun OUT INDEX --log FILE`")
        if args.workers is not None and args.workers < 1:
            raise UsageError("--workers must be at least 1")
        from fcstack.campaign.runner import campaign
        from fcstack.campaign.summary import format_summary

        s = campaign(args.spec, args.out, args.scheduler, args.workers, args.resume, progress=True)
    except CampaignError as e:
        raise UsageError(str(e)) from None
    except ImportError as e:
        if e.name in ("dask", "distributed", "pyarrow"):
            raise _missing_dependency(e) from None
        raise
    if args.json:
        print_json(s)
    else:
        print(format_summary(s))
        print(f"  table {s['results']}, summary {Path(s['out']) / 'summary.txt'}, plots {Path(s['out']) / 'plots'}")
    return 0


def _rerun(args) -> int:
    from fcstack.campaign.rerun import format_rerun, rerun
    from fcstack.logs import LogError

    if len(args.rest) != 2:
        raise UsageError("usage: fcstack campaign rerun OUT INDEX --log FILE")
    out, index = args.rest
    try:
        index = int(index)
    except ValueError:
        raise UsageError(f"INDEX must be a whole number, not {index!r}") from None
    if not args.log:
        raise UsageError("rerun needs --log FILE (the flight log to write)")
    if Path(args.log).exists():
        raise UsageError(f"--log {args.log}: file exists; a flight log is never overwritten")
    try:
        d = rerun(out, index, args.log)
    except LogError as e:
        raise UsageError(str(e)) from None
    if args.json:
        print_json(d)
    else:
        print(format_rerun(d))
    if not d.get("matches_table", True):
        print("fcstack: the scalar flight differs from the results table", file=sys.stderr)
        return 1
    return 0
