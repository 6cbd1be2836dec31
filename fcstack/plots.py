"""PNG figures of a run: the paper's simulation figures (Figs. 4-23) and the flight-log set.

matplotlib is optional (``pip install 'fcstack[plots]'``) and imported only when a figure is drawn,
so the rest of the package runs without it. Figures are drawn on ``matplotlib.figure.Figure`` objects
with the Agg backend, never through pyplot's global state, so plotting from a worker thread or a
headless box is safe and nothing is left open afterwards.

Display conventions: angles in degrees, rates in rad/s, positions in NED metres; the 3-D path is drawn
east-north-up so the picture is not mirrored. q and -q are one attitude, so the commanded quaternion
is drawn continuous in time and the true one in the commanded one's hemisphere; Euler angles of the
true attitude take, of the two equivalent ZYX triples, the one nearest the command (the branch that
stays readable through 90 deg pitch).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fcstack.core.errors import InputError
from fcstack.sim.trace import Trace


class PlotError(InputError):
    """A figure cannot be drawn or written; the message is one line, fit to show a user."""


_DPI = 110
_SIZE_IN = (9.0, 6.5)
_SUMMARY_SIZE_IN = (17.0, 8.5)
_LEGEND_BEST_MAX_POINTS = 50_000
_MAX_3D_POINTS = 4000  # mplot3d does not simplify paths; more points only cost time
_XYZ = ("x", "y", "z")
_NED = ("north", "east", "down")
_QUAT = ("a", "b", "c", "d")
_RATES = ("p", "q", "r")
_EULER = ("roll", "pitch", "yaw")


def _figure_class():
    try:
        import matplotlib
    except ImportError:
        raise PlotError("figures need matplotlib: pip install 'fcstack[plots]'") from None
    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection)

    return Figure


# --- data preparation ----------------------------------------------------------------------------------


def _series(rows: list, n: int, width: int, name: str) -> np.ndarray | None:
    """rows as an (n, width) float array, None and non-finite values as NaN; None when there is no data.

    A field shorter than ``t`` is padded with NaN and a longer one cut, so a log whose channels stop at
    different times still plots.
    """
    if not rows:
        return None
    rows = rows[:n]
    try:
        a = np.asarray(rows, dtype=float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.ndim != (1 if width == 1 else 2):
        a = np.full((len(rows), width), np.nan)
        for i, row in enumerate(rows):
            if row is None:
                continue
            row = getattr(row, "omega_rad_s", row)  # a MotorCommand
            vals = (row,) if width == 1 and not isinstance(row, (tuple, list)) else tuple(row)
            if len(vals) != width:
                raise PlotError(f"trace field {name}: a sample has {len(vals)} values, expected {width}")
            a[i] = [np.nan if v is None else v for v in vals]
    a = a.reshape(len(rows), width)
    if a.shape[1] != width:
        raise PlotError(f"trace field {name}: samples have {a.shape[1]} values, expected {width}")
    if len(rows) < n:
        a = np.vstack([a, np.full((n - len(rows), width), np.nan)])
    a[~np.isfinite(a)] = np.nan
    if np.isnan(a).all():
        return None
    return a


def _continuous(q: np.ndarray) -> np.ndarray:
    """q with rows negated where needed so that consecutive samples lie in one hemisphere."""
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    flips = np.concatenate([[0], np.cumsum(dots < 0.0) % 2])
    return q * np.where(flips == 1, -1.0, 1.0)[:, None]


def _to_hemisphere(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    dots = np.einsum("ij,ij->i", q, ref)
    return q * np.where(dots < 0.0, -1.0, 1.0)[:, None]


def euler_zyx(q: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) rows of unit quaternion rows, the branch of ``fcstack.quat.euler_from_quat``."""
    a, b, c, d = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    s = np.clip(2.0 * (a * c - b * d), -1.0, 1.0)
    phi = np.arctan2(2.0 * (c * d + a * b), a * a - b * b - c * c + d * d)
    psi = np.arctan2(2.0 * (b * c + a * d), a * a + b * b - c * c - d * d)
    return np.column_stack([phi, np.arcsin(s), psi])


def _break_wraps_deg(x: np.ndarray) -> np.ndarray:
    """x with a NaN where it jumps by more than 180 deg, so a wrap is not drawn as a vertical line."""
    out = x.copy()
    out[1:][np.abs(np.diff(x)) > 180.0] = np.nan
    return out


def _wrap(x: np.ndarray) -> np.ndarray:
    return (x + math.pi) % (2.0 * math.pi) - math.pi


def euler_near(q: np.ndarray, euler_ref: np.ndarray) -> np.ndarray:
    """Euler angles of q, of the two equivalent ZYX triples the one nearest euler_ref, unwrapped to it.

    (phi, theta, psi) and (phi + pi, pi - theta, psi + pi) are one rotation; picking by the command
    keeps a pitch beyond 90 deg (Case A's command) on the command's side instead of folded back.
    """
    e1 = euler_zyx(q)
    e2 = np.column_stack([e1[:, 0] + math.pi, math.pi - e1[:, 1], e1[:, 2] + math.pi])
    d1 = np.sum(_wrap(e1 - euler_ref) ** 2, axis=1)
    d2 = np.sum(_wrap(e2 - euler_ref) ** 2, axis=1)
    e = np.where((d2 < d1)[:, None], e2, e1)
    return euler_ref + _wrap(e - euler_ref)


@dataclass
class _Data:
    """A trace as arrays, each None where the trace has no such data."""

    t: np.ndarray
    pos: np.ndarray | None
    vel: np.ndarray | None
    q: np.ndarray | None
    omega: np.ndarray | None
    rotor: np.ndarray | None
    ref_pos: np.ndarray | None
    ref_vel: np.ndarray | None
    q_com: np.ndarray | None
    omega_com: np.ndarray | None
    cmd: np.ndarray | None
    moment_com: np.ndarray | None
    force_com: np.ndarray | None
    xi: np.ndarray | None
    euler: np.ndarray | None  # rad
    euler_com: np.ndarray | None  # rad


def _prepare(trace: Trace) -> _Data:
    t = np.asarray(trace.t, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise PlotError("the trace has no samples to plot")
    n = t.size
    f = {name: _series(getattr(trace, name), n, w, name) for name, w in (
        ("pos", 3), ("vel", 3), ("q", 4), ("omega", 3), ("rotor", 4), ("ref_pos", 3), ("ref_vel", 3),
        ("q_com", 4), ("omega_com", 3), ("cmd", 4), ("moment_com", 3), ("force_com", 3), ("xi", 1),
        ("euler_com", 3))}
    q, q_com = f["q"], f["q_com"]
    if q_com is not None:
        q_com = _continuous(q_com)
        if q is not None:
            q = _to_hemisphere(q, q_com)
    elif q is not None:
        q = _continuous(q)
    euler_com = f["euler_com"]
    if euler_com is None and q_com is not None:
        euler_com = euler_zyx(q_com)
    euler = None
    if q is not None:
        euler = euler_near(q, np.nan_to_num(euler_com)) if euler_com is not None else euler_zyx(q)
    xi = f["xi"]
    if xi is None and q is not None and q_com is not None:
        xi = _xi(q, q_com)
    return _Data(t, f["pos"], f["vel"], q, f["omega"], f["rotor"], f["ref_pos"], f["ref_vel"], q_com,
                 f["omega_com"], f["cmd"], f["moment_com"], f["force_com"],
                 None if xi is None else xi[:, 0], euler, euler_com)


def _xi(q: np.ndarray, q_com: np.ndarray) -> np.ndarray:
    """Eq. 67 per row: 2 - 2 |cos(angle / 2)| of the rotation from q_com to q."""
    c = np.abs(np.einsum("ij,ij->i", q, q_com))
    return (2.0 - 2.0 * np.minimum(c, 1.0))[:, None]


def _measured(measured_rpm) -> tuple[np.ndarray, np.ndarray] | None:
    """(t, (n, 4) rad/s) from (t list, 4 lists of rad/s); None when empty."""
    if measured_rpm is None:
        return None
    try:
        t_list, speeds = measured_rpm
        speeds = list(speeds)
    except (TypeError, ValueError):
        raise PlotError("measured_rpm must be (t list, 4 lists of rad/s)") from None
    if len(speeds) != 4:
        raise PlotError(f"measured_rpm needs 4 motor lists, got {len(speeds)}")
    t = np.asarray([np.nan if v is None else v for v in t_list], dtype=float)
    if t.size == 0:
        return None
    cols = []
    for i, s in enumerate(speeds):
        col = np.asarray([np.nan if v is None else v for v in s], dtype=float)
        if col.shape != t.shape:
            raise PlotError(f"measured_rpm motor {i + 1}: {col.size} speeds for {t.size} times")
        cols.append(col)
    return t, np.column_stack(cols)


# --- drawing -------------------------------------------------------------------------------------------


class _Canvas:
    """Creates titled figures and writes them into one directory."""

    def __init__(self, outdir, prefix: str = ""):
        self.Figure = _figure_class()
        self.outdir = Path(outdir)
        self.prefix = prefix
        try:
            self.outdir.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise PlotError(f"cannot create figure directory {self.outdir}: {e.strerror}") from None

    def figure(self, title: str, nrows: int = 1, ncols: int = 1, size=_SIZE_IN):
        fig = self.Figure(figsize=size, dpi=_DPI, layout="constrained")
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


def _style(ax, ylabel: str, xlabel: str | None = "t (s)", legend: bool = True) -> None:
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
        ax.legend(loc="best" if points <= _LEGEND_BEST_MAX_POINTS else "upper right", fontsize=8)


def _no_data(ax, what: str) -> None:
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
        _style(ax, f"{labels[i]} ({unit})", "t (s)" if i == len(axes) - 1 else None)


def _tracking_fig(cv: _Canvas, stem, title, t, actual, command, labels, unit, **names):
    if actual is None and command is None:
        return None
    fig, axes = cv.figure(title, len(labels))
    _tracking_axes(axes, t, actual, command, labels, unit, **names)
    return cv.save(fig, stem)


def _components_fig(cv: _Canvas, stem, title, t, values, labels, ylabel):
    """Several components on one axis (commands that have no 'true' counterpart)."""
    if values is None:
        return None
    fig, (ax,) = cv.figure(title)
    for i, lab in enumerate(labels):
        ax.plot(t, values[:, i], lw=1.2, label=lab)
    _style(ax, ylabel)
    return cv.save(fig, stem)


def _xi_fig(cv: _Canvas, stem, title, t, xi):
    if xi is None:
        return None
    fig, (ax,) = cv.figure(title, size=(9.0, 4.5))
    ax.plot(t, xi, color="C3", lw=1.3, label="xi = 2 - sqrt(1 + tr(R_com^T R))")
    _style(ax, "xi (-)")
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
        _style(ax, f"Omega_{i + 1} (rad/s)", "t (s)" if i >= 2 else None, legend=(i == 0))


def _motors_fig(cv: _Canvas, stem, title, d: _Data, measured=None):
    if d.cmd is None and d.rotor is None and measured is None:
        return None
    fig, axes = cv.figure(title, 2, 2)
    _motor_axes(axes, d.t, d.cmd, d.rotor, measured)
    return cv.save(fig, stem)


def _decimate(*arrays):
    n = len(arrays[0])
    step = max(1, math.ceil(n / _MAX_3D_POINTS))
    return [a[::step] for a in arrays]


def _path_axes(ax, d: _Data) -> None:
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


def _path_fig(cv: _Canvas, stem, title, d: _Data):
    if d.pos is None and d.ref_pos is None:
        return None
    fig, _ = cv.figure(title, 0, size=(8.0, 7.0))
    ax = fig.add_subplot(projection="3d")
    _path_axes(ax, d)
    return cv.save(fig, stem)


def _euler_fig(cv: _Canvas, stem, title, d: _Data):
    """Pitch first and largest: the angle through the Euler singularity."""
    if d.euler is None and d.euler_com is None:
        return None
    fig = cv.Figure(figsize=_SIZE_IN, dpi=_DPI, layout="constrained")
    fig.suptitle(title, fontsize=12)
    axes = fig.subplots(3, 1, sharex=True, height_ratios=[2, 1, 1])
    order = (1, 0, 2)
    for ax, k in zip(axes, order):
        if d.euler is not None:
            ax.plot(d.t, _break_wraps_deg(np.degrees(d.euler[:, k])), color="C0", lw=1.3,
                    label=f"{_EULER[k]} true")
        if d.euler_com is not None:
            ax.plot(d.t, _break_wraps_deg(np.degrees(d.euler_com[:, k])), color="C1", lw=1.2, ls="--",
                    label=f"{_EULER[k]} commanded")
        _style(ax, f"{_EULER[k]} (deg)", "t (s)" if ax is axes[-1] else None)
    return cv.save(fig, stem)


def _done(paths) -> list[Path]:
    return [p for p in paths if p is not None]


# --- the paper's simulation cases ----------------------------------------------------------------------


def plot_case_a(quat_trace: Trace, euler_trace: Trace, outdir) -> list[Path]:
    """Figs. 4-9 of Case A (attitude only, pitch near 90 deg); returns the PNG paths written."""
    cv = _Canvas(outdir)
    e = _prepare(euler_trace)
    d = _prepare(quat_trace)
    return _done([
        _euler_fig(cv, "fig04-euler-failed", "Fig. 4. Failed Euler angle tracking (Euler-angle controller)", e),
        _tracking_fig(cv, "fig05-quaternion", "Fig. 5. Quaternion tracking in case A", d.t, d.q, d.q_com,
                      _QUAT, "-"),
        _euler_fig(cv, "fig06-euler", "Fig. 6. Euler angle tracking in case A", d),
        _tracking_fig(cv, "fig07-rates", "Fig. 7. Angular velocity tracking in case A", d.t, d.omega,
                      d.omega_com, _RATES, "rad/s"),
        _motors_fig(cv, "fig08-motors", "Fig. 8. Actuator speed control in case A", d),
        _xi_fig(cv, "fig09-xi", "Fig. 9. Attitude tracking error in case A", d.t, d.xi),
    ])


def _position_set(cv: _Canvas, d: _Data, titles: dict, measured=None) -> list[Path]:
    """The position-mode set: path, position, velocity, quaternion, rates, torque, force, motors, xi."""
    return _done([
        _path_fig(cv, titles["path"][0], titles["path"][1], d),
        _tracking_fig(cv, *titles["position"], d.t, d.pos, d.ref_pos, _NED, "m", command_name="reference"),
        _tracking_fig(cv, *titles["velocity"], d.t, d.vel, d.ref_vel, ("v_north", "v_east", "v_down"), "m/s",
                      command_name="reference"),
        _tracking_fig(cv, *titles["quaternion"], d.t, d.q, d.q_com, _QUAT, "-"),
        _tracking_fig(cv, *titles["rates"], d.t, d.omega, d.omega_com, _RATES, "rad/s"),
        _components_fig(cv, *titles["torque"], d.t, d.moment_com, ("M_x", "M_y", "M_z"),
                        "commanded moment, body FRD (N m)"),
        _components_fig(cv, *titles["force"], d.t, d.force_com, ("F_north", "F_east", "F_down"),
                        "commanded force less gravity, NED (N)"),
        _motors_fig(cv, *titles["motors"], d, measured),
        _xi_fig(cv, *titles["xi"], d.t, d.xi),
    ])


def plot_case_b(trace: Trace, outdir, prefix: str = "case-b") -> list[Path]:
    """Figs. 11-19 of Case B (spiral with disturbances and sensor delays); returns the PNG paths."""
    cv = _Canvas(outdir, prefix)
    tag = "" if prefix == "case-b" else f" ({prefix})"
    titles = {
        "path": ("fig11-path-3d", f"Fig. 11. 3D position tracking in case B{tag}"),
        "position": ("fig12-position", f"Fig. 12. Position tracking in case B{tag}"),
        "velocity": ("fig13-velocity", f"Fig. 13. Velocity tracking in case B{tag}"),
        "quaternion": ("fig14-quaternion", f"Fig. 14. Quaternion tracking in case B{tag}"),
        "rates": ("fig15-rates", f"Fig. 15. Angular velocity tracking in case B{tag}"),
        "torque": ("fig16-torque", f"Fig. 16. Torque control in case B{tag}"),
        "force": ("fig17-force", f"Fig. 17. Force control in case B{tag}"),
        "motors": ("fig18-motors", f"Fig. 18. Actuator speed control in case B{tag}"),
        "xi": ("fig19-xi", f"Fig. 19. Attitude tracking error in case B{tag}"),
    }
    return _position_set(cv, _prepare(trace), titles)


def _error(actual, command):
    if actual is None or command is None:
        return None
    return actual - command


def _compare_fig(cv: _Canvas, stem, title, new, old, labels, unit):
    """Tracking errors of both structures, one component per axis: new solid, old dotted."""
    (t_new, e_new), (t_old, e_old) = new, old
    if e_new is None and e_old is None:
        return None
    fig, axes = cv.figure(title, len(labels))
    for i, ax in enumerate(axes):
        if e_new is not None:
            ax.plot(t_new, e_new[:, i], color="C0", lw=1.3, label=f"{labels[i]}_new")
        if e_old is not None:
            ax.plot(t_old, e_old[:, i], color="C3", lw=1.5, ls=":", label=f"{labels[i]}_old")
        _style(ax, f"e_{labels[i]} ({unit})", "t (s)" if i == len(axes) - 1 else None)
    return cv.save(fig, stem)


def plot_case_c(improved_trace: Trace, traditional_trace: Trace, outdir) -> list[Path]:
    """Figs. 20-23 of Case C: tracking errors (true - commanded) of the improved and traditional structures."""
    cv = _Canvas(outdir)
    n, o = _prepare(improved_trace), _prepare(traditional_trace)

    def pair(actual: str, command: str):
        return ((n.t, _error(getattr(n, actual), getattr(n, command))),
                (o.t, _error(getattr(o, actual), getattr(o, command))))

    return _done([
        _compare_fig(cv, "fig20-position-error", "Fig. 20. Position tracking error in case C",
                     *pair("pos", "ref_pos"), _NED, "m"),
        _compare_fig(cv, "fig21-velocity-error", "Fig. 21. Velocity tracking error in case C",
                     *pair("vel", "ref_vel"), ("v_north", "v_east", "v_down"), "m/s"),
        _compare_fig(cv, "fig22-quaternion-error", "Fig. 22. Quaternion tracking error in case C",
                     *pair("q", "q_com"), _QUAT, "-"),
        _compare_fig(cv, "fig23-rates-error", "Fig. 23. Angular velocity tracking error in case C",
                     *pair("omega", "omega_com"), _RATES, "rad/s"),
    ])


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
    cv = _Canvas(outdir)
    return _position_set(cv, _prepare(trace), _FLIGHT_TITLES, _measured(measured_rpm))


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
        return _break_wraps_deg(np.degrees(a)) if degrees else a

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
    d = _prepare(trace)
    cv = _Canvas(outdir)
    fig = cv.Figure(figsize=_SUMMARY_SIZE_IN, dpi=_DPI, layout="constrained")
    fig.suptitle(f"{title}  (dashed: commanded / reference)", fontsize=13)
    grid = fig.add_gridspec(2, 4, width_ratios=[1.15, 1, 1, 0.75])

    ax = fig.add_subplot(grid[0, 0], projection="3d")
    if d.pos is None and d.ref_pos is None:
        _no_data(ax, "position")
    else:
        _path_axes(ax, d)
    ax.set_title("path (east-north-up)", fontsize=10)

    panels = (
        (grid[0, 1], "position NED (m)", d.pos, d.ref_pos, _NED, False),
        (grid[0, 2], "velocity NED (m/s)", d.vel, d.ref_vel, _NED, False),
        (grid[1, 0], "attitude (deg)", d.euler, d.euler_com, _EULER, True),
        (grid[1, 1], "body rates (rad/s)", d.omega, d.omega_com, _RATES, False),
    )
    for spec, what, actual, command, labels, degrees in panels:
        ax = fig.add_subplot(spec)
        ax.set_title(what, fontsize=10)
        if actual is None and command is None:
            _no_data(ax, what.split(" ")[0])
            continue
        _overlay(ax, d.t, actual, command, labels, degrees)
        _style(ax, what)

    ax = fig.add_subplot(grid[1, 2])
    ax.set_title("motor speeds (rad/s)", fontsize=10)
    measured = _measured(measured_rpm)
    if d.cmd is None and d.rotor is None and measured is None:
        _no_data(ax, "motor")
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
        _style(ax, "Omega (rad/s)")

    ax = fig.add_subplot(grid[:, 3])
    ax.axis("off")
    text = "\n".join(_format_metrics(metrics)) or "(no metrics)"
    ax.text(0.0, 1.0, text, va="top", ha="left", family="monospace", fontsize=9, transform=ax.transAxes,
            bbox={"boxstyle": "round", "facecolor": "0.96", "edgecolor": "0.6"})
    return cv.save(fig, "summary")


def plot_case(case: str, runs: dict, outdir) -> list[Path]:
    """The paper's figures of case "A", "B" or "C" from its runs (``fcstack.sim.cases.run_case``)."""
    if case == "A":
        return plot_case_a(runs["quaternion"].trace, runs["euler"].trace, outdir)
    if case == "B":
        return plot_case_b(runs["B"].trace, outdir)
    return plot_case_c(runs["improved"].trace, runs["traditional"].trace, outdir)
