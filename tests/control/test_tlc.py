"""The whole cascade: hover trim out of a hover state, argument checks, integrators held while saturated."""

from __future__ import annotations

import pytest

from fcstack.config import load_gains, load_vehicle
from fcstack.control.tlc import TlcController
from fcstack.core.types import NavSample, Reference

VEHICLE = load_vehicle()
GAINS = load_gains()
LEVEL = NavSample(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@pytest.mark.parametrize("structure", ["improved", "traditional"])
@pytest.mark.parametrize("law", ["quaternion", "euler"])
def test_hover_state_gives_hover_trim(structure, law):
    """Both attitude laws are accepted in position mode, so both must fly it."""
    ctrl = TlcController(VEHICLE, GAINS, 250, "position", law, structure)
    for k in range(50):
        cmd = ctrl.step(LEVEL, Reference(yaw_rad=0.0), k / 250)
        assert cmd == pytest.approx((VEHICLE.hover_omega_rad_s,) * 4, rel=1e-12)
    assert ctrl.thrust_n == pytest.approx(VEHICLE.mass_kg * VEHICLE.gravity_m_s2, rel=1e-15)
    assert not ctrl.motors.saturated


def test_attitude_mode_holds_level_with_the_commanded_thrust():
    ctrl = TlcController(VEHICLE, GAINS, 250, "attitude")
    cmd = ctrl.step(LEVEL, Reference(euler_rad=(0.0, 0.0, 0.0), thrust_n=20.0), 0.0)
    assert cmd == pytest.approx((((20.0 / (4 * VEHICLE.kt)) ** 0.5),) * 4, rel=1e-12)


def test_bad_arguments():
    for kwargs in ({"mode": "rate"}, {"attitude_law": "dcm"}, {"structure": "better"}):
        with pytest.raises(ValueError):
            TlcController(VEHICLE, GAINS, 250, **kwargs)


def test_integrators_hold_while_a_motor_saturates():
    ctrl = TlcController(VEHICLE, GAINS, 250, "attitude")
    # rolled 60 deg and spinning, with the thrust near the rotors' limit: no room for the roll moment
    far = NavSample(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.8660254037844387, 0.5, 0.0, 0.0), (6.0, 0.0, 0.0))
    ref = Reference(euler_rad=(0.0, 0.0, 0.0), thrust_n=100.0)
    ctrl.step(far, ref, 0.0)
    assert ctrl.motors.saturated
    before = (list(ctrl.att_outer.integ), list(ctrl.att_inner.integ))
    ctrl.step(far, ref, 0.004)
    assert (ctrl.att_outer.integ, ctrl.att_inner.integ) == before
    tel = ctrl.telemetry()
    assert tel["saturated"] and len(tel["motor_cmd_rad_s"]) == 4
