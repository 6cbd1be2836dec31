"""The figure set: each function writes the expected PNGs from short in-process runs, and log-shaped
traces with missing fields plot what they have."""

from __future__ import annotations

import math
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fcstack import plots
from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.core.quat import euler_from_quat, quat_from_euler
from fcstack.core.types import MotorCommand
from fcstack.plots.data import prepare_trace
from fcstack.sim.metrics import case_b_metrics
from fcstack.sim.run import run_scenario
from fcstack.sim.trace import Trace

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

CASE_A = ["fig04-euler-failed.png", "fig05-quaternion.png", "fig06-euler.png", "fig07-rates.png",
          "fig08-motors.png", "fig09-xi.png"]
CASE_B = ["fig11-path-3d", "fig12-position", "fig13-velocity", "fig14-quaternion", "fig15-rates",
          "fig16-torque", "fig17-force", "fig18-motors", "fig19-xi"]
CASE_C = ["fig20-position-error.png", "fig21-velocity-error.png", "fig22-quaternion-error.png",
          "fig23-rates-error.png"]


@pytest.fixture(scope="module")
def runs():
    v, g = load_vehicle(), load_gains()
    b, a = load_scenario("case-b"), load_scenario("case-a")
    return {
        "b": run_scenario(v, g, b, duration_s=3.0),
        "b_old": run_scenario(v, g, b, structure="traditional", duration_s=3.0),
        "a": run_scenario(v, g, a, duration_s=2.0),
        "a_euler": run_scenario(v, g, a, attitude_law="euler", duration_s=2.0),
    }


def assert_pngs(paths, outdir: Path, names) -> None:
    assert [p.name for p in paths] == list(names)
    for p in paths:
        assert p.parent == outdir
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC, p.name
        assert len(data) > 10_000, (p.name, len(data))
        width, height = struct.unpack(">II", data[16:24])  # IHDR follows the magic
        assert width >= 600 and height >= 400, (p.name, width, height)
    assert sorted(f.name for f in outdir.iterdir()) == sorted(names)


def log_trace(tr: Trace) -> Trace:
    """What a flight log gives: only the navigated state and the motor commands, as MotorCommands."""
    return Trace(t=list(tr.t), pos=list(tr.pos), vel=list(tr.vel), q=list(tr.q), omega=list(tr.omega),
                 cmd=[MotorCommand(round(t * 1000), c) for t, c in zip(tr.t, tr.cmd)])


def test_case_a_figures(runs, tmp_path):
    paths = plots.plot_case_a(runs["a"].trace, runs["a_euler"].trace, tmp_path)
    assert_pngs(paths, tmp_path, CASE_A)


def test_case_b_figures_carry_the_prefix(runs, tmp_path):
    paths = plots.plot_case_b(runs["b"].trace, tmp_path)
    assert_pngs(paths, tmp_path, [f"case-b-{n}.png" for n in CASE_B])
    other = tmp_path / "clean"
    paths = plots.plot_case_b(runs["b"].trace, other, prefix="case-b-clean")
    assert_pngs(paths, other, [f"case-b-clean-{n}.png" for n in CASE_B])


def test_case_c_figures(runs, tmp_path):
    paths = plots.plot_case_c(runs["b"].trace, runs["b_old"].trace, tmp_path / "c")
    assert_pngs(paths, tmp_path / "c", CASE_C)


def test_flight_from_a_log_skips_what_it_lacks(runs, tmp_path):
    tr = log_trace(runs["b"].trace)
    rpm_t = tr.t[::10]
    measured = (rpm_t, [[500.0 + i] * len(rpm_t) for i in range(4)])
    paths = plots.plot_flight(tr, tmp_path, measured_rpm=measured)
    # no reference, commands or xi in the log: no torque, force or xi figures
    assert_pngs(paths, tmp_path, ["flight-path-3d.png", "flight-position.png", "flight-velocity.png",
                                  "flight-attitude.png", "flight-rates.png", "flight-motors.png"])


def test_flight_from_a_sim_trace_draws_every_panel(runs, tmp_path):
    paths = plots.plot_flight(runs["b"].trace, tmp_path)
    assert len(paths) == 9
    assert {p.name for p in paths} >= {"flight-torque.png", "flight-force.png", "flight-xi.png"}


def test_summary_png(runs, tmp_path):
    r = runs["b"]
    metrics = {"scenario": r.scenario, **case_b_metrics(r), "link": {"dropped": 0, "rejected": 2}}
    p = plots.summary_png(r.trace, tmp_path, "case B, 3 s", metrics)
    assert_pngs([p], tmp_path, ["summary.png"])
    # a bare log with holes (None samples, a field cut short) still gives a page
    tr = log_trace(r.trace)
    tr.omega[10] = None
    tr.pos[20] = (None, 1.0, 2.0)
    del tr.vel[100:]
    p = plots.summary_png(tr, tmp_path / "log", "log", {})
    assert_pngs([p], tmp_path / "log", ["summary.png"])


def test_bad_input_raises_plot_error(runs, tmp_path):
    tr = runs["b"].trace
    with pytest.raises(plots.PlotError, match="4 motor lists"):
        plots.plot_flight(tr, tmp_path, measured_rpm=([0.0, 1.0], [[1.0, 2.0]] * 3))
    with pytest.raises(plots.PlotError, match="motor 2: 1 speeds for 2 times"):
        plots.plot_flight(tr, tmp_path, measured_rpm=([0.0, 1.0], [[1.0, 2.0], [1.0], [1, 2], [1, 2]]))
    with pytest.raises(plots.PlotError, match="no samples"):
        plots.plot_case_b(Trace(), tmp_path)
    with pytest.raises(plots.PlotError, match="trace field pos"):
        plots.plot_flight(Trace(t=[0.0, 1.0], pos=[(0.0, 0.0, 0.0), (1.0, 2.0)]), tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(plots.PlotError, match="cannot create figure directory"):
        plots.plot_case_c(tr, tr, blocker / "sub")


def test_missing_matplotlib_names_the_extra(monkeypatch, tmp_path, runs):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # makes "import matplotlib" fail
    with pytest.raises(plots.PlotError, match=r"pip install 'fcstack\[plots\]'"):
        plots.plot_case_b(runs["b"].trace, tmp_path)


def test_importing_plots_does_not_import_matplotlib():
    code = "import sys, fcstack.plots, fcstack.sim; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).parents[1])
    assert out.stdout.strip() == "False"


def test_true_quaternion_drawn_in_the_commanded_hemisphere():
    q_com = [quat_from_euler(0.0, 0.0, y) for y in np.linspace(0.0, 2.0 * math.pi, 50)]
    # Shepperd-style commands keep a >= 0, so they jump sign at yaw 180 deg; the truth flips at random
    q_com = [q if q[0] >= 0 else tuple(-x for x in q) for q in q_com]
    q_true = [tuple(-x for x in q) if i % 3 == 0 else q for i, q in enumerate(q_com)]
    d = prepare_trace(Trace(t=list(range(50)), q=q_true, q_com=q_com))
    dots_in_time = np.einsum("ij,ij->i", d.q_com[1:], d.q_com[:-1])
    assert (dots_in_time > 0.9).all()
    assert np.allclose(d.q, d.q_com)
    assert np.allclose(d.xi, 0.0, atol=1e-12)


def test_euler_angles_match_the_scalar_helper_and_keep_pitch_past_90():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    ref = np.array([euler_from_quat(tuple(row)) for row in q])
    assert np.allclose(plots.euler_zyx(q), ref, atol=1e-12)
    # 100 deg pitch: euler_from_quat folds it to 80 deg with roll and yaw at 180
    pitch = math.radians(100.0)
    qq = np.array([quat_from_euler(0.0, pitch, 0.0)])
    assert math.isclose(euler_from_quat(tuple(qq[0]))[1], math.radians(80.0), abs_tol=1e-9)
    near = plots.euler_near(qq, np.array([[0.0, math.radians(95.0), 0.0]]))
    assert np.allclose(near, [[0.0, pitch, 0.0]], atol=1e-9)
