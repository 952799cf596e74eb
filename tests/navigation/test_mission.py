"""Stored mission: seq rule for home at seq 0, set-current bounds."""

import pytest

from mavpilot.navigation import mission as m


def _wp(frame, x=1, y=1):
    return m.MissionItem(seq=0, frame=frame, command=m.NAV_WAYPOINT, x=x, y=y, z=10)


def test_home_at_seq0_in_frame0_is_skipped():
    ms = m.Mission()
    ms.replace_all([_wp(m.FRAME_GLOBAL), _wp(m.FRAME_GLOBAL_RELATIVE_ALT_INT)])
    assert ms.first_flown_seq() == 1 and ms.current_seq == 1
    assert [it.seq for it in ms.items] == [0, 1]


def test_mavsdk_style_first_waypoint_at_seq0_is_flown():
    ms = m.Mission()
    ms.replace_all([_wp(m.FRAME_GLOBAL_RELATIVE_ALT_INT), _wp(m.FRAME_GLOBAL_RELATIVE_ALT_INT)])
    assert ms.current_seq == 0


def test_set_current_out_of_range_raises_and_version_bumps():
    ms = m.Mission()
    ms.replace_all([_wp(m.FRAME_GLOBAL_RELATIVE_ALT_INT)])
    v = ms.version
    with pytest.raises(IndexError):
        ms.set_current(3)
    ms.set_current(0)
    assert ms.version == v + 1


def test_altitude_frames():
    glob = m.MissionItem(0, m.FRAME_GLOBAL_INT, m.NAV_WAYPOINT, z=600.0)
    rel = m.MissionItem(0, m.FRAME_GLOBAL_RELATIVE_ALT_INT, m.NAV_WAYPOINT, z=16.0)
    assert glob.alt_above_home_m(584.0) == 16.0 and rel.alt_above_home_m(584.0) == 16.0


def test_nan_yaw_is_valid_and_means_keep_heading():
    item = m.MissionItem(0, m.FRAME_GLOBAL_RELATIVE_ALT_INT, m.NAV_WAYPOINT, param4=float("nan"), z=10)
    assert item.finite() and item.yaw_deg is None
    assert not m.MissionItem(0, 6, m.NAV_WAYPOINT, z=float("nan")).finite()
