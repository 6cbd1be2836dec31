"""The vectorized world (plant, pulses, delays, noise) against the scalar one, vehicle by vehicle."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fcstack.config import load_scenario, load_vehicle
from fcstack.core.params import Noise, Pulse
from sitl.batch import BatchPlant, BatchWorld, NormalStream
from sitl.plant import Plant
from sitl.world import World, initial_state


def dispersed(n: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    v0, s0 = load_vehicle(), load_scenario("case-b")
    vehicles, scenarios = [], []
    for _ in range(n):
        f = rng.uniform(0.8, 1.2, 6)
        vehicles.append(replace(v0, mass_kg=v0.mass_kg * f[0], jxx=v0.jxx * f[1], jyy=v0.jyy * f[2],
                                jzz=v0.jzz * f[3], motor_wn_rad_s=v0.motor_wn_rad_s * f[4], cdv=v0.cdv * f[5]))
        pulses = (Pulse("force_earth", tuple(rng.uniform(-5, 5, 3)), 0.3 + 0.4 * rng.random(), 0.5),
                  Pulse("moment_body", tuple(rng.uniform(-0.5, 0.5, 3)), 0.5 + 0.4 * rng.random(), 0.3))
        scenarios.append(replace(s0, pulses=pulses, delay_attitude_s=0.1 * rng.uniform(0.5, 1.5),
                                 delay_rate_s=0.02 * rng.uniform(0.5, 1.5),
                                 noise=Noise(enabled=True, horizontal_m=2.0 * rng.uniform(0.5, 1.5))))
    return vehicles, scenarios


def test_batch_world_matches_scalar_worlds_bit_for_bit():
    n, steps = 5, 400
    vehicles, scenarios = dispersed(n)
    seeds = [np.random.SeedSequence(11, spawn_key=(i,)) for i in range(n)]
    batch = BatchWorld(vehicles, scenarios, seeds)
    worlds = [World(v, s, nav_rng=NormalStream(seeds[i])) for i, (v, s) in enumerate(zip(vehicles, scenarios))]
    moving = np.ones(n, bool)
    for k in range(steps):
        cmd = np.array([[w.plant.v.hover_omega_rad_s * (1.0 + 0.02 * np.sin(0.05 * k + j)) for w in worlds]
                        for j in range(4)])
        got = batch.sample()
        for i, w in enumerate(worlds):
            s = w.sample()
            want = (*s.pos_ned_m, *s.vel_ned_m_s, *s.q_body_to_ned, *s.omega_body_rad_s)
            assert list(np.concatenate([g[:, i] for g in got])) == list(want), (k, i)
            assert list(batch.x[:, i]) == w.state.to_array(), (k, i)
            w.advance(tuple(cmd[:, i]))
        batch.advance(cmd, moving)


def test_a_frozen_vehicle_keeps_its_state_and_the_others_move_on():
    vehicles, scenarios = dispersed(3)
    batch = BatchWorld(vehicles, scenarios, [np.random.SeedSequence(1, spawn_key=(i,)) for i in range(3)])
    alone = BatchWorld(vehicles[:1], scenarios[:1], [np.random.SeedSequence(1, spawn_key=(0,))])
    cmd = np.full((4, 3), 400.0)
    cmd[:, 1] = np.nan  # a vehicle gone bad
    x1 = batch.x[:, 1].copy()
    for _ in range(50):
        batch.advance(cmd, np.array([True, False, True]))
        alone.advance(cmd[:, :1], np.array([True]))
    assert list(batch.x[:, 1]) == list(x1)
    assert list(batch.x[:, 0]) == list(alone.x[:, 0])
    assert np.isfinite(batch.x).all()


def test_batch_plant_matches_the_scalar_plant_through_rotor_limits_and_cross_inertia():
    """Commands beyond omega_max and below zero drive the rotor limits of ``Plant.step_array``; one vehicle
    with J_xz != 0 takes the full-inertia branch for the whole batch. Bit for bit, step by step."""
    rng = np.random.default_rng(5)
    v0 = load_vehicle()
    vehicles = [replace(v0, mass_kg=v0.mass_kg * rng.uniform(0.8, 1.2), omega_max_rad_s=v0.omega_max_rad_s
                        * rng.uniform(0.9, 1.1), jxz=0.002 if i == 2 else 0.0) for i in range(4)]
    plant, scalars = BatchPlant(vehicles), [Plant(v) for v in vehicles]
    assert not plant.no_jxz
    x = np.array([initial_state(v, load_scenario("case-b")).to_array() for v in vehicles]).T.copy()
    xs = [x[:, i].tolist() for i in range(4)]
    f_ext, m_ext = rng.normal(size=(3, 4)), 0.1 * rng.normal(size=(3, 4))
    out = np.empty((2, 21, 4))
    hit_high = hit_low = False
    om = np.array([v.omega_max_rad_s for v in vehicles])
    for k in range(400):
        if k % 100 == 0:  # held long enough for the rotors to reach a limit
            cmd = om * rng.choice([-0.6, 0.5, 1.8], (4, 4))
        x = plant.step(x, cmd, 0.001, f_ext, m_ext, out=out[k % 2])
        for i, p in enumerate(scalars):
            xs[i] = p.step_array(xs[i], tuple(cmd[:, i]), 0.001, tuple(f_ext[:, i]), tuple(m_ext[:, i]))
            assert list(x[:, i]) == xs[i], (k, i)
        hit_low |= bool((x[13:17] == 0.0).any())
        hit_high |= bool((x[13:17] == plant.omega_max).any())
    assert hit_low and hit_high


def test_the_compiled_physics_gives_the_numpy_physics_doubles():
    """``sitl.batch_kernel`` (numba) against ``BatchPlant`` in numpy: pulses, rotor limits, a frozen lane."""
    pytest.importorskip("numba")
    vehicles, scenarios = dispersed(5, seed=8)
    seeds = [np.random.SeedSequence(4, spawn_key=(i,)) for i in range(5)]
    fast, ref = BatchWorld(vehicles, scenarios, seeds, compiled=True), BatchWorld(vehicles, scenarios, seeds, compiled=False)
    rng = np.random.default_rng(2)
    om = np.array([v.omega_max_rad_s for v in vehicles])
    moving = np.array([True, True, False, True, True])
    for k in range(300):  # 1.2 s: through both pulses of every vehicle
        if k % 60 == 0:
            cmd = om * rng.choice([-0.5, 0.45, 0.55, 1.7], (4, 5))
        fast.advance(cmd, moving)
        ref.advance(cmd, moving)
        assert np.array_equal(fast.x, ref.x), k
        assert np.array_equal(fast.sample_rows(), ref.sample_rows()), k
    assert (fast.x[13:17] == 0.0).any() and (fast.x[13:17] == om).any()
