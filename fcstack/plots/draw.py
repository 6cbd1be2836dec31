"""Drawing: the canvas that writes PNG files and the figure kinds every set is made of."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fcstack.plots.data import (
    DPI,
    EULER_AXES,
    LEGEND_BEST_MAX_POINTS,
    MAX_3D_POINTS,
    SIZE_IN,
    FigureData,
    PlotError,
    break_wraps_deg,
    figure_class,
)

# --- drawing -------------------------------------------------------------------------------------------


class Canvas:
    """Creates titled figures and writes them into one directory."""

    def __init__(self, outdir, prefix: str = ""):
        self.Figure = figure_class()
        self.outdir = Path(outdir)
        self.prefix = prefix
        try:
            self.outdir.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise PlotError(f"cannot create figure directory {self.outdir}: {e.strerror}") from None

    def figure(self, title: str, nrows: int = 1, ncols: int = 1, size=SIZE_IN):
        fig = self.Figure(figsize=size, dpi=DPI, layout="constrained")
        fig.suptitle(title, fontsize=12)
        axes = fig.subplots(nrows, ncols, sharex=True, squeeze=False).ravel() if nrows else []
        return fig, list(axes)

    def save(self, fig, stem: str) -> Path:
        path = self.outdir / (f"{self.prefix}-{stem}.png" if self.prefix else f"{stem}.png")
        try:
            fig.savefig(path)
        except OSError as e:
            raise PlotError(f"cannot write {path}: {e.strerror}") from None
        return path


# Smallest y range shown per unit, so numerical noise around a constant reads as flat rather than
# being blown up to fill the axis.
_MIN_SPAN = {"deg": 1.0, "rad/s": 0.01, "m": 0.05, "m/s": 0.05, "-": 0.01, "N": 0.1, "N m": 0.01}


def _unit(label: str) -> str:
    """The unit in a label's last parentheses: "x (m)" -> "m"."""
    return label[label.rfind("(") + 1:label.rfind(")")] if label.endswith(")") else ""


def style_axes(ax, ylabel: str, xlabel: str | None = "t (s)", legend: bool = True) -> None:
    ax.set_ylabel(ylabel)
    span = _MIN_SPAN.get(_unit(ylabel))
    lo, hi = ax.get_ylim()
    if span and hi - lo < span:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - 0.5 * span, mid + 0.5 * span)
    ax.ticklabel_format(axis="y", useOffset=False)
    if xlabel:
        ax.set_xlabel(xlabel)
    ax.grid(True, alpha=0.35)
    if legend and ax.get_legend_handles_labels()[0]:
        # "best" scans every vertex of every line: seconds per axis on a long log
        points = sum(len(line.get_xdata()) for line in ax.get_lines())
        ax.legend(loc="best" if points <= LEGEND_BEST_MAX_POINTS else "upper right", fontsize=8)


def mark_no_data(ax, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what} in this trace", ha="center", va="center", transform=ax.transAxes,
            color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])


def _tracking_axes(axes, t, actual, command, labels, unit, actual_name="true",
                   command_name="commanded") -> None:
    """One component per axis: actual solid, command dashed; x labels on the bottom axis only."""
    for i, ax in enumerate(axes):
        if actual is not None:
            ax.plot(t, actual[:, i], color="C0", lw=1.3, label=f"{labels[i]} {actual_name}")
        if command is not None:
            ax.plot(t, command[:, i], color="C1", lw=1.2, ls="--", label=f"{labels[i]} {command_name}")
        style_axes(ax, f"{labels[i]} ({unit})", "t (s)" if i == len(axes) - 1 else None)


def tracking_fig(cv: Canvas, stem, title, t, actual, command, labels, unit, **names):
    if actual is None and command is None:
        return None
    fig, axes = cv.figure(title, len(labels))
    _tracking_axes(axes, t, actual, command, labels, unit, **names)
    return cv.save(fig, stem)


def components_fig(cv: Canvas, stem, title, t, values, labels, ylabel):
    """Several components on one axis (commands that have no 'true' counterpart)."""
    if values is None:
        return None
    fig, (ax,) = cv.figure(title)
    for i, lab in enumerate(labels):
        ax.plot(t, values[:, i], lw=1.2, label=lab)
    style_axes(ax, ylabel)
    return cv.save(fig, stem)


def xi_fig(cv: Canvas, stem, title, t, xi):
    if xi is None:
        return None
    fig, (ax,) = cv.figure(title, size=(9.0, 4.5))
    ax.plot(t, xi, color="C3", lw=1.3, label="xi = 2 - sqrt(1 + tr(R_com^T R))")
    style_axes(ax, "xi (-)")
    ax.set_ylim(bottom=0.0)
    return cv.save(fig, stem)


def _motor_axes(axes, t, cmd, rotor, measured) -> None:
    for i, ax in enumerate(axes):
        if cmd is not None:
            ax.plot(t, cmd[:, i], color="C0", lw=1.2, label="commanded")
        if rotor is not None:
            ax.plot(t, rotor[:, i], color="C1", lw=1.1, ls="--", label="true rotor")
        if measured is not None:
            ax.plot(measured[0], measured[1][:, i], color="C2", lw=1.1, ls=":", label="measured")
        ax.set_title(f"motor {i + 1}", fontsize=10)
        style_axes(ax, f"Omega_{i + 1} (rad/s)", "t (s)" if i >= 2 else None, legend=(i == 0))


def motors_fig(cv: Canvas, stem, title, d: FigureData, measured=None):
    if d.cmd is None and d.rotor is None and measured is None:
        return None
    fig, axes = cv.figure(title, 2, 2)
    _motor_axes(axes, d.t, d.cmd, d.rotor, measured)
    return cv.save(fig, stem)


def _decimate(*arrays):
    n = len(arrays[0])
    step = max(1, math.ceil(n / MAX_3D_POINTS))
    return [a[::step] for a in arrays]


def path_axes(ax, d: FigureData) -> None:
    """East-north-up: a right-handed picture of the NED path."""
    for xyz, name, style in ((d.pos, "true", {"color": "C0", "lw": 1.4}),
                             (d.ref_pos, "reference", {"color": "C1", "lw": 1.2, "ls": "--"})):
        if xyz is None:
            continue
        (p,) = _decimate(xyz)
        ax.plot(p[:, 1], p[:, 0], -p[:, 2], label=name, **style)
    if d.pos is not None:
        first = d.pos[np.isfinite(d.pos).all(axis=1)][:1]
        if first.size:
            ax.scatter(first[:, 1], first[:, 0], -first[:, 2], color="k", s=20, label="start")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_zlabel("up = -down (m)")
    ax.legend(loc="upper left", fontsize=8)


def path_fig(cv: Canvas, stem, title, d: FigureData):
    if d.pos is None and d.ref_pos is None:
        return None
    fig, _ = cv.figure(title, 0, size=(8.0, 7.0))
    ax = fig.add_subplot(projection="3d")
    path_axes(ax, d)
    return cv.save(fig, stem)


def euler_fig(cv: Canvas, stem, title, d: FigureData):
    """Pitch first and largest: the angle through the Euler singularity."""
    if d.euler is None and d.euler_com is None:
        return None
    fig = cv.Figure(figsize=SIZE_IN, dpi=DPI, layout="constrained")
    fig.suptitle(title, fontsize=12)
    axes = fig.subplots(3, 1, sharex=True, height_ratios=[2, 1, 1])
    order = (1, 0, 2)
    for ax, k in zip(axes, order):
        if d.euler is not None:
            ax.plot(d.t, break_wraps_deg(np.degrees(d.euler[:, k])), color="C0", lw=1.3,
                    label=f"{EULER_AXES[k]} true")
        if d.euler_com is not None:
            ax.plot(d.t, break_wraps_deg(np.degrees(d.euler_com[:, k])), color="C1", lw=1.2, ls="--",
                    label=f"{EULER_AXES[k]} commanded")
        style_axes(ax, f"{EULER_AXES[k]} (deg)", "t (s)" if ax is axes[-1] else None)
    return cv.save(fig, stem)


def written_paths(paths) -> list[Path]:
    return [p for p in paths if p is not None]


