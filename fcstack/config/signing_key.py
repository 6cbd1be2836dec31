"""A MAVLink 2 signing key file: exactly 32 raw bytes, or 64 hex characters."""

from __future__ import annotations

import os

from fcstack.config.errors import ConfigError
from fcstack.config.files import read_input_file
from fcstack.core.wire import SIGNING_KEY_LEN as KEY_LEN


def load_key(path: str | os.PathLike[str]) -> bytes:
    """Read a signing key file: exactly 32 raw bytes, or 64 hex characters (surrounding whitespace allowed)."""
    try:
        data = read_input_file(path, limit=4096)
    except ConfigError as e:
        raise ConfigError(f"signing key {e}") from None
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
