"""``fcstack log info``, ``fcstack log export``, ``fcstack replay`` and ``fcstack plot``: what a log holds,
the log for other tools, replaying it, drawing it."""

from __future__ import annotations

from pathlib import Path

from fcstack import plots
from fcstack.config import gains_toml, load_gains
from fcstack.core.errors import InputError
from fcstack.logs import LogError, log_info, read_log
from fcstack.logs.export import export_csv, export_tlog
from fcstack.logs.validate import attachment_text
from fcstack.logtrace import trace_from_log
from fcstack.replay import gain_changes, replay


def info(path: str) -> dict:
    return log_info(path)


def export(path: str, tlog: str | None = None, csv: str | None = None) -> dict:
    """The raw MAVLink as a tlog and/or the main channels as CSV: ``{"tlog": counts, "csv": [files]}``."""
    if not tlog and not csv:
        raise InputError("log export: give --tlog OUT, --csv DIR or both")
    out: dict = {}
    if tlog:
        out["tlog"] = export_tlog(path, tlog)
    if csv:
        out["csv"] = [str(p) for p in export_csv(path, csv)]
    return out


def final_gains(path: str, out: str) -> dict:
    """``fcstack log gains``: the gains in force at the end of the flight, as a gains TOML file at ``out``."""
    if Path(out).exists():
        raise InputError(f"-o {out}: file exists; it is never overwritten")
    log = read_log(path, topics=("/gains",))
    if "gains.toml" not in log.attachments:
        raise LogError(f"{path}: the attachment gains.toml is missing")
    changes = gain_changes(log)
    changed = sum(1 for _, d in changes if d.get("changes"))
    if changes:
        gains = load_gains(text=changes[-1][1]["gains_toml"], label=f"{path}:/gains")
    else:
        gains = load_gains(text=attachment_text(path, "gains.toml", log.attachments["gains.toml"]),
                           label=f"{path}:gains.toml")
    try:
        with open(out, "x", encoding="utf-8") as f:
            f.write(f"# The gains in force at the end of the flight {Path(path).name}\n" + gains_toml(gains))
    except OSError as exc:
        raise InputError(f"-o {out}: cannot write: {exc.strerror or exc}") from None
    return {"out": str(out), "name": gains.name, "changes": changed}


def replay_log(path: str, gains: str | None = None, structure: str | None = None, out: str | None = None) -> dict:
    if out and Path(out).exists():
        raise InputError(f"--out {out}: file exists; a flight log is never overwritten")
    return replay(path, gains, structure, out)


def plot_log(path, outdir) -> list[Path]:
    """The flight figure set and a one-page summary from a log; the files written."""
    trace, measured, run = trace_from_log(path)
    if not trace.t:
        raise LogError(f"{path}: the log holds no navigation samples to plot")
    files = plots.plot_flight(trace, outdir, measured_rpm=measured)
    metrics = {"samples": len(trace.t), "duration_s": round(trace.t[-1] - trace.t[0], 3), **run}
    files.append(plots.summary_png(trace, outdir, Path(path).name, metrics, measured_rpm=measured))
    return files
