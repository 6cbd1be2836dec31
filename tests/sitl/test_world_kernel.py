"""The SITL world's compiled period (numba, ``fcstack[fast]``) is the Python plant's, to the bit."""

from __future__ import annotations

import os
from dataclasses import replace

import pytest

from fcstack.config import load_scenario, load_vehicle
from fcstack.core.params import Pulse
from sitl import batch_kernel
from sitl.world import World


@pytest.fixture(scope="module", autouse=True)
def compiled():
    if not batch_kernel.AVAILABLE:
        if os.environ.get("CI"):
            pytest.fail("CI installs the test extra, numba included: the compiled world must be tested")
        pytest.skip("numba not installed (pip install 'fcstack[fast]')")


@pytest.mark.parametrize("scenario", ["case-b", "case-a", "hover"])
def test_the_compiled_period_gives_the_same_states_and_samples_as_the_python_plant(scenario):
    vehicle, sc = load_vehicle(), load_scenario(scenario)
    fast, slow = World(vehicle, sc), World(vehicle, sc)
    slow._kernel = None  # the Python RK4 loop
    assert fast._kernel is not None
    h = vehicle.hover_omega_rad_s
    # The commands wobble, saturate at 0 and at the limit (Case B's pulses, at 20 s and 60 s, are the next test's).
    for i in range(2000):
        wobble = (i % 11) - 5
        cmd = (h * (1 + 0.02 * wobble), 0.0 if i % 97 == 0 else h, vehicle.omega_max_rad_s if i % 89 == 0 else h,
               h * (1 - 0.01 * wobble))
        fast.advance(cmd)
        slow.advance(cmd)
        assert fast._x == slow._x, i
        assert fast.sample() == slow.sample(), i


def test_a_world_with_a_ground_keeps_the_python_contact_model():
    assert World(load_vehicle(), load_scenario("ground"))._kernel is None


@pytest.mark.parametrize("compiled_period", [True, False])
def test_periods_without_a_pulse_skip_it_and_keep_every_bit(compiled_period, monkeypatch):
    """A period no pulse reaches adds zeros instead of asking each substep: the same states as asking
    every substep, with pulses that start and end between substeps and in the middle of a period."""
    vehicle, sc = load_vehicle(), load_scenario("case-b")
    sc = replace(sc, pulses=(Pulse("force_earth", (5.0, -2.0, 1.0), 0.1013, 0.0217),
                             Pulse("moment_body", (0.5, 0.1, -0.2), 0.2029, 0.0003),
                             Pulse("force_earth", (0.0, 3.0, 0.0), 0.3, 0.004)))
    gated, asked, plain = World(vehicle, sc), World(vehicle, sc), World(vehicle, replace(sc, pulses=()))
    if not compiled_period:
        gated._kernel = asked._kernel = plain._kernel = None
    monkeypatch.setattr(asked, "_pulse_live", lambda t0: True)
    h = vehicle.hover_omega_rad_s
    skipped = 0
    for i in range(150):  # 0.6 s: through all three pulses and past them
        skipped += not gated._pulse_live(gated.t_s)
        gated.advance((h, h, h, h))
        asked.advance((h, h, h, h))
        plain.advance((h, h, h, h))
        assert gated._x == asked._x, i
    assert skipped > 100  # most periods have no pulse
    assert gated._x != plain._x  # the pulses acted
