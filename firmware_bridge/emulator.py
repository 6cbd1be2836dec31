"""``fcstack board``: the board emulator on a pseudo-terminal or a serial port (placeholder parser)."""

from __future__ import annotations


def add_parser(sub, add_config, add_log) -> None:
    p = sub.add_parser("board", help="board emulator on a pty or serial port")
    p.add_argument("--pty", action="store_true")


def cmd_board(args) -> int:
    raise SystemExit("fcstack board: not available yet")
