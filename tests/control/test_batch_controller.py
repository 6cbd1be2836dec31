"""The vectorized TLC cascade against the scalar controller, lane by lane, on the same samples."""

from __future__ import annotations

import numpy as np
import pytest

from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.batch import BatchTlc, allocate
from fcstack.control.motors import MotorAllocation
from fcstack.control.tlc import TlcController
from fcstack.core.types import NavSample
from fcstack.trajectory import make_reference


@pytest.mark.parametrize("structure,gains", [("improved", "paper"), ("traditional", "paper"),
                                             ("improved", "tracking"), ("traditional", "tracking")])
def test_batch_controller_matches_scalar_on_perturbed_samples(structure, gains):
    v, g, sc = load_vehicle(), load_gains(gains), load_scenario("case-b")
    ref = make_reference(sc.trajectory)
    b, rng = 6, np.random.default_rng(5)
    batch = BatchTlc([v] * b, g, sc.control_hz, structure)
    scalars = [TlcController(v, g, sc.control_hz, structure=structure) for _ in range(b)]
    for k in range(600):
        t = k * 4 / 1000.0
        r = ref(t)
        pos = np.reshape(r.pos_ned_m, (3, 1)) + rng.normal(0.0, 0.3, (3, b))
        vel = np.reshape(r.vel_ned_m_s, (3, 1)) + rng.normal(0.0, 0.2, (3, b))
        q = np.array([1.0, 0.0, 0.0, 0.0]).reshape(4, 1) + rng.normal(0.0, 0.05, (4, b))
        q /= np.sqrt((q * q).sum(axis=0))
        w = rng.normal(0.0, 0.3, (3, b))
        got = batch.step((pos, vel, q, w), r, t)
        for i, c in enumerate(scalars):
            nav = NavSample(k * 4, tuple(pos[:, i]), tuple(vel[:, i]), tuple(q[:, i]), tuple(w[:, i]))
            assert list(got[:, i]) == list(c.step(nav, r, t)), (k, i)
            assert list(batch.q_com[:, i]) == list(c.q_com)
            assert bool(batch.saturated[i]) == c.motors.saturated


def test_batch_allocation_matches_scalar_inside_and_beyond_the_limits():
    v = load_vehicle()
    rng = np.random.default_rng(9)
    n = 4000
    m_com = rng.normal(0.0, 1.0, (3, n)) * np.array([[2.0], [2.0], [0.2]])
    m_com[:, :10] = np.nan
    m_com[2, 10:40] = 0.0  # no yaw demand: the yaw level is never cut
    m_com[:2, 40:60] = 0.0
    thrust = rng.uniform(-5.0, 120.0, n)
    w = rng.normal(0.0, 2.0, (3, n))
    rotor = rng.uniform(0.0, 1000.0, (4, n))
    ctrl = BatchTlc([v], load_gains(), 250)
    got, cut = allocate(m_com, thrust, w, rotor, tuple(np.broadcast_to(x, (n,)) for x in ctrl.motor))
    sat = cut.any(axis=0)
    assert cut.any(axis=1).all() and not sat.all()
    for i in range(n):
        ma = MotorAllocation(v)
        want = ma.allocate(tuple(m_com[:, i]), float(thrust[i]), tuple(w[:, i]), tuple(rotor[:, i]))
        assert list(got[:, i]) == list(want), i
        assert bool(sat[i]) == ma.saturated
        assert list(cut[:, i]) == list(ma.cut), i
