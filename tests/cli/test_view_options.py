"""--foxglove and --quiet as a user meets them: a bad address refused up front; the status line on stderr."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fcstack.cli.console import Console
from fcstack.cli.parser import build_parser
from fcstack.runtime.live import DEFAULT_FOXGLOVE

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.process
@pytest.mark.parametrize("command", ["fly", "sitl", "demo"])
def test_a_bad_foxglove_address_is_refused_before_anything_starts(command, tmp_path):
    extra = ["--no-log"] if command != "demo" else ["--out", str(tmp_path / "d")]
    r = subprocess.run([sys.executable, "-m", "fcstack", command, "--foxglove", "host:http", *extra],
                       capture_output=True, text=True, cwd=tmp_path, timeout=60,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == ["fcstack: error: --foxglove host:http: expected HOST:PORT or PORT"]
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("command", ["fly", "sitl", "demo"])
def test_view_options_parse_with_their_defaults(command):
    p = build_parser()
    args = p.parse_args([command])
    assert args.foxglove is None and args.quiet is False
    args = p.parse_args([command, "--foxglove", "--quiet"])
    assert args.foxglove == DEFAULT_FOXGLOVE and args.quiet is True
    assert p.parse_args([command, "--foxglove", "0.0.0.0:9000"]).foxglove == "0.0.0.0:9000"


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_status_in_a_file_is_one_line_every_few_seconds():
    clock, out = _Clock(), io.StringIO()
    console = Console("fly", out, clock, file_every_s=1.0)
    for i in range(8):  # 2 s of status lines, 4 a second
        clock.t = (i + 1) * 0.25
        console.status(f"t {clock.t:.2f} s")
    console.close()
    assert out.getvalue().splitlines() == ["fcstack fly: t 1.00 s", "fcstack fly: t 2.00 s"]


def test_status_on_a_terminal_is_rewritten_and_ended_before_progress():
    out = _Tty()
    console = Console("fly", out)
    console.status("t 1.00 s")
    console.status("t 2.00 s")
    console.progress("disarmed")
    console.status("t 3.00 s")
    console.close()
    console.close()  # idempotent
    assert out.getvalue() == ("\rfcstack fly: t 1.00 s\x1b[K\rfcstack fly: t 2.00 s\x1b[K\n"
                              "fcstack fly: disarmed\n\rfcstack fly: t 3.00 s\x1b[K\n")
