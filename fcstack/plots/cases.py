"""The paper's simulation figures: Case A (Figs. 4-9), Case B (Figs. 11-19), Case C (Figs. 20-23)."""

from __future__ import annotations

from pathlib import Path

from fcstack.plots.data import NED_AXES, QUAT_AXES, RATE_AXES, FigureData, prepare_trace
from fcstack.plots.draw import (
    Canvas,
    components_fig,
    euler_fig,
    motors_fig,
    path_fig,
    style_axes,
    tracking_fig,
    written_paths,
    xi_fig,
)
from fcstack.sim.trace import Trace

# --- the paper's simulation cases ----------------------------------------------------------------------


def plot_case_a(quat_trace: Trace, euler_trace: Trace, outdir) -> list[Path]:
    """Figs. 4-9 of Case A (attitude only, pitch near 90 deg); returns the PNG paths written."""
    cv = Canvas(outdir)
    e = prepare_trace(euler_trace)
    d = prepare_trace(quat_trace)
    return written_paths([
        euler_fig(cv, "fig04-euler-failed", "Fig. 4. Failed Euler angle tracking (Euler-angle controller)", e),
        tracking_fig(cv, "fig05-quaternion", "Fig. 5. Quaternion tracking in case A", d.t, d.q, d.q_com,
                      QUAT_AXES, "-"),
        euler_fig(cv, "fig06-euler", "Fig. 6. Euler angle tracking in case A", d),
        tracking_fig(cv, "fig07-rates", "Fig. 7. Angular velocity tracking in case A", d.t, d.omega,
                      d.omega_com, RATE_AXES, "rad/s"),
        motors_fig(cv, "fig08-motors", "Fig. 8. Actuator speed control in case A", d),
        xi_fig(cv, "fig09-xi", "Fig. 9. Attitude tracking error in case A", d.t, d.xi),
    ])


def position_figures(cv: Canvas, d: FigureData, titles: dict, measured=None) -> list[Path]:
    """The position-mode set: path, position, velocity, quaternion, rates, torque, force, motors, xi."""
    return written_paths([
        path_fig(cv, titles["path"][0], titles["path"][1], d),
        tracking_fig(cv, *titles["position"], d.t, d.pos, d.ref_pos, NED_AXES, "m", command_name="reference"),
        tracking_fig(cv, *titles["velocity"], d.t, d.vel, d.ref_vel, ("v_north", "v_east", "v_down"), "m/s",
                      command_name="reference"),
        tracking_fig(cv, *titles["quaternion"], d.t, d.q, d.q_com, QUAT_AXES, "-"),
        tracking_fig(cv, *titles["rates"], d.t, d.omega, d.omega_com, RATE_AXES, "rad/s"),
        components_fig(cv, *titles["torque"], d.t, d.moment_com, ("M_x", "M_y", "M_z"),
                        "commanded moment, body FRD (N m)"),
        components_fig(cv, *titles["force"], d.t, d.force_com, ("F_north", "F_east", "F_down"),
                        "commanded force less gravity, NED (N)"),
        motors_fig(cv, *titles["motors"], d, measured),
        xi_fig(cv, *titles["xi"], d.t, d.xi),
    ])


def plot_case_b(trace: Trace, outdir, prefix: str = "case-b") -> list[Path]:
    """Figs. 11-19 of Case B (spiral with disturbances and sensor delays); returns the PNG paths."""
    cv = Canvas(outdir, prefix)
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
    return position_figures(cv, prepare_trace(trace), titles)


def _error(actual, command):
    if actual is None or command is None:
        return None
    return actual - command


def _compare_fig(cv: Canvas, stem, title, new, old, labels, unit):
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
        style_axes(ax, f"e_{labels[i]} ({unit})", "t (s)" if i == len(axes) - 1 else None)
    return cv.save(fig, stem)


def plot_case_c(improved_trace: Trace, traditional_trace: Trace, outdir) -> list[Path]:
    """Figs. 20-23 of Case C: tracking errors (true - commanded) of the improved and traditional structures."""
    cv = Canvas(outdir)
    n, o = prepare_trace(improved_trace), prepare_trace(traditional_trace)

    def pair(actual: str, command: str):
        return ((n.t, _error(getattr(n, actual), getattr(n, command))),
                (o.t, _error(getattr(o, actual), getattr(o, command))))

    return written_paths([
        _compare_fig(cv, "fig20-position-error", "Fig. 20. Position tracking error in case C",
                     *pair("pos", "ref_pos"), NED_AXES, "m"),
        _compare_fig(cv, "fig21-velocity-error", "Fig. 21. Velocity tracking error in case C",
                     *pair("vel", "ref_vel"), ("v_north", "v_east", "v_down"), "m/s"),
        _compare_fig(cv, "fig22-quaternion-error", "Fig. 22. Quaternion tracking error in case C",
                     *pair("q", "q_com"), QUAT_AXES, "-"),
        _compare_fig(cv, "fig23-rates-error", "Fig. 23. Angular velocity tracking error in case C",
                     *pair("omega", "omega_com"), RATE_AXES, "rad/s"),
    ])


def plot_case(case: str, runs: dict, outdir) -> list[Path]:
    """The paper's figures of case "A", "B" or "C" from its runs (``fcstack.sim.cases.run_case``)."""
    if case == "A":
        return plot_case_a(runs["quaternion"].trace, runs["euler"].trace, outdir)
    if case == "B":
        return plot_case_b(runs["B"].trace, outdir)
    return plot_case_c(runs["improved"].trace, runs["traditional"].trace, outdir)
