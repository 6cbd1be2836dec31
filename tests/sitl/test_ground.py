"""Ground contact: the vehicle never sinks, rests, slides with Coulomb friction and stops, lifts off and
touches down as events, and contact never creates energy."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fcstack.config import ConfigError, load_scenario, load_vehicle
from fcstack.core.params import Ground
from fcstack.core.quat import euler_from_quat, quat_from_euler
from sitl.batch import BatchWorld
from sitl.ground import GroundContact
from sitl.plant import Plant
from sitl.world import World, initial_state

VEHICLE = load_vehicle()
MU = VEHICLE.contact.friction_coeff
M, G = VEHICLE.mass_kg, VEHICLE.gravity_m_s2
DT = 0.001  # the physics step
GROUND = load_scenario("ground")
OFF = (0.0, 0.0, 0.0, 0.0)
HOVER = VEHICLE.hover_omega_rad_s


def energy(x) -> float:
    """Translational + rotational kinetic energy + potential energy (NED: up is -z)."""
    v = VEHICLE
    p, q, r = x[10], x[11], x[12]
    rot = 0.5 * (v.jxx * p * p + v.jyy * q * q + v.jzz * r * r - 2.0 * v.jxz * p * r)
    return 0.5 * M * (x[3] ** 2 + x[4] ** 2 + x[5] ** 2) + rot - M * G * x[2]


def state(pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), euler=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0), rotors=OFF):
    return [*pos, *vel, *quat_from_euler(*euler), *omega, *rotors, 0.0, 0.0, 0.0, 0.0]


def run(contact: GroundContact, x, cmd, seconds: float, f_ext=(0.0, 0.0, 0.0)):
    """Physics steps; (states, events with their step index)."""
    xs, events = [list(x)], []
    for k in range(round(seconds / DT)):
        x = contact.step_array(x, cmd, DT, f_ext)
        xs.append(x)
        events += [(k, e) for e in contact.events]
    return xs, events


def ground(z: float = 0.0) -> GroundContact:
    return GroundContact(Plant(VEHICLE), z, MU)


def test_dropped_from_1_m_with_rotors_off_it_lands_once_comes_to_rest_and_energy_never_rises():
    c = ground()
    xs, events = run(c, state(pos=(0.0, 0.0, -1.0)), OFF, 1.5)
    e = [energy(x) for x in xs]
    assert all(b <= a + 1e-9 for a, b in zip(e, e[1:]))  # roundoff only
    assert all(x[2] <= 0.0 for x in xs)  # never below the ground
    assert [ev.kind for _, ev in events] == ["touchdown"]
    k, ev = events[0]
    # Free fall (drag 0.01 N s^2/m^2 takes 0.3 % of the speed): sqrt(2 g h) and sqrt(2 h / g).
    assert ev.speed_down_m_s == pytest.approx(math.sqrt(2 * G * 1.0), rel=5e-3)
    assert (k + ev.dt_s / DT) * DT == pytest.approx(math.sqrt(2 * 1.0 / G), rel=5e-3)
    end = xs[-1]
    assert end[2] == 0.0 and end[3:6] == [0.0, 0.0, 0.0] and end[10:13] == [0.0, 0.0, 0.0]
    assert e[-1] == pytest.approx(0.0, abs=1e-9)  # all of it gone: at rest on the ground
    assert xs[-1] == xs[-2]  # at rest: nothing changes from step to step


def test_a_tilted_spinning_sliding_drop_never_sinks_rests_level_with_its_heading_and_loses_energy():
    c = ground(-2.0)  # a ground 2 m above the origin
    x0 = state(pos=(0.0, 0.0, -2.5), vel=(3.0, -1.0, 0.5), euler=(0.3, -0.2, 1.0), omega=(1.0, -2.0, 0.5))
    xs, events = run(c, x0, OFF, 3.0)
    e = [energy(x) for x in xs]
    assert all(b <= a + 1e-9 for a, b in zip(e, e[1:]))
    assert all(x[2] <= -2.0 for x in xs)
    assert events[0][1].kind == "touchdown" and all(ev.kind == "touchdown" for _, ev in events)
    end = xs[-1]
    assert end[2] == -2.0 and end[3:6] == [0.0, 0.0, 0.0] and end[10:13] == [0.0, 0.0, 0.0]
    roll, pitch, yaw = euler_from_quat(tuple(end[6:10]))
    assert roll == pytest.approx(0.0, abs=1e-12) and pitch == pytest.approx(0.0, abs=1e-12)
    k = events[0][0]
    before, after = euler_from_quat(tuple(xs[k][6:10]))[2], euler_from_quat(tuple(xs[k + 1][6:10]))[2]
    assert after == pytest.approx(before, abs=5e-3)  # stands up on its gear, heading kept (1 ms of turning)
    assert yaw == pytest.approx(after, abs=1e-12)  # and kept while it slides to a stop


def test_a_slide_stops_where_coulomb_friction_says_and_never_turns_back():
    c = ground()
    v0 = (2.0, 1.0)
    speed = math.hypot(*v0)
    xs, events = run(c, state(vel=(*v0, 0.0)), OFF, 1.0)
    assert events == []  # on the ground all along: no touchdown, no lift-off
    stopped = next(k for k, x in enumerate(xs) if x[3] == 0.0 and x[4] == 0.0)
    dist = math.hypot(xs[-1][0], xs[-1][1])
    # Coulomb: v^2 / (2 mu g) and v / (mu g); drag adds 0.3 % of the deceleration at the start.
    assert dist == pytest.approx(speed ** 2 / (2 * MU * G), rel=5e-3)
    assert stopped * DT == pytest.approx(speed / (MU * G), abs=2 * DT)
    # Along the velocity: friction opposes it; only eq. 13's per-axis drag (v_x|v_x|, v_y|v_y|) bends the path.
    assert xs[-1][1] / xs[-1][0] == pytest.approx(0.5, rel=1e-3)
    e = [energy(x) for x in xs]
    assert all(b <= a + 1e-12 for a, b in zip(e, e[1:]))
    assert all(x[2] == 0.0 for x in xs)


@pytest.mark.parametrize("share", [0.9, 1.1])
def test_static_friction_holds_a_push_below_mu_n_and_a_stronger_one_slides_at_the_difference(share):
    c = ground()
    push = share * MU * M * G
    xs, _ = run(c, state(), OFF, 0.5, f_ext=(push, 0.0, 0.0))
    if share < 1.0:
        assert all(x[0:6] == [0.0] * 6 for x in xs)  # not a nanometre
    else:
        acc = (push - MU * M * G) / M  # drag is negligible at these speeds
        assert xs[-1][3] == pytest.approx(acc * 0.5, rel=1e-3)


def test_rotors_below_hover_with_uneven_speeds_leave_it_resting_level_and_still():
    c = ground()
    cmd = (0.9 * HOVER, 0.6 * HOVER, 0.9 * HOVER, 0.5 * HOVER)  # roll, pitch and yaw moments, thrust < weight
    xs, events = run(c, state(euler=(0.0, 0.0, 0.7)), cmd, 1.0)
    assert events == []
    q0 = xs[0][6:10]
    assert all(x[0:6] == [0.0] * 6 and x[6:10] == q0 and x[10:13] == [0.0] * 3 for x in xs)
    assert xs[-1][13] == pytest.approx(0.9 * HOVER, rel=1e-3)  # the motors still spin up


def test_it_lifts_off_above_hover_thrust_and_touches_down_again_when_the_rotors_stop():
    c = ground()
    xs, events = run(c, state(rotors=(HOVER,) * 4), (1.1 * HOVER,) * 4, 1.0)
    assert [ev.kind for _, ev in events] == ["liftoff"]
    assert xs[-1][2] < -0.05 and xs[-1][5] < 0.0  # climbing
    xs2, events2 = run(c, xs[-1], OFF, 3.0)
    assert [ev.kind for _, ev in events2] == ["touchdown"]
    assert xs2[-1][2] == 0.0 and xs2[-1][3:6] == [0.0] * 3


@settings(max_examples=30)
@given(z0=st.floats(-3.0, 0.0), vz=st.floats(-2.0, 4.0), vh=st.floats(-3.0, 3.0),
       roll=st.floats(-0.5, 0.5), pitch=st.floats(-0.5, 0.5), rotor=st.floats(0.0, 1.2))
def test_never_below_the_ground_and_without_thrust_never_gaining_energy(z0, vz, vh, roll, pitch, rotor):
    c = ground()
    cmd = (rotor * HOVER,) * 4
    x = state(pos=(0.0, 0.0, z0), vel=(vh, 0.0, vz), euler=(roll, pitch, 0.0), rotors=cmd)
    xs, _ = run(c, x, cmd, 0.6)
    assert all(x[2] <= 0.0 for x in xs)
    if rotor == 0.0:
        e = [energy(x) for x in xs]
        assert all(b <= a + 1e-9 for a, b in zip(e, e[1:]))


def test_the_ground_scenario_starts_at_rest_on_the_ground_and_stays_there_with_the_rotors_off():
    w = World(VEHICLE, GROUND)
    assert w.on_ground and w.state.pos_ned_m == (0.0, 0.0, 0.0) and w.rotor_rad_s == OFF
    x0 = w.state
    for _ in range(250):
        w.advance(OFF)
    assert w.state == x0 and w.contact_events == []


def test_the_world_reports_touchdowns_at_their_simulated_time():
    w = World(VEHICLE, replace(GROUND, init_pos_ned_m=(0.0, 0.0, -0.5)))
    assert not w.on_ground
    for _ in range(250):
        w.advance(OFF)
    assert [c.event.kind for c in w.contact_events] == ["touchdown"]
    assert w.contact_events[0].t_s == pytest.approx(math.sqrt(2 * 0.5 / G), rel=5e-3)
    assert w.on_ground


def test_a_ground_out_of_reach_changes_no_bit_of_an_airborne_flight():
    hover = load_scenario("hover")
    far = replace(hover, ground=Ground(z_ned_m=100.0))
    a, b = World(VEHICLE, hover), World(VEHICLE, far)
    assert a.contact is None and b.contact is not None
    cmd = (HOVER * 1.001, HOVER * 0.999, HOVER * 1.002, HOVER)
    for _ in range(100):
        a.advance(cmd)
        b.advance(cmd)
    assert a.state == b.state


def test_the_scenario_refuses_a_start_below_its_ground_and_an_endless_run_without_one(tmp_path):
    base = GROUND.source_text
    bad = tmp_path / "sunk.toml"
    bad.write_text(base.replace("[initial]", "[initial]\npos_ned_m = [0.0, 0.0, 0.5]"))
    with pytest.raises(ConfigError, match="initial.pos_ned_m: starts below the ground"):
        load_scenario(bad)
    endless = tmp_path / "endless.toml"
    endless.write_text(base.replace("[ground]\nz_ned_m = 0.0", ""))
    with pytest.raises(ConfigError, match="duration_s: inf"):
        load_scenario(endless)


def test_the_batch_world_refuses_ground_contact_rather_than_differ_from_the_scalar_one():
    with pytest.raises(ValueError, match="scalar world only"):
        BatchWorld([VEHICLE], [GROUND])
    assert initial_state(VEHICLE, GROUND).rotor_rad_s == OFF


def test_a_touchdown_under_full_thrust_and_the_lift_off_right_after_it_are_both_reported():
    c = ground()
    spin = (1.2 * HOVER,) * 4
    xs, events = run(c, state(pos=(0.0, 0.0, -0.0004), vel=(0.0, 0.0, 0.5), rotors=spin), spin, 0.05)
    assert [(k, ev.kind) for k, ev in events] == [(0, "touchdown"), (0, "liftoff")]
    a = G * (1.0 - 1.2 ** 2)  # thrust 1.44 times the weight: decelerating at 0.44 g
    t = (-0.5 + math.sqrt(0.25 + 2.0 * a * 0.0004)) / a  # 0.4 mm from 0.5 m/s down
    assert events[0][1].dt_s == pytest.approx(t, rel=1e-3)
    assert xs[-1][2] < 0.0 and xs[-1][5] < 0.0  # away again
