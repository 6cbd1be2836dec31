"""MCAP flight logs: channels and metadata (``schema``), a non-blocking writer, a crash-tolerant reader.

Write: ``FlightLogWriter(path, metadata, attachments, time_base=...)`` then ``write``/``write_raw``/
``event`` from the loop and ``close()``. Read: ``read_log(path)``; summary: ``log_info``/``format_info``.
"""

from fcstack.logs.errors import LogError
from fcstack.logs.info import flown_on, format_info, log_info
from fcstack.logs.metadata import params_metadata, this_platform
from fcstack.logs.paths import default_log_path
from fcstack.logs.reader import FlightLog, LogRecord, RawFrame, read_log
from fcstack.logs.schema import TIME_BASE_LOCKSTEP, TIME_BASE_REAL_TIME
from fcstack.logs.writer import FlightLogWriter, LogStats

__all__ = [
    "TIME_BASE_LOCKSTEP",
    "TIME_BASE_REAL_TIME",
    "FlightLog",
    "FlightLogWriter",
    "LogError",
    "LogRecord",
    "LogStats",
    "RawFrame",
    "default_log_path",
    "flown_on",
    "format_info",
    "log_info",
    "params_metadata",
    "read_log",
    "this_platform",
]
