"""Which scenario ``fcstack sitl`` serves without ``--scenario``: the ground in real time (a vehicle waiting
for an operator), hover in lockstep (the scripted, repeatable flights keep their airborne start)."""

from __future__ import annotations

from fcstack.app.sitl import SitlOptions, default_scenario
from fcstack.config import load_scenario


def test_real_time_waits_on_the_ground_lockstep_hovers_and_a_given_scenario_wins():
    assert default_scenario(SitlOptions()) == "ground"
    assert default_scenario(SitlOptions(lockstep=True)) == "hover"
    assert default_scenario(SitlOptions(scenario="case-b")) == "case-b"
    assert default_scenario(SitlOptions(lockstep=True, scenario="ground")) == "ground"
    ground, hover = load_scenario("ground"), load_scenario("hover")
    assert ground.ground is not None and ground.endless and ground.init_motors == "zero"
    assert ground.geodetic_origin == (47.397742, 8.545594, 488.0)
    assert hover.ground is None and not hover.endless and hover.init_motors == "hover"
