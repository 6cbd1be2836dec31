"""The README's parameter table is the code's."""

from pathlib import Path

from fcstack.config import load_gains, load_vehicle
from fcstack.vehicle.params import PARAMS, AutopilotSettings, markdown_table

README = Path(__file__).resolve().parents[2] / "README.md"


def test_the_readme_parameter_table_matches_the_code():
    vehicle = load_vehicle()
    expected = markdown_table(load_gains(), AutopilotSettings.for_vehicle(vehicle), vehicle)
    lines = README.read_text().splitlines()
    start = lines.index(expected[0])
    assert lines[start:start + len(expected)] == expected
    assert len(expected) == len(PARAMS) + 2
    after = lines[start + len(expected)] if start + len(expected) < len(lines) else ""
    assert not after.startswith("|"), "the README table has rows the code does not"
