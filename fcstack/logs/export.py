"""``fcstack log export``: a flight log as a MAVLink telemetry log (.tlog) and as CSV tables.

A tlog is what MAVProxy, QGroundControl and Mission Planner write and what ``mavlogdump.py``,
MAVExplorer and the ground stations' log players read: each MAVLink frame preceded by its receive
time, 8 bytes big-endian, microseconds since the Unix epoch. Both directions go in one file in time
order (the source system id tells them apart). The raw channels hold datagrams or serial chunks,
so pymavlink's parser (robust mode: garbage between frames is skipped) cuts them into frames; a
frame gets the time of the chunk that completed it.

A log of format 4 written without ``--log-raw`` holds no raw frames of the 250 Hz stream
(``fcstack.logs.stream``): its tlog has every other frame (heartbeats, commands, acknowledgements,
STATUSTEXT), and the result says so (``raw_capture``, ``omitted_frames``, ``note``).
"""

from __future__ import annotations

import calendar
import csv
import heapq
import struct
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from fcstack.logs.errors import LogError
from fcstack.logs.reader import FlightLog, read_log
from fcstack.logs.stream import raw_capture

_STAMP = struct.Struct(">Q")
CSV_TOPICS = ("/nav", "/reference", "/control", "/motor_cmd", "/motor_rpm", "/truth", "/link", "/events")
_YEAR_2000_NS = 946_684_800 * 1_000_000_000


def _frames(log: FlightLog, direction: str) -> list[tuple[int, bytes]]:
    """(log time ns, frame bytes) of every MAVLink frame one raw channel carried."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    out = []
    for chunk in log.raw[direction]:
        for msg in parser.parse_buffer(chunk.data) or ():
            if isinstance(msg, mavlink.MAVLink_bad_data):
                continue
            out.append((chunk.log_time_ns, bytes(msg.get_msgbuf())))
    return out


def export_tlog(path, out) -> dict:
    """Write ``out`` (refusing to overwrite); returns the frame counts per direction and the file."""
    log = read_log(path, topics=("/mavlink/rx", "/mavlink/tx"))
    out = Path(out)
    rx, tx = _frames(log, "rx"), _frames(log, "tx")
    if not rx and not tx:
        note = raw_capture(log)["note"]
        raise LogError(f"{path}: the log holds no raw MAVLink (/mavlink/rx, /mavlink/tx) to export"
                       + (f"; {note}" if note else ""))
    # Format 1 lockstep logs count log time from 0; the tlog wants wall-clock time: start at the log's creation.
    offset_ns = 0
    first = min(f[0] for f in rx[:1] + tx[:1])
    if first < _YEAR_2000_NS:
        offset_ns = _created_ns(log)
    try:
        with open(out, "xb") as f:
            for t_ns, frame in heapq.merge(rx, tx, key=lambda item: item[0]):
                f.write(_STAMP.pack((t_ns + offset_ns) // 1000))
                f.write(frame)
    except FileExistsError:
        raise LogError(f"{out}: file exists; not overwritten") from None
    except OSError as exc:
        raise LogError(f"cannot write {out}: {exc.strerror or exc}") from None
    return {"tlog": str(out), "frames_rx": len(rx), "frames_tx": len(tx), "complete_log": log.complete,
            **raw_capture(log)}



def _created_ns(log: FlightLog) -> int:
    text = log.info.get("created_utc", "")
    try:
        return calendar.timegm(time.strptime(text, "%Y-%m-%dT%H:%M:%SZ")) * 1_000_000_000
    except ValueError:
        return 0


def _flat(prefix: str, value, row: dict) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flat(f"{prefix}.{k}" if prefix else str(k), v, row)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _flat(f"{prefix}[{i}]", v, row)
    else:
        row[prefix] = value


def export_csv(path, folder) -> list[Path]:
    """One CSV per main channel that has messages: ``log_time_ns`` then the fields, arrays as ``name[i]``."""
    log = read_log(path, topics=CSV_TOPICS)
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogError(f"cannot create {folder}: {exc.strerror or exc}") from None
    written = []
    for topic in CSV_TOPICS:
        records = log.topic(topic)
        if not records:
            continue
        rows = []
        columns: dict[str, None] = {"log_time_ns": None}
        for r in records:
            row = {"log_time_ns": r.log_time_ns}
            _flat("", r.data if isinstance(r.data, dict) else {"value": r.data}, row)
            columns.update(dict.fromkeys(row))
            rows.append(row)
        target = folder / f"{topic.strip('/').replace('/', '_')}.csv"
        try:
            with open(target, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(columns), restval="")
                w.writeheader()
                w.writerows(rows)
        except OSError as exc:
            raise LogError(f"cannot write {target}: {exc.strerror or exc}") from None
        written.append(target)
    if not written:
        raise LogError(f"{path}: no messages on {', '.join(CSV_TOPICS)} to export")
    return written
