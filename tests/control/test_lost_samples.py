"""Lost navigation samples: the controller steps by the real time between samples, not by their count."""

import math
import random

from fcstack.config import load_gains, load_scenario, load_vehicle
from fcstack.control.diff import Differentiator
from fcstack.control.tlc import TlcController
from fcstack.sim.run import f32, wire_sample
from fcstack.trajectory import make_reference
from sitl.world import World


def test_differentiator_over_a_gap_equals_stepping_through_it():
    a, b = Differentiator(1, 10.0, 0.7, 0.004), Differentiator(1, 10.0, 0.7, 0.004)
    a.start([0.0])
    b.start([0.0])
    for k in range(1, 4):
        a.step([0.1 * k])
    b.step([0.3], periods=3)  # a ramp is linear across the gap, so the two agree to round-off
    assert math.isclose(a.value[0], b.value[0], rel_tol=1e-12)
    assert math.isclose(a.step([0.4])[0], b.step([0.4])[0], rel_tol=1e-12)


def fly(drop_fraction: float, seconds: float = 40.0, seed: int = 1) -> float:
    vehicle, gains, sc = load_vehicle(), load_gains(), load_scenario("case-b-clean")
    world, ref, ctrl = World(vehicle, sc), make_reference(sc.trajectory), TlcController(vehicle, gains, 250)
    rng = random.Random(seed)
    cmd = (vehicle.hover_omega_rad_s,) * 4
    sq = n = 0
    for _ in range(round(seconds * 250)):
        t = world.t_s
        if t == 0.0 or rng.random() >= drop_fraction:  # a lost sample: the board holds the last command
            cmd = tuple(f32(c) for c in ctrl.step(wire_sample(world.sample()), ref(t), t))
        x = world.state
        sq += math.dist(x.pos_ned_m, ref(t).pos_ned_m) ** 2
        n += 1
        world.advance(cmd)
    return math.sqrt(sq / n)


def test_losing_one_sample_in_seven_barely_changes_tracking():
    clean, lossy = fly(0.0), fly(1 / 7)
    assert lossy < 1.1 * clean + 0.02, (clean, lossy)
