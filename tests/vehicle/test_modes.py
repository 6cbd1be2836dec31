"""The mode table: reachability, the fall-backs, the custom-mode numbers MAVSDK decodes as PX4's."""

from pymavlink.dialects.v20 import common as mavlink

from fcstack.vehicle.modes import (
    AIRBORNE_MODES,
    ARMED_MODES,
    CUSTOM_MODE,
    TRANSITIONS,
    Event,
    Mode,
    base_mode,
    requested_event,
    split_custom_mode,
)


def test_every_mode_is_reachable_from_disarmed():
    seen, todo = {Mode.DISARMED}, [Mode.DISARMED]
    while todo:
        m = todo.pop()
        for (src, _), dst in TRANSITIONS.items():
            if src is m and dst not in seen:
                seen.add(dst)
                todo.append(dst)
    assert seen == set(Mode)


def test_every_armed_mode_disarms_and_every_airborne_one_holds_and_lands():
    for m in ARMED_MODES:
        assert TRANSITIONS[(m, Event.DISARM)] is Mode.DISARMED
    for m in AIRBORNE_MODES:
        assert TRANSITIONS[(m, Event.HOLD)] is Mode.HOLD
        assert TRANSITIONS[(m, Event.LAND)] is Mode.LAND
    # nothing takes off or flies a mission while disarmed: arming comes first
    for e in (Event.TAKEOFF, Event.MISSION, Event.OFFBOARD, Event.LAND, Event.RTL):
        assert (Mode.DISARMED, e) not in TRANSITIONS


def test_custom_modes_use_px4_main_and_sub_mode_bytes():
    assert split_custom_mode(CUSTOM_MODE[Mode.HOLD]) == (4, 3)
    assert split_custom_mode(CUSTOM_MODE[Mode.TAKEOFF]) == (4, 2)
    assert split_custom_mode(CUSTOM_MODE[Mode.MISSION]) == (4, 4)
    assert split_custom_mode(CUSTOM_MODE[Mode.LAND]) == (4, 6)
    assert split_custom_mode(CUSTOM_MODE[Mode.OFFBOARD]) == (6, 0)
    assert split_custom_mode(CUSTOM_MODE[Mode.SCRIPTED]) == (4, 100)
    assert CUSTOM_MODE[Mode.HOLD] == 4 << 16 | 3 << 24
    for mode in (Mode.HOLD, Mode.TAKEOFF, Mode.MISSION, Mode.LAND, Mode.OFFBOARD):
        assert requested_event(CUSTOM_MODE[mode]).value == mode.value
    assert requested_event(CUSTOM_MODE[Mode.SCRIPTED]) is None  # the operator cannot start a script


def test_base_mode_flags():
    assert base_mode(Mode.DISARMED) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not base_mode(Mode.DISARMED) & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert base_mode(Mode.GROUND) & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert base_mode(Mode.MISSION) & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
