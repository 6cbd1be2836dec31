"""Shared fixtures: the cross-implementation test vectors (copies in tests/data/vectors)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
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


def pytest_addoption(parser):
    parser.addoption("--cpu-hog", type=int, default=int(os.environ.get("FCSTACK_CPU_HOG", "0")), metavar="N",
                     help="run the suite with N busy processes competing for the cores (a busy machine)")


@pytest.fixture(scope="session", autouse=True)
def cpu_hogs(request):
    """``--cpu-hog N``: N processes that spin for the whole session, at normal priority."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(request.config.getoption("--cpu-hog"))]
    yield len(hogs)
    for h in hogs:
        h.kill()
        h.wait()
