"""Per-item mission rules (mavpilot.mavlink.mission_items): MAV_MISSION_RESULT for bad items."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mv

from mavpilot.commander.modes import ModeTable
from mavpilot.mavlink.mission_items import PARAM_RULES, MissionReject, item_from_msg
from mavpilot.navigation import mission as m

COPTER_MODES = frozenset(ModeTable("helicopter").mapping().values())


def _item(cmd, p=(0, 0, 0, 0), frame=m.FRAME_MISSION):
    return mv.MAVLink_mission_item_int_message(1, 1, 3, frame, cmd, 0, 1, *p, 0, 0, 0.0, 0)


def test_every_supported_command_has_parameter_rules():
    # An upload of a command without rules would fail inside the service, not with a result code.
    assert set(PARAM_RULES) == set(m.SUPPORTED_COMMANDS)


def test_do_set_mode_item_is_accepted_with_the_custom_flag_and_a_mode_of_the_vehicle():
    it = item_from_msg(_item(m.DO_SET_MODE, (m.MODE_FLAG_CUSTOM, 4, 0, 0)), modes=COPTER_MODES)
    assert (it.command, it.param1, it.param2) == (m.DO_SET_MODE, 1.0, 4.0)


@pytest.mark.parametrize("p, result", [
    ((0, 4, 0, 0), mv.MAV_MISSION_INVALID_PARAM1),          # no MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    ((1, 99, 0, 0), mv.MAV_MISSION_INVALID_PARAM2),         # no such ArduCopter mode
    ((1, 4.5, 0, 0), mv.MAV_MISSION_INVALID_PARAM2),        # not a mode number at all
    ((1, float("nan"), 0, 0), mv.MAV_MISSION_INVALID_PARAM2),
])
def test_bad_do_set_mode_items_get_their_specific_result(p, result):
    with pytest.raises(MissionReject) as exc:
        item_from_msg(_item(m.DO_SET_MODE, p), modes=COPTER_MODES)
    assert exc.value.result == result
