"""Reading an input file safely: regular files only (never a FIFO, device or directory), size-limited."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from fcstack.config.errors import ConfigError

MAX_INPUT_BYTES = 1 << 20  # parameter, trajectory and key files are a few kB


def check_regular_file(path: str | os.PathLike) -> Path:
    """``path`` as a Path if it names an existing regular file; else a one-line ``ConfigError``."""
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except OSError as e:
        raise ConfigError(f"{p}: cannot read: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"{p}: not a regular file")
    return p


def read_input_file(path: str | os.PathLike, limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes, opened without blocking (a FIFO put in its
    place after the check cannot hang the read)."""
    p = check_regular_file(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
    except OSError as e:
        raise ConfigError(f"{p}: cannot read: {e.strerror or e}") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise ConfigError(f"{p}: not a regular file")
        data = os.read(fd, limit + 1)
    except OSError as e:
        raise ConfigError(f"{p}: cannot read: {e.strerror or e}") from None
    finally:
        os.close(fd)
    if len(data) > limit:
        raise ConfigError(f"{p}: larger than {limit} bytes: not a parameter file")
    return data
