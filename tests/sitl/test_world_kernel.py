"""The SITL world's compiled period (numba, ``fcstack[fast]``) is the Python plant's, to the bit."""

from __future__ import annotations

import os

import pytest

from fcstack.config import load_scenario, load_vehicle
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
    # Case B's pulses fall inside these 8 s; the commands wobble, saturate at 0 and at the limit.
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
