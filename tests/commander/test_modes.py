"""Mode tables: ArduCopter / ArduPlane numbers, loops closed, GPS needs, arming."""

import pytest

from mavpilot.commander.modes import ModeTable
from mavpilot.commander.status import NavMode

HELI = {"STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
        "CIRCLE": 7, "LAND": 9, "POSHOLD": 16, "SYSTEMID": 25}
WING = {"MANUAL": 0, "CIRCLE": 1, "STABILIZE": 2, "FBWA": 5, "FBWB": 6, "CRUISE": 7,
        "AUTO": 10, "RTL": 11, "LOITER": 12, "TAKEOFF": 13, "GUIDED": 15, "SYSTEMID": 9}


@pytest.mark.parametrize("kind, table", [("helicopter", HELI), ("fixed_wing", WING)])
def test_numbers_match_ardupilot(kind, table):
    assert ModeTable(kind).mapping() == table


# (kind, mode, attitude, velocity, position, altitude, needs_position, arming_allowed)
CASES = [
    ("helicopter", "STABILIZE", True, False, False, False, False, True),   # seed attitude-only
    ("helicopter", "ALT_HOLD", True, False, False, True, False, True),     # + baro altitude
    ("helicopter", "LOITER", True, True, True, True, True, True),          # position hold
    ("helicopter", "POSHOLD", True, True, True, True, True, True),
    ("helicopter", "RTL", True, True, True, True, True, False),
    ("helicopter", "LAND", True, True, True, True, False, False),          # lands without GPS too
    ("fixed_wing", "MANUAL", False, False, False, False, False, True),
    ("fixed_wing", "FBWA", True, False, False, False, False, True),
    ("fixed_wing", "FBWB", True, False, False, True, False, True),
    ("fixed_wing", "AUTO", True, True, True, True, True, True),
    ("fixed_wing", "RTL", True, True, True, True, True, False),
    ("helicopter", "SYSTEMID", True, True, True, True, True, False),       # LOITER's loops hold
    ("fixed_wing", "SYSTEMID", True, False, False, True, False, False),    # level: heading + alt
]


@pytest.mark.parametrize("kind, name, att, vel, pos, alt, needs, arm", CASES)
def test_loops_and_rules(kind, name, att, vel, pos, alt, needs, arm):
    m = ModeTable(kind).by_name(name)
    assert (m.attitude, m.velocity, m.position, m.altitude) == (att, vel, pos, alt)
    assert m.needs_position == needs
    assert m.arming_allowed == arm


def test_gps_loss_fallbacks():
    heli, wing = ModeTable("helicopter"), ModeTable("fixed_wing")
    assert heli.by_name("LOITER").gps_loss_nav == NavMode.ALT_HOLD
    assert heli.by_name("LAND").gps_loss_nav == NavMode.LAND
    assert wing.by_name("AUTO").gps_loss_nav == NavMode.HEADING_ALT


def test_systemid_available_and_unknown_names():
    t = ModeTable("helicopter")
    assert t.get(25).available and t.get(25).nav == NavMode.HOLD
    assert (t.number("SYSTEMID"), ModeTable("fixed_wing").number("SYSTEMID")) == (25, 9)
    assert ModeTable("fixed_wing").get(9).nav == NavMode.HEADING_ALT
    assert t.get(99) is None
    with pytest.raises(KeyError, match="no mode 'FBWA'"):
        t.by_name("FBWA")
    with pytest.raises(ValueError, match="rover"):
        ModeTable("rover")
