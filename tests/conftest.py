"""Shared fixtures: the cross-implementation test vectors (copies in tests/data/vectors)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import settings

VECTORS_DIR = Path(__file__).parent / "data" / "vectors"

# Numeric property tests do real work per example; a wall-clock deadline only makes them flaky on busy CI.
settings.register_profile("fcstack", deadline=None)
settings.load_profile("fcstack")


def load_vectors(name: str) -> dict:
    """One vector file by stem ("rotation", "plant", ...), parsed."""
    return json.loads((VECTORS_DIR / f"{name}.json").read_text())


@pytest.fixture(scope="session")
def vectors():
    """vectors(name) -> the parsed vector file; each file is read once per session."""
    cache: dict[str, dict] = {}

    def get(name: str) -> dict:
        if name not in cache:
            cache[name] = load_vectors(name)
        return cache[name]

    return get
