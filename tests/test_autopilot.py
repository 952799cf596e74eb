"""Autopilot wiring: the tick split, SYSTEMID parameters, mission mode requests and the flight-log hook."""

from __future__ import annotations

import pytest

from mavpilot.autopilot import Autopilot
from mavpilot.commander import status as st


class _Log:
    def __init__(self):
        self.rows = []

    def log_tick(self, t_us, state, controls, injection, truth, sensor):
        self.rows.append((t_us, controls.controls.copy(), injection, truth, sensor))


def test_autopilot_declares_sid_params_and_logs_every_tick():
    from sitl.world import World
    from mavpilot.models import load_vehicle

    v = load_vehicle("heli")
    world = World(v, start={"airborne": True, "alt_m": 10.0}, seed=3)
    log = _Log()
    ap = Autopilot(v, "cascaded", home=world.home, flight_log=log)
    assert "SID_CHAN" in ap.params and ap.sysid_mode == 25
    for k in range(150):  # 3 s boot (plant frozen): position estimate converges
        imu, gps = world.sample_sensors(k * 20_000)
        if gps is not None:
            ap.on_gps(gps)
        ap.on_sensor(imu, truth="T")
        ap.post_tick()
    assert len(log.rows) == 150 and log.rows[-1][3] == "T" and log.rows[-1][2] is None
    assert log.rows[-1][4].timestamp_us == log.rows[-1][0]  # the raw sample the tick ran on
    ap.arm(True, force=True)
    ap.params.set("SID_TYPE", 1)
    ap.params.set("SID_CHAN", 3)
    assert ap.set_mode(25)[0] == st.MAV_RESULT_ACCEPTED
    imu, _ = world.sample_sensors(150 * 20_000)
    ap.on_sensor(imu)
    ap.post_tick()
    assert log.rows[-1][2] == (3, 0.0)
    assert any(text == "SYSID start ch 3" for _, text in ap.pop_events().messages)


def test_gps_fix_acts_on_the_next_tick_and_a_skipped_post_tick_runs_first():
    """on_sensor answers with what it has; the fix that came with the sample is fused after."""
    from sitl.world import World
    from mavpilot.models import load_vehicle

    v = load_vehicle("heli")
    world = World(v, start={"airborne": True, "alt_m": 10.0}, seed=3)
    ap = Autopilot(v, "cascaded", home=world.home)
    k, fused_at = 0, None
    while fused_at is None:  # boot until a fix arrives with a sample
        imu, gps = world.sample_sensors(k * 20_000)
        if gps is not None and k > 0:
            ap.on_gps(gps)
            before = ap.estimator.health().gps_lost
            ap.on_sensor(imu)
            assert ap.estimator.health().gps_lost == before  # not fused before the answer
            ap.post_tick()
            fused_at = k
        else:
            ap.on_sensor(imu)
            ap.post_tick()
        k += 1
    assert not ap.estimator.health().gps_lost
    with pytest.raises(TypeError, match="GpsSample"):
        ap.on_gps("fix")
    # A caller that never calls post_tick still gets the navigator run (before the next tick).
    ap2 = Autopilot(v, "cascaded", home=world.home)
    world2 = World(v, start={"airborne": True, "alt_m": 10.0}, seed=3)
    for j in range(20):
        imu, gps = world2.sample_sensors(j * 20_000)
        if gps is not None:
            ap2.on_gps(gps)
        ap2.on_sensor(imu)
    assert ap2.nav is not None and ap2.status.timestamp_us > 0


def test_mission_do_set_mode_is_handed_to_the_commander():
    from sitl.world import World
    from mavpilot.models import load_vehicle
    from mavpilot.navigation import mission as ms
    from mavpilot.navigation.mission import MissionItem

    v = load_vehicle("heli")
    world = World(v, start={"airborne": True, "alt_m": 10.0}, seed=3)
    ap = Autopilot(v, "cascaded", home=world.home)
    h = world.home
    wp = MissionItem(0, ms.FRAME_GLOBAL_RELATIVE_ALT_INT, ms.NAV_WAYPOINT, x=int(round((h.lat_deg + 3e-4) * 1e7)),
                     y=int(round(h.lon_deg * 1e7)), z=10.0)
    items = [MissionItem(0, ms.FRAME_GLOBAL, ms.NAV_WAYPOINT, x=int(round(h.lat_deg * 1e7)),
                         y=int(round(h.lon_deg * 1e7)), z=h.alt_m),
             MissionItem(1, ms.FRAME_MISSION, ms.DO_SET_MODE, param1=ms.MODE_FLAG_CUSTOM, param2=5),  # LOITER
             MissionItem(2, wp.frame, wp.command, x=wp.x, y=wp.y, z=wp.z)]
    ap.mission.replace_all(items)
    k = 0

    def run(n):
        nonlocal k
        for _ in range(n):
            imu, gps = world.sample_sensors(k * 20_000)
            if gps is not None:
                ap.on_gps(gps)
            c = ap.on_sensor(imu)
            ap.post_tick()
            world.step(c.controls, c.armed, 0.02)
            k += 1

    run(150)
    assert ap.arm(True, force=True)[0] == st.MAV_RESULT_ACCEPTED
    assert ap.set_mode(3)[0] == st.MAV_RESULT_ACCEPTED  # AUTO
    run(25)
    assert ap.status.custom_mode == 5  # the mission switched itself to LOITER
    assert ap.nav.mission_seq == 2      # ... and waits at the next item
    ap.pop_events()
    # A DO_SET_MODE to a mode the vehicle does not have is refused by the commander and said so.
    bad = MissionItem(1, ms.FRAME_MISSION, ms.DO_SET_MODE, param1=ms.MODE_FLAG_CUSTOM, param2=99)
    ap.mission.replace_all([items[0], bad, items[2]])
    assert ap.set_mode(3)[0] == st.MAV_RESULT_ACCEPTED
    run(25)
    assert ap.status.custom_mode == 3
    assert any(text.startswith("DO_SET_MODE:") for _, text in ap.pop_events().messages)
