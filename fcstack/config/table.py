"""Reading a parameter file: TOML in, checked values out, every error naming the file and the key."""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from fcstack.config.errors import ConfigError
from fcstack.config.files import read_input_file
from fcstack.core.types import Vec3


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

    def number(self, key: str, default: Any = ..., positive=False, nonneg=False, *,
               within: tuple[float, float]) -> float:
        """A finite number inside ``within`` (inclusive): every parameter has its physical bounds."""
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.err(key, f"expected a number, got {v!r}")
        try:
            v = float(v)
        except OverflowError:
            raise self.err(key, "out of range") from None
        if not math.isfinite(v):
            raise self.err(key, "must be finite")
        if positive and v <= 0.0:
            raise self.err(key, f"must be > 0, got {v:g}")
        if nonneg and v < 0.0:
            raise self.err(key, f"must be >= 0, got {v:g}")
        lo, hi = within
        if not lo <= v <= hi:
            raise self.err(key, f"must be within [{lo:g}, {hi:g}], got {v:g}")
        return v

    def integer(self, key: str, default: Any = ..., positive=False, *, within: tuple[int, int]) -> int:
        v = self.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.err(key, f"expected a whole number, got {v!r}")
        if positive and v <= 0:
            raise self.err(key, f"must be > 0, got {v}")
        lo, hi = within
        if not lo <= v <= hi:
            raise self.err(key, f"must be within [{lo}, {hi}], got {v}")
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

    def vec3(self, key: str, default: Any = ..., positive=False, *, within: tuple[float, float]) -> Vec3:
        v = self.get(key, default)
        if not isinstance(v, list | tuple) or len(v) != 3:
            raise self.err(key, f"expected a list of 3 numbers, got {v!r}")
        out = []
        for x in v:
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise self.err(key, f"expected a list of 3 finite numbers, got {v!r}")
            if positive and x <= 0:
                raise self.err(key, f"every entry must be > 0, got {v!r}")
            if not within[0] <= x <= within[1]:
                raise self.err(key, f"every entry must be within [{within[0]:g}, {within[1]:g}], got {v!r}")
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
        label = str(path)
        try:
            text = read_input_file(path).decode("utf-8")
        except UnicodeDecodeError:
            raise ConfigError(f"{label}: not UTF-8 text") from None
    try:
        return tomllib.loads(text), text, label
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{label}: not valid TOML: {e}") from None
    except RecursionError:
        raise ConfigError(f"{label}: not valid TOML: nested too deeply") from None


def merged(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``base`` with every key of ``over`` put in its place, table by table."""
    out = dict(base)
    for key, value in over.items():
        out[key] = merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def dump_toml(data: dict[str, Any]) -> str:
    """TOML text of a parameter table (strings, booleans, numbers, lists of numbers, nested tables), so a
    merged parameter set can be attached to a log and read back exactly (floats by ``repr``)."""

    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, float):
            return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return str(v)

    lines: list[str] = []

    def table(d: dict[str, Any], name: str) -> None:
        plain = {k: v for k, v in d.items() if not isinstance(v, dict)}
        if name and plain:
            lines.append(f"[{name}]")
        lines.extend(f"{k} = {value(v)}" for k, v in plain.items())
        for k, v in d.items():
            if isinstance(v, dict):
                table(v, f"{name}.{k}" if name else k)

    table(data, "")
    return "\n".join(lines) + "\n"
