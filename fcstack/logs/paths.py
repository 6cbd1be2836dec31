"""Where a flight log goes when the user names no file."""

from __future__ import annotations

import re
import time
from pathlib import Path

from fcstack.logs.errors import LogError

_KIND = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def default_log_path(kind: str, folder: str | Path = "flights") -> Path:
    """``flights/YYYYmmdd-HHMMSS-<kind>.mcap`` (local time), creating the folder.

    A name already taken gets ``-1``, ``-2``, ... so an earlier log is never overwritten (the writer
    also refuses to open an existing file, which covers two runs racing for one name).
    """
    if not _KIND.fullmatch(kind):
        raise LogError(f"log kind {kind!r} must be letters, digits, '_', '-' or '.'")
    directory = Path(folder)
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise LogError(f"cannot create log folder {directory}: {exc.strerror or exc}") from None
    stem = f"{time.strftime('%Y%m%d-%H%M%S')}-{kind}"
    path = directory / f"{stem}.mcap"
    n = 1
    while path.exists():
        path = directory / f"{stem}-{n}.mcap"
        n += 1
    return path
