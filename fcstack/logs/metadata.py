"""Metadata records of a flight log: flat string maps, since MCAP metadata values are strings."""

from __future__ import annotations

import json
import platform
import shlex
import sys
import time
from collections.abc import Mapping

from fcstack import __version__
from fcstack.logs.errors import LogError
from fcstack.logs.schema import FORMAT_NAME, FORMAT_VERSION, META_FCSTACK

_RESERVED = ("format", "format_version")


def params_metadata(name: str, table: Mapping) -> dict[str, str]:
    """A parameter table (e.g. a parsed vehicle or gains TOML) as one flat record.

    Nested tables become dotted keys (``rotor.kt_n_s2``); strings stay as they are, every other
    value is written as JSON (``[0.05, 0.05, 0.05]``, ``true``) so it reads back unambiguously.
    """
    out = {"name": str(name)}

    def walk(prefix: str, node: Mapping) -> None:
        for key, value in node.items():
            dotted = f"{prefix}{key}"
            if isinstance(value, Mapping):
                walk(dotted + ".", value)
            elif isinstance(value, str):
                out[dotted] = value
            else:
                out[dotted] = json.dumps(value, default=str)

    walk("", table)
    return out


def stringify(metadata: Mapping[str, Mapping[str, object]]) -> dict[str, dict[str, str]]:
    """A copy with every key and value a string (MCAP stores nothing else)."""
    out: dict[str, dict[str, str]] = {}
    for name, record in metadata.items():
        if not isinstance(record, Mapping):
            raise LogError(
                f"metadata record {name!r} must be a mapping of strings, not {type(record).__name__}"
            )
        out[str(name)] = {str(k): v if isinstance(v, str) else str(v) for k, v in record.items()}
    return out


def platform_line(platform_text: str | None, python: str | None) -> str:
    """"Linux-...-x86_64-with-glibc2.36 Python 3.11.7": where a log was flown, from its record's
    ``platform`` and ``python`` ("" for older logs, which have neither)."""
    return " ".join(filter(None, (platform_text, python and f"Python {python}")))


def this_platform() -> str:
    """``platform_line`` of the machine this runs on."""
    return platform_line(platform.platform(), platform.python_version())


def fcstack_record(
    given: Mapping[str, str], time_base: str | None, command_line: str | None
) -> dict[str, str]:
    """The ``fcstack`` record: what marks the file as ours and how to read its clock."""
    record = {
        "version": __version__,
        "command_line": shlex.join(sys.argv) if command_line is None else command_line,
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        # Where it was flown: a replay that differs on another machine starts its search here.
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
    record.update({k: v for k, v in given.items() if k not in _RESERVED})
    if time_base is not None:
        record["time_base"] = time_base
    if not record.get("time_base"):
        raise LogError(f"no time base given for the log (time_base=... or metadata[{META_FCSTACK!r}])")
    record["format"] = FORMAT_NAME
    record["format_version"] = str(FORMAT_VERSION)
    return record


def media_type(name: str) -> str:
    lower = name.lower()
    if lower.endswith(".toml"):
        return "application/toml"
    if lower.endswith(".json"):
        return "application/json"
    if lower.endswith((".txt", ".md", ".csv")):
        return "text/plain"
    return "application/octet-stream"
