"""The figure set of a flight log and its one-page summary."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fcstack.plots.cases import position_figures
from fcstack.plots.data import (
    DPI,
    EULER_AXES,
    NED_AXES,
    RATE_AXES,
    SUMMARY_SIZE_IN,
    break_wraps_deg,
    measured_arrays,
    prepare_trace,
)
from fcstack.plots.draw import Canvas, mark_no_data, path_axes, style_axes
from fcstack.sim.trace import Trace

# --- flight logs ---------------------------------------------------------------------------------------

_FLIGHT_TITLES = {
    "path": ("flight-path-3d", "3D position tracking in flight"),
    "position": ("flight-position", "Fig. 26. Position tracking in flight"),
    "velocity": ("flight-velocity", "Fig. 27. Velocity tracking in flight"),
    "quaternion": ("flight-attitude", "Fig. 28. Attitude tracking in flight"),
    "rates": ("flight-rates", "Fig. 29. Angular velocity tracking in flight"),
    "torque": ("flight-torque", "Torque commands in flight"),
    "force": ("flight-force", "Force commands in flight"),
    "motors": ("flight-motors", "Motor speeds in flight, commanded and measured"),
    "xi": ("flight-xi", "Attitude tracking error in flight"),
}


def plot_flight(trace: Trace, outdir, measured_rpm=None) -> list[Path]:
    """The flight-log figure set; panels whose data the trace lacks are left out.

    ``measured_rpm``: (t list, 4 lists of rad/s), e.g. from the log's /motor_rpm channel.
    """
    cv = Canvas(outdir)
    return position_figures(cv, prepare_trace(trace), _FLIGHT_TITLES, measured_arrays(measured_rpm))


def _format_metrics(metrics: dict, indent: str = "") -> list[str]:
    lines = []
    for key, value in metrics.items():
        if isinstance(value, dict):
            lines.append(f"{indent}{key}:")
            lines += _format_metrics(value, indent + "  ")
            continue
        if isinstance(value, bool) or value is None:
            text = "-" if value is None else str(value).lower()
        elif isinstance(value, float):
            text = f"{value:.4g}"
        else:
            text = str(value)
        lines.append(f"{indent}{key}: {text}")
    return lines


def _overlay(ax, t, actual, command, labels, degrees=False) -> None:
    """Several components on one axis: actual solid, command dashed in the same colour."""
    def shown(a):
        return break_wraps_deg(np.degrees(a)) if degrees else a

    for i, lab in enumerate(labels):
        if actual is not None:
            ax.plot(t, shown(actual[:, i]), color=f"C{i}", lw=1.2, label=lab)
        if command is not None:
            ax.plot(t, shown(command[:, i]), color=f"C{i}", lw=1.0, ls="--",
                    label=None if actual is not None else f"{lab} commanded")


def summary_png(trace: Trace, outdir, title: str, metrics: dict, measured_rpm=None) -> Path:
    """One page, ``summary.png``: path, position, velocity, attitude, rates, motor speeds, metrics box.

    Dashed lines are commands or references (dotted: measured motor speeds); ``metrics`` may nest dicts.
    """
    d = prepare_trace(trace)
    cv = Canvas(outdir)
    fig = cv.Figure(figsize=SUMMARY_SIZE_IN, dpi=DPI, layout="constrained")
    fig.suptitle(f"{title}  (dashed: commanded / reference)", fontsize=13)
    grid = fig.add_gridspec(2, 4, width_ratios=[1.15, 1, 1, 0.75])

    ax = fig.add_subplot(grid[0, 0], projection="3d")
    if d.pos is None and d.ref_pos is None:
        mark_no_data(ax, "position")
    else:
        path_axes(ax, d)
    ax.set_title("path (east-north-up)", fontsize=10)

    panels = (
        (grid[0, 1], "position NED (m)", d.pos, d.ref_pos, NED_AXES, False),
        (grid[0, 2], "velocity NED (m/s)", d.vel, d.ref_vel, NED_AXES, False),
        (grid[1, 0], "attitude (deg)", d.euler, d.euler_com, EULER_AXES, True),
        (grid[1, 1], "body rates (rad/s)", d.omega, d.omega_com, RATE_AXES, False),
    )
    for spec, what, actual, command, labels, degrees in panels:
        ax = fig.add_subplot(spec)
        ax.set_title(what, fontsize=10)
        if actual is None and command is None:
            mark_no_data(ax, what.split(" ")[0])
            continue
        _overlay(ax, d.t, actual, command, labels, degrees)
        style_axes(ax, what)

    ax = fig.add_subplot(grid[1, 2])
    ax.set_title("motor speeds (rad/s)", fontsize=10)
    measured = measured_arrays(measured_rpm)
    if d.cmd is None and d.rotor is None and measured is None:
        mark_no_data(ax, "motor")
    else:
        for i in range(4):
            label = f"motor {i + 1}"
            if d.cmd is not None:
                ax.plot(d.t, d.cmd[:, i], color=f"C{i}", lw=1.1, label=label)
                label = None
            if d.rotor is not None:
                ax.plot(d.t, d.rotor[:, i], color=f"C{i}", lw=0.9, ls="--", label=label)
                label = None
            if measured is not None:
                ax.plot(measured[0], measured[1][:, i], color=f"C{i}", lw=0.9, ls=":", label=label)
        style_axes(ax, "Omega (rad/s)")

    ax = fig.add_subplot(grid[:, 3])
    ax.axis("off")
    text = "\n".join(_format_metrics(metrics)) or "(no metrics)"
    ax.text(0.0, 1.0, text, va="top", ha="left", family="monospace", fontsize=9, transform=ax.transAxes,
            bbox={"boxstyle": "round", "facecolor": "0.96", "edgecolor": "0.6"})
    return cv.save(fig, "summary")


