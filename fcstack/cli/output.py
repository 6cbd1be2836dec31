"""What the command line prints for people: JSON for machines, aligned text for a terminal."""

from __future__ import annotations

import json
import math


def _jsonable(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else (1e308 if obj > 0 else -1e308)
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


def print_json(obj) -> None:
    print(json.dumps(_jsonable(obj), allow_nan=False))


def fmt_value(v) -> str:
    """A number or flag for a human-readable summary: 4 significant digits, true/false, - for none."""
    if isinstance(v, bool) or v is None:
        return str(v).lower() if isinstance(v, bool) else "-"
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else str(v)
    return str(v)


def format_summary(title: str, d: dict, indent: str = "  ") -> str:
    """A run's summary: one line a key, nested tables inline, events one a line."""
    lines = [title] if title else []
    for k, v in d.items():
        if k == "events":
            lines.append(f"{indent}events:")
            lines += [f"{indent}  [{e.get('t_wall_s', 0):8.3f} s] {e['kind']}: {e['text']}" for e in v]
        elif isinstance(v, dict):
            inner = ", ".join(f"{a}={fmt_value(b)}" for a, b in v.items() if not isinstance(b, dict | list))
            lines.append(f"{indent}{k}: {inner or 'none'}")
        elif isinstance(v, list | tuple):
            lines.append(f"{indent}{k}: {', '.join(fmt_value(x) for x in v) or 'none'}")
        else:
            lines.append(f"{indent}{k}: {fmt_value(v)}")
    return "\n".join(lines)


def format_case(summary: dict) -> str:
    """A paper case's figures of merit, one run's table under another."""
    lines = [f"Case {summary['case']} ({summary['scenario']})"]
    for key, value in summary.items():
        if key in ("case", "scenario", "ok"):
            continue
        if isinstance(value, dict):
            lines.append(f"  {key}:")
            lines += [f"    {k:<26} {fmt_value(v)}" for k, v in value.items()]
        elif isinstance(value, list | tuple):
            lines.append(f"  {key:<28} {', '.join(fmt_value(x) for x in value) or 'none'}")
        else:
            lines.append(f"  {key:<28} {fmt_value(value)}")
    return "\n".join(lines)
