"""Figure data: trace fields as arrays, continuous quaternions, Euler angles on the readable branch."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fcstack.core.errors import InputError
from fcstack.sim.trace import Trace


class PlotError(InputError):
    """A figure cannot be drawn or written; the message is one line, fit to show a user."""


DPI = 110
SIZE_IN = (9.0, 6.5)
SUMMARY_SIZE_IN = (17.0, 8.5)
LEGEND_BEST_MAX_POINTS = 50_000
MAX_3D_POINTS = 4000  # mplot3d does not simplify paths; more points only cost time
_XYZ = ("x", "y", "z")
NED_AXES = ("north", "east", "down")
QUAT_AXES = ("a", "b", "c", "d")
RATE_AXES = ("p", "q", "r")
EULER_AXES = ("roll", "pitch", "yaw")


def figure_class():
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


def break_wraps_deg(x: np.ndarray) -> np.ndarray:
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
class FigureData:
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


def prepare_trace(trace: Trace) -> FigureData:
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
    return FigureData(t, f["pos"], f["vel"], q, f["omega"], f["rotor"], f["ref_pos"], f["ref_vel"], q_com,
                 f["omega_com"], f["cmd"], f["moment_com"], f["force_com"],
                 None if xi is None else xi[:, 0], euler, euler_com)


def _xi(q: np.ndarray, q_com: np.ndarray) -> np.ndarray:
    """Eq. 67 per row: 2 - 2 |cos(angle / 2)| of the rotation from q_com to q."""
    c = np.abs(np.einsum("ij,ij->i", q, q_com))
    return (2.0 - 2.0 * np.minimum(c, 1.0))[:, None]


def measured_arrays(measured_rpm) -> tuple[np.ndarray, np.ndarray] | None:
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


