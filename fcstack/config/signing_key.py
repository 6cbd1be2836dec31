"""A MAVLink 2 signing key file: exactly 32 raw bytes, or 64 hex characters."""

from __future__ import annotations

import os

from fcstack.config.table import ConfigError
from fcstack.core.wire import SIGNING_KEY_LEN as KEY_LEN


def load_key(path: str | os.PathLike[str]) -> bytes:
    """Read a signing key file: exactly 32 raw bytes, or 64 hex characters (surrounding whitespace allowed)."""
    try:
        with open(path, "rb") as f:
            data = f.read(4096)
    except OSError as exc:
        raise ConfigError(f"signing key {os.fspath(path)}: {exc.strerror or exc}") from None
    if len(data) == KEY_LEN:
        return data
    text = data.strip()
    if len(text) == 2 * KEY_LEN:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise ConfigError(
        f"signing key {os.fspath(path)}: expected 32 raw bytes or 64 hex characters, got {len(data)} bytes"
    )
