"""The time series of one run, at the control rate: the shape every figure takes."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Trace:
    """Time series of one run, at the control rate (lists of tuples)."""

    t: list = field(default_factory=list)
    pos: list = field(default_factory=list)
    vel: list = field(default_factory=list)
    q: list = field(default_factory=list)
    omega: list = field(default_factory=list)
    rotor: list = field(default_factory=list)
    ref_pos: list = field(default_factory=list)
    ref_vel: list = field(default_factory=list)
    q_com: list = field(default_factory=list)
    omega_com: list = field(default_factory=list)
    cmd: list = field(default_factory=list)
    moment_com: list = field(default_factory=list)
    force_com: list = field(default_factory=list)
    xi: list = field(default_factory=list)
    euler_com: list = field(default_factory=list)
