"""``fcstack config dump``: the built-in parameter files, as templates for a user's own."""

from __future__ import annotations

from importlib import resources

from fcstack.config import GAINS_NAMES, SCENARIO_NAMES
from fcstack.core.errors import InputError


def builtin_text(kind: str, name: str | None = None) -> str:
    """The text of a built-in vehicle, gains (``paper``, ``tracking``) or scenario file."""
    data = resources.files("fcstack.data")
    if kind == "vehicle":
        if name not in (None, "paper"):
            raise InputError(f"no built-in vehicle {name!r}: there is one, the paper's (no name needed)")
        return data.joinpath("vehicle.toml").read_text()
    if kind == "gains":
        name = name or "paper"
        if name not in GAINS_NAMES:
            raise InputError(f"no built-in gain set {name!r}: use one of {', '.join(GAINS_NAMES)}")
        return data.joinpath(GAINS_NAMES[name]).read_text()
    if kind == "scenario":
        name = name or "hover"
        if name not in SCENARIO_NAMES:
            raise InputError(f"no built-in scenario {name!r}: use one of {', '.join(SCENARIO_NAMES)}")
        return data.joinpath(f"scenarios/{name}.toml").read_text()
    raise InputError(f"unknown kind {kind!r}: vehicle, gains or scenario")
