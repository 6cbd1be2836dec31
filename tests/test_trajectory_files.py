"""Trajectory files: waypoints (smooth legs, speed limit) and CSV samples, and their bad-input errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fcstack.config import ConfigError, load_trajectory
from fcstack.trajectory import make_reference

DOCS = Path(__file__).resolve().parents[1] / "docs" / "trajectories"


def test_the_documented_examples_load_and_fly_their_points():
    square = make_reference(load_trajectory(str(DOCS / "square.toml")))
    ts = np.arange(0.0, 60.0, 0.004)
    refs = [square(t) for t in ts]
    speeds = [math.hypot(*r.vel_ned_m_s) for r in refs]
    assert max(speeds) <= 2.0 + 1e-9 and max(speeds) > 1.99
    assert refs[-1].pos_ned_m == (0.0, 0.0, -5.0) and refs[-1].vel_ned_m_s == (0.0, 0.0, 0.0)
    lows = [r.pos_ned_m[2] for r in refs]
    assert min(lows) >= -5.0 - 1e-12  # no overshoot past the corners
    eight = make_reference(load_trajectory(str(DOCS / "eight.csv")))
    assert eight(0.0).pos_ned_m == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert eight(30.0).pos_ned_m == pytest.approx((4 * math.sin(math.pi * 1.5), 2 * math.sin(math.pi * 3), -3.0),
                                                  abs=1e-6)


def test_waypoint_legs_are_continuous_to_the_jerk_and_derivatives_agree():
    ref = make_reference(load_trajectory(str(DOCS / "square.toml")))
    h = 1e-5
    for t in (1.0, 3.3, 7.75, 12.0, 20.5):
        r, a, b = ref(t), ref(t - h), ref(t + h)
        for k in range(3):
            assert (b.pos_ned_m[k] - a.pos_ned_m[k]) / (2 * h) == pytest.approx(r.vel_ned_m_s[k], abs=1e-6)
            assert (b.vel_ned_m_s[k] - a.vel_ned_m_s[k]) / (2 * h) == pytest.approx(r.acc_ned_m_s2[k], abs=1e-5)
            assert (b.acc_ned_m_s2[k] - a.acc_ned_m_s2[k]) / (2 * h) == pytest.approx(r.jerk_ned_m_s3[k], abs=1e-4)


@pytest.mark.parametrize(("text", "match"), [
    ("t_s,x_m,y_m,z_m\n0,0,0,0\n", "at least two samples"),
    ("t,x,y,z\n0,0,0,0\n1,1,1,1\n", "header must start"),
    ("t_s,x_m,y_m,z_m\n0,0,0,0\n0,1,1,1\n", "line 3: time must start at 0 and increase"),
    ("t_s,x_m,y_m,z_m\n0,0,0,0\n1,nan,1,1\n", "line 3: values must be finite"),
    ("t_s,x_m,y_m,z_m\n0,0,0,0\n1,1e30,1,1\n", "line 3: pos_ned_m beyond"),
    ("t_s,x_m,y_m,z_m,ax_m_s2\n0,0,0,0,0\n1,1,1,1,1\n", "after z_m the columns must be"),
    ("t_s,x_m,y_m,z_m\n0,0,0,0\n1,1,1\n", "line 3: 3 values for 4 columns"),
])
def test_a_bad_csv_is_one_line_naming_the_file_and_line(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match) as e:
        load_trajectory(str(p))
    assert str(p) in str(e.value) and "\n" not in str(e.value)


def test_bad_waypoints_are_refused(tmp_path):
    p = tmp_path / "w.toml"
    p.write_text('[trajectory]\nkind = "waypoints"\npoints_ned_m = [[0.0, 0.0, 0.0]]\n')
    with pytest.raises(ConfigError, match="trajectory.points_ned_m: expected a list of 2 to 1000 points"):
        load_trajectory(str(p))
    p.write_text('[trajectory]\nkind = "waypoints"\npoints_ned_m = [[0, 0, 0], [1e30, 0, 0]]\n')
    with pytest.raises(ConfigError, match="within"):
        load_trajectory(str(p))
