"""Reading a parameter file: TOML in, checked values out, every error naming the file and the key."""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from fcstack.core.errors import InputError
from fcstack.core.types import Vec3


class ConfigError(InputError):
    """A parameter file is missing, unreadable or holds a bad value."""


class Table:
    """A TOML table that remembers which keys were read, so unknown ones can be reported."""

    def __init__(self, data: dict[str, Any], where: str, path: str):
        self.data, self.where, self.path, self.used = data, where, path, set()

    def _name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def err(self, key: str, msg: str) -> ConfigError:
        return ConfigError(f"{self.path}: {self._name(key)}: {msg}")

    def get(self, key: str, default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is ...:
                raise ConfigError(f"{self.path}: missing key {self._name(key)}")
            return default
        return self.data[key]

    def number(self, key: str, default: Any = ..., positive=False, nonneg=False) -> float:
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.err(key, f"expected a number, got {v!r}")
        v = float(v)
        if not math.isfinite(v):
            raise self.err(key, "must be finite")
        if positive and v <= 0.0:
            raise self.err(key, f"must be > 0, got {v:g}")
        if nonneg and v < 0.0:
            raise self.err(key, f"must be >= 0, got {v:g}")
        return v

    def integer(self, key: str, default: Any = ..., positive=False) -> int:
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.err(key, f"expected a whole number, got {v!r}")
        if positive and v <= 0:
            raise self.err(key, f"must be > 0, got {v}")
        return v

    def string(self, key: str, default: Any = ..., choices: tuple[str, ...] | None = None) -> str:
        v = self.get(key, default)
        if not isinstance(v, str):
            raise self.err(key, f"expected a string, got {v!r}")
        if choices is not None and v not in choices:
            raise self.err(key, f"must be one of {', '.join(choices)}; got {v!r}")
        return v

    def boolean(self, key: str, default: Any = ...) -> bool:
        v = self.get(key, default)
        if not isinstance(v, bool):
            raise self.err(key, f"expected true or false, got {v!r}")
        return v

    def vec3(self, key: str, default: Any = ..., positive=False) -> Vec3:
        v = self.get(key, default)
        if not isinstance(v, list | tuple) or len(v) != 3:
            raise self.err(key, f"expected a list of 3 numbers, got {v!r}")
        out = []
        for x in v:
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise self.err(key, f"expected a list of 3 finite numbers, got {v!r}")
            if positive and x <= 0:
                raise self.err(key, f"every entry must be > 0, got {v!r}")
            out.append(float(x))
        return (out[0], out[1], out[2])

    def table(self, key: str, optional=False) -> Table:
        v = self.get(key, {} if optional else ...)
        if not isinstance(v, dict):
            raise self.err(key, "expected a table")
        return Table(v, self._name(key), self.path)

    def done(self) -> None:
        extra = sorted(set(self.data) - self.used)
        if extra:
            raise ConfigError(f"{self.path}: unknown key {self._name(extra[0])}")


def read_toml(path: str | Path | None, default_name: str, text: str | None = None,
          label: str = "") -> tuple[dict[str, Any], str, str]:
    if text is not None:
        label = label or "<text>"
    elif path is None:
        text = resources.files("fcstack.data").joinpath(default_name).read_text()
        label = f"<built-in {default_name}>"
    else:
        p = Path(path)
        try:
            text = p.read_text()
        except FileNotFoundError:
            raise ConfigError(f"{p}: no such file") from None
        except (OSError, UnicodeDecodeError) as e:
            raise ConfigError(f"{p}: cannot read: {e}") from None
        label = str(p)
    try:
        return tomllib.loads(text), text, label
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{label}: not valid TOML: {e}") from None
