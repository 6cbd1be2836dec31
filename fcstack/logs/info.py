"""``fcstack log info FILE``: a summary of one flight log, as a dict and as text."""

from __future__ import annotations

import time
from pathlib import Path

from fcstack.logs.metadata import platform_line
from fcstack.logs.reader import FlightLog, read_log
from fcstack.logs.schema import (
    CHANNELS,
    META_FCSTACK,
    META_GAINS,
    META_RAW_OMITTED,
    META_SCENARIO,
    META_VEHICLE,
    RAW_CAPTURE_KEY,
    STEP_TOPIC,
)
from fcstack.logs.stream import raw_capture

_YEAR_2000_NS = 946_684_800 * 1_000_000_000
_OWN_KEYS = ("format", "format_version", "version", "time_base", "command_line", "created_utc", "python", "platform",
             RAW_CAPTURE_KEY)
_SHOWN_METADATA = (META_FCSTACK, META_VEHICLE, META_GAINS, META_SCENARIO, META_RAW_OMITTED)


def log_info(path: str | Path) -> dict:
    """The summary of a log; raises LogError for a file that is not a readable fcstack log."""
    return summarize(read_log(path, topics=("/events",)))


def flown_on(own: dict) -> str:
    """Where a log was flown, from its ``fcstack`` record (``platform_line``)."""
    return platform_line(own.get("platform"), own.get("python"))


def summarize(log: FlightLog) -> dict:
    start_ns = log.start_ns or 0
    end_ns = log.end_ns or 0
    counts = log.counts
    known = [c.topic for c in CHANNELS]
    topics = known + sorted(t for t in set(log.channels) | set(counts) if t not in known)
    channels = {
        t: {"count": counts.get(t, 0), "encoding": log.channels.get(t, ""), "rate_hz": _rate(log, t)}
        for t in topics
        if (t in log.channels and t != STEP_TOPIC) or counts.get(t)  # a step's parts are counted by their topics
    }
    own = log.info
    return {
        "path": str(log.path),
        "complete": log.complete,
        "truncation": log.truncation,
        "version": own.get("version", ""),
        "format_version": own.get("format_version", ""),
        "created_utc": own.get("created_utc", ""),
        "time_base": own.get("time_base", ""),
        "command_line": own.get("command_line", ""),
        "flown_on": flown_on(own),
        "extra": {k: v for k, v in own.items() if k not in _OWN_KEYS},
        "raw_mavlink": raw_capture(log),
        "start_time_s": start_ns / 1e9,
        "start_utc": _utc(start_ns),
        "duration_s": (end_ns - start_ns) / 1e9,
        "channels": channels,
        "vehicle": dict(log.metadata.get(META_VEHICLE, {})),
        "gains": dict(log.metadata.get(META_GAINS, {})),
        "scenario": dict(log.metadata.get(META_SCENARIO, {})),
        "other_metadata": sorted(n for n in log.metadata if n not in _SHOWN_METADATA),
        "attachments": {name: len(data) for name, data in log.attachments.items()},
        "events": [_event(r.log_time_ns, r.data, start_ns) for r in log.events],
    }


def _utc(log_ns: int) -> str:
    """ISO 8601 UTC of a log time, or "" for a format 1 lockstep log whose log time starts at 0."""
    if log_ns < _YEAR_2000_NS:
        return ""
    seconds, ns = divmod(log_ns, 1_000_000_000)
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(seconds)) + f".{ns // 1_000_000:03d}Z"


def _rate(log: FlightLog, topic: str) -> float | None:
    """Mean rate over the topic's own span (a topic may start late or stop early)."""
    count = log.counts.get(topic, 0)
    first, last = log.spans.get(topic, (0, 0))
    if topic == "/events" or count < 2 or last <= first:
        return None
    return (count - 1) / ((last - first) / 1e9)


def _event(log_time_ns: int, data, start_ns: int) -> dict:
    body = data if isinstance(data, dict) else {}
    return {
        "t_s": (log_time_ns - start_ns) / 1e9,
        "log_time_ns": log_time_ns,
        "kind": str(body.get("kind", "?")),
        "text": str(body.get("text", "")),
        "fields": body.get("fields", {}) if isinstance(body.get("fields"), dict) else {},
    }


def format_info(d: dict) -> str:
    """Readable text for a terminal."""
    lines = [f"log        {d['path']}"]
    state = "complete" if d["complete"] else f"INCOMPLETE: {d['truncation']}"
    lines.append(f"state      {state}")
    lines.append(
        f"fcstack    {d['version'] or '?'} (log format {d['format_version'] or '?'}), "
        f"created {d['created_utc'] or '?'}"
    )
    lines.append(f"command    {d['command_line'] or '?'}")
    if d["flown_on"]:  # recorded by newer writers: where to start when a replay differs on another machine
        lines.append(f"flown on   {d['flown_on']}")
    lines.append(f"time base  {d['time_base'] or '?'}")
    raw = d["raw_mavlink"]
    lines.append(f"raw        {raw['note'] or 'every MAVLink frame of the board link (' + raw['raw_capture'] + ')'}")
    for key, value in d["extra"].items():
        lines.append(f"{key:<10} {value}")
    if d.get("start_utc"):
        lines.append(f"duration   {d['duration_s']:.3f} s from {d['start_utc']}")
    else:
        lines.append(
            f"duration   {d['duration_s']:.3f} s (log time {d['start_time_s']:.3f} s .. "
            f"{d['start_time_s'] + d['duration_s']:.3f} s)"
        )
    lines.append("channels")
    for topic, c in d["channels"].items():
        rate = "" if c["rate_hz"] is None else f"{c['rate_hz']:8.1f} Hz"
        lines.append(f"  {topic:<24} {c['count']:>9}  {rate}".rstrip())
    for title in ("vehicle", "gains", "scenario"):
        record = d[title]
        if not record:
            lines.append(f"{title:<10} (none)")
            continue
        lines.append(f"{title:<10} {record.get('name', '(unnamed)')}")
        for key, value in record.items():
            if key != "name":
                lines.append(f"  {key} = {value}")
    if d["other_metadata"]:
        lines.append(f"metadata   {', '.join(d['other_metadata'])}")
    if d["attachments"]:
        lines.append("attachments " + ", ".join(f"{n} ({s} B)" for n, s in d["attachments"].items()))
    lines.append(f"events     {len(d['events'])}")
    for e in d["events"]:
        fields = " ".join(f"{k}={v}" for k, v in e["fields"].items())
        lines.append(f"  {e['t_s']:9.3f} s  {e['kind']:<8} {e['text']}" + (f"  [{fields}]" if fields else ""))
    return "\n".join(lines)
