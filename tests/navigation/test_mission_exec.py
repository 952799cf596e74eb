"""Mission execution in AUTO, flown on point masses with the real commander and navigator."""

import math

import numpy as np
import pytest

from mavpilot.commander import status as st
from mavpilot.commander.commander import Commander
from mavpilot.navigation import mission as ms
from mavpilot.navigation.geodesy import DEFAULT_HOME as HOME, ned_to_lla
from mavpilot.navigation.mission import Mission, MissionItem
from mavpilot.navigation.navigator import Navigator
from mavpilot.params import ParamStore
from mavpilot.topics import VehicleState


class Mass:
    """Heli: tracks position targets (<= 6 m/s); wing: flies toward them at airspeed, 35 deg bank."""

    def __init__(self, wing):
        self.wing = wing
        self.pos = np.array([0.0, 0.0, -60.0 if wing else 0.0])
        self.vel, self.yaw = np.zeros(3), 0.0

    def state(self, t_us):
        return VehicleState(t_us, np.array([0, 0, self.yaw]), np.zeros(3), self.vel.copy(), self.pos.copy())

    def step(self, sp, armed, dt):
        if self.wing:
            v = sp.airspeed_m_s
            hdg = math.atan2(sp.pos_ned_m[1] - self.pos[1], sp.pos_ned_m[0] - self.pos[0])
            if not math.isfinite(hdg):  # heading-hold setpoint
                hdg = sp.yaw_rad
            err = (hdg - self.yaw + math.pi) % (2 * math.pi) - math.pi
            turn = 9.81 * math.tan(math.radians(35)) / v * dt
            self.yaw += float(np.clip(err, -turn, turn))
            vz = float(np.clip(0.5 * (sp.pos_ned_m[2] - self.pos[2]), -3, 3))
            self.vel = np.array([v * math.cos(self.yaw), v * math.sin(self.yaw), vz])
        elif armed:
            cmd = np.nan_to_num(sp.vel_ned_m_s) + (sp.pos_ned_m - self.pos)
            h = math.hypot(cmd[0], cmd[1])
            cmd[:2] *= min(1.0, 6.0 / h) if h > 0 else 1.0
            cmd[2] = float(np.clip(cmd[2], -2.5, 2.5))
            self.vel = cmd
        else:
            self.vel = np.zeros(3)
        self.pos = self.pos + self.vel * dt
        if self.pos[2] > 0:
            self.pos[2] = self.vel[2] = 0.0


def item(cmd, n=None, e=None, alt=10.0, frame=ms.FRAME_GLOBAL_RELATIVE_ALT_INT, **kw):
    x = y = 0
    if n is not None:
        lat, lon, _ = ned_to_lla([n, e, 0.0], HOME)
        x, y = int(round(lat * 1e7)), int(round(lon * 1e7))
    return MissionItem(0, frame, cmd, x=x, y=y, z=alt, **kw)


HOME_ITEM = MissionItem(0, ms.FRAME_GLOBAL, ms.NAV_WAYPOINT, x=int(round(HOME.lat_deg * 1e7)),
                        y=int(round(HOME.lon_deg * 1e7)), z=HOME.alt_m)


class Auto:
    """Arms in AUTO and flies; records reached events with time and position."""

    def __init__(self, items, kind="helicopter", **params):
        self.p = ParamStore()
        self.cmdr = Commander(kind, self.p)
        self.mission = Mission()
        self.mission.replace_all(items)
        self.nav = Navigator(kind, self.p, self.mission, HOME)
        for k, v in params.items():
            self.p.set(k, v)
        self.sim = Mass(kind == "fixed_wing")
        self.t_us, self.out = 0, None
        self.reached: list[tuple[int, float, np.ndarray]] = []
        self.outs = []
        self.run(0.2)
        assert self.cmdr.request_mode(self.cmdr.modes.number("AUTO"), 0)[0] == 0
        assert self.cmdr.request_arm(True, False, 0)[0] == 0

    def run(self, seconds, rate_hz=20):
        dt_us = int(1e6 / rate_hz)
        for _ in range(int(round(seconds * rate_hz))):
            s = self.sim.state(self.t_us)
            self.status = self.cmdr.update(self.t_us, s, self.out.status if self.out else None)
            self.out = self.nav.update(self.t_us, s, self.status)
            for seq in self.out.reached:
                self.reached.append((seq, self.t_us * 1e-6, self.sim.pos.copy()))
            self.outs.append(self.out)
            self.sim.step(self.out.trajectory, self.status.armed, dt_us * 1e-6)
            self.t_us += dt_us
        return self

    def seqs(self):
        return [r[0] for r in self.reached]

    def t_of(self, seq, nth=0):
        return [t for s, t, _ in self.reached if s == seq][nth]


def test_heli_mission_sequence_reached_events_and_landing():
    a = Auto([HOME_ITEM, item(ms.NAV_TAKEOFF, alt=10), item(ms.NAV_WAYPOINT, 30, 0, param2=2.0),
              item(ms.NAV_WAYPOINT, 30, 30), item(ms.NAV_LAND, 0, 0)])
    a.run(100)
    assert a.seqs() == [1, 2, 3, 4]  # seq 0 (home, frame 0) is not flown
    _, _, p_wp1 = a.reached[1]
    assert math.hypot(p_wp1[0] - 30, p_wp1[1]) <= 2.0
    assert a.out.mission_state == st.MISSION_COMPLETE
    assert np.allclose(a.sim.pos, 0.0, atol=0.3) and not a.status.armed


def test_mavsdk_style_seq0_is_flown():
    a = Auto([item(ms.NAV_WAYPOINT, 0, 0, alt=5), item(ms.NAV_WAYPOINT, 10, 0, alt=5)])
    a.run(30)
    assert a.seqs() == [0, 1]


def test_waypoint_hold_time_and_loiter_time():
    a = Auto([HOME_ITEM, item(ms.NAV_TAKEOFF, alt=5), item(ms.NAV_WAYPOINT, 10, 0, alt=5, param1=5.0),
              item(ms.NAV_LOITER_TIME, 10, 10, alt=5, param1=8.0), item(ms.NAV_WAYPOINT, 0, 0, alt=5)])
    a.run(80)
    assert a.seqs() == [1, 2, 3, 4]
    # leaving the held waypoint takes 5 s; reaching (10,10) from there takes >= 10/3 s
    t_arrive3 = a.t_of(3) - 8.0
    assert t_arrive3 - a.t_of(2) >= 5.0 + 10.0 / 3.0 - 0.1
    p3 = a.reached[2][2]
    assert math.hypot(p3[0] - 10, p3[1] - 10) < 1.0  # loitered on the point


def test_loiter_turns_counts_turns():
    a = Auto([HOME_ITEM, item(ms.NAV_TAKEOFF, alt=5), item(ms.NAV_LOITER_TURNS, 0, 0, alt=5, param1=2, param3=5.0),
              item(ms.NAV_WAYPOINT, 0, 0, alt=5)])
    a.run(30)
    assert 2 not in a.seqs()
    a.run(40)
    assert a.seqs()[:2] == [1, 2]
    swept = a.nav.f.swept_rad
    assert swept == pytest.approx(4 * math.pi, abs=0.01)
    # 2 turns of a 5 m circle at NAV_CIRC_M_S = 2 m/s, plus joining it
    assert 31.4 <= a.t_of(2) - a.t_of(1) <= 40.0


def test_do_jump_repeats_and_then_falls_through():
    a = Auto([HOME_ITEM, item(ms.NAV_TAKEOFF, alt=5), item(ms.NAV_WAYPOINT, 8, 0, alt=5),
              item(ms.NAV_WAYPOINT, 0, 0, alt=5), item(ms.DO_JUMP, param1=2, param2=2, frame=ms.FRAME_MISSION),
              item(ms.NAV_WAYPOINT, 0, 8, alt=5)])
    a.run(120)
    assert a.seqs() == [1, 2, 3, 2, 3, 2, 3, 4, 5]
    assert a.out.mission_state == st.MISSION_COMPLETE


def test_do_change_speed_changes_commanded_speed():
    a = Auto([HOME_ITEM, item(ms.NAV_TAKEOFF, alt=5), item(ms.NAV_WAYPOINT, 40, 0, alt=5),
              item(ms.DO_CHANGE_SPEED, param1=1, param2=5.0, frame=ms.FRAME_MISSION),
              item(ms.NAV_WAYPOINT, 0, 0, alt=5)])
    a.run(45)
    assert a.seqs() == [1, 2, 3, 4]
    speed = lambda seq: max(math.hypot(*o.trajectory.vel_ned_m_s[:2]) for o in a.outs if o.mission_seq == seq)
    v1, v2 = speed(2), speed(4)
    assert v1 == pytest.approx(3.0, abs=1e-6) and v2 == pytest.approx(5.0, abs=1e-6)


@pytest.mark.parametrize("kind, value, want", [
    (2, 0.5, 3.0),    # a climb rate: not the horizontal speed (stays the default 3 m/s)
    (1, -1.0, 3.0),   # no change
    (1, 50.0, None),  # above NAV_SPEED_MAX: clamped to it
])
def test_do_change_speed_items_follow_the_commands_rules(kind, value, want):
    a = Auto([HOME_ITEM, item(ms.NAV_TAKEOFF, alt=5),
              item(ms.DO_CHANGE_SPEED, param1=kind, param2=value, frame=ms.FRAME_MISSION),
              item(ms.NAV_WAYPOINT, 200, 0, alt=5)])
    a.run(40)
    v = max(math.hypot(*o.trajectory.vel_ned_m_s[:2]) for o in a.outs if o.mission_seq == 3)
    if want is None:  # accelerating at NAV_ACCEL_M_S2 toward NAV_SPEED_MAX, never beyond it
        assert 5.0 < v <= a.p["NAV_SPEED_MAX"] + 1e-9
    else:
        assert v == pytest.approx(want, abs=1e-6)


def test_mission_pauses_on_mode_change_and_resumes_item():
    a = Auto([HOME_ITEM, item(ms.NAV_TAKEOFF, alt=5), item(ms.NAV_WAYPOINT, 60, 0, alt=5),
              item(ms.NAV_WAYPOINT, 0, 0, alt=5)])
    a.run(16)  # on the way to seq 2
    assert a.out.mission_seq == 2 and a.out.mission_state == st.MISSION_ACTIVE
    a.cmdr.request_mode(5, a.t_us)  # LOITER
    a.run(10)
    held = a.sim.pos.copy()
    assert a.out.mission_state == st.MISSION_PAUSED and a.out.mission_seq == 2
    assert 5 < held[0] < 55 and np.linalg.norm(a.sim.vel) < 0.05
    a.cmdr.request_mode(3, a.t_us)  # AUTO again
    a.run(60)
    assert a.seqs() == [1, 2, 3] and a.out.mission_state == st.MISSION_COMPLETE


def test_set_current_and_start_mission_jump_to_seq():
    a = Auto([HOME_ITEM, item(ms.NAV_TAKEOFF, alt=5), item(ms.NAV_WAYPOINT, 20, 0, alt=5),
              item(ms.NAV_WAYPOINT, 0, 20, alt=5)])
    a.run(8)
    a.mission.set_current(3)  # protocol SET_CURRENT while flying
    a.run(30)
    assert a.seqs() == [1, 3]
    assert a.nav.start_mission(2) == (True, "")
    a.cmdr.request_mode(5, a.t_us)
    a.run(0.1)
    a.cmdr.request_mode(3, a.t_us)
    a.run(30)
    assert a.seqs()[2:] == [2, 3]
    assert a.nav.start_mission(9)[0] is False


def test_heli_rtl_item_lands_at_home():
    a = Auto([HOME_ITEM, item(ms.NAV_TAKEOFF, alt=5), item(ms.NAV_WAYPOINT, 20, 20, alt=5),
              item(ms.NAV_RETURN_TO_LAUNCH, alt=0)])
    a.run(90)
    assert a.seqs() == [1, 2, 3]
    assert np.allclose(a.sim.pos, 0.0, atol=0.3) and not a.status.armed


def test_wing_mission_acceptance_radius_and_loiter_turns():
    a = Auto([HOME_ITEM, item(ms.NAV_WAYPOINT, 600, 0, alt=100, param2=60.0), item(ms.NAV_WAYPOINT, 600, 600, alt=100),
              item(ms.NAV_LOITER_TURNS, 0, 300, alt=100, param1=1, param3=-100.0), item(ms.NAV_WAYPOINT, 0, 0, alt=100)],
             kind="fixed_wing")
    a.run(300)
    assert a.seqs() == [1, 2, 3, 4]
    p1 = a.reached[0][2]
    assert 30.0 < math.hypot(p1[0] - 600, p1[1]) <= 60.0  # param2, not the 30 m default
    assert a.out.trajectory.airspeed_m_s == pytest.approx(20.7)
    assert a.out.mission_state == st.MISSION_COMPLETE


def test_empty_mission_reports_no_mission_and_holds():
    a = Auto([])
    a.run(2)
    assert a.out.mission_state == st.MISSION_NO_MISSION
    assert a.nav.start_mission() == (False, "no mission loaded")


def test_wing_loiter_unlimited_reports_arrival_and_circles_its_point():
    a = Auto([HOME_ITEM, item(ms.NAV_LOITER_UNLIM, 400, 0, alt=80, param3=100.0)], kind="fixed_wing")
    a.run(200)
    assert a.seqs() == [1] and a.out.mission_state == st.MISSION_ACTIVE
    r = math.hypot(a.sim.pos[0] - 400, a.sim.pos[1])
    assert 90.0 < r < 110.0


def test_mission_end_holds_at_the_last_waypoint_not_where_it_completed():
    # GIVEN a wide acceptance radius, the heli completes the last item 8 m short of it
    a = Auto([HOME_ITEM, item(ms.NAV_TAKEOFF, alt=10), item(ms.NAV_WAYPOINT, 40, 0, alt=15, param2=8.0)])
    a.run(60)
    # THEN it holds at the waypoint itself (ArduCopter behaviour), at its altitude
    assert a.out.mission_state == st.MISSION_COMPLETE
    np.testing.assert_allclose(a.out.trajectory.pos_ned_m, [40.0, 0.0, -15.0], atol=0.05)
    assert math.hypot(a.sim.pos[0] - 40.0, a.sim.pos[1]) < 0.5


def test_wing_mission_end_loiters_at_the_last_waypoint_altitude():
    a = Auto([HOME_ITEM, item(ms.NAV_WAYPOINT, 400, 0, alt=120, param2=40.0)], kind="fixed_wing")
    a.run(120)
    assert a.out.mission_state == st.MISSION_COMPLETE
    assert a.out.trajectory.pos_ned_m[2] == pytest.approx(-120.0)


class AutoWithModes(Auto):
    """Auto that hands the navigator's mode requests to the commander, as the autopilot does."""

    def run(self, seconds, rate_hz=20):
        self.requests = getattr(self, "requests", [])
        dt_us = int(1e6 / rate_hz)
        for _ in range(int(round(seconds * rate_hz))):
            super().run(1.0 / rate_hz, rate_hz)
            if self.out.mode_request is not None:
                self.requests.append(self.out.mode_request)
                self.cmdr.request_mode(self.out.mode_request, self.t_us - dt_us)
        return self


def test_do_set_mode_item_changes_mode_when_reached_and_mission_resumes_after_it():
    a = AutoWithModes([HOME_ITEM, item(ms.NAV_TAKEOFF, alt=5), item(ms.NAV_WAYPOINT, 20, 0, alt=5),
                       item(ms.DO_SET_MODE, param1=ms.MODE_FLAG_CUSTOM, param2=5, frame=ms.FRAME_MISSION),
                       item(ms.NAV_WAYPOINT, 0, 20, alt=5)])
    a.run(20)
    assert a.seqs()[:3] == [1, 2, 3]  # the DO item counts as reached
    assert a.requests == [5]  # posted once
    assert a.status.mode_name == "LOITER" and a.out.mission_state == st.MISSION_PAUSED
    assert a.out.mission_seq == 4
    held = a.sim.pos.copy()
    assert math.hypot(held[0] - 20, held[1]) < 3.0  # holds by the waypoint, not flying on
    a.run(5)
    assert np.linalg.norm(a.sim.pos - held) < 0.5
    a.cmdr.request_mode(3, a.t_us)  # AUTO again: resumes at the item after DO_SET_MODE
    a.run(30)
    assert a.seqs() == [1, 2, 3, 4] and a.requests == [5]


def test_do_set_mode_without_custom_flag_is_skipped_and_wing_can_start_systemid():
    a = AutoWithModes([HOME_ITEM, item(ms.DO_SET_MODE, param1=0, param2=5, frame=ms.FRAME_MISSION),
                       item(ms.NAV_TAKEOFF, alt=5), item(ms.NAV_WAYPOINT, 20, 0, alt=5)])
    a.run(25)
    assert a.requests == [] and a.seqs() == [1, 2, 3] and a.status.mode_name == "AUTO"
    w = AutoWithModes([HOME_ITEM, item(ms.NAV_WAYPOINT, 400, 0, alt=60, param2=30.0),
                       item(ms.DO_SET_MODE, param1=ms.MODE_FLAG_CUSTOM, param2=9, frame=ms.FRAME_MISSION)],
                      kind="fixed_wing")
    w.run(30)
    assert w.requests == [9] and w.status.mode_name == "SYSTEMID" and w.seqs() == [1, 2]


PLANE_AUTO = 10  # ArduPlane's AUTO


def test_wing_nav_land_touches_down_gently_then_the_commander_disarms():
    """In-process flight (sitl World + Autopilot, ~1 s): NAV_LAND on home from 60 m over it."""
    from mavpilot.autopilot import Autopilot
    from mavpilot.models import load_vehicle
    from sitl.world import World

    vehicle = load_vehicle("elevon")
    world = World(vehicle, start={"airborne": True, "alt_m": 60.0}, seed=1)
    ap = Autopilot(vehicle, "field", home=world.home)
    ap.mission.replace_all([HOME_ITEM, item(ms.NAV_LAND, 0, 0, alt=0.0)])
    dt_s = 1.0 / ap.base_rate_hz
    t_us, dt_us = 0, int(round(dt_s * 1e6))
    touchdown, armed_after, max_alt_after = None, [], 0.0
    for k in range(int(300 / dt_s)):
        if k == 1:
            assert ap.arm(True)[0] == 0 and ap.set_mode(PLANE_AUTO)[0] == 0
        imu, gps = world.sample_sensors(t_us)
        if gps is not None:
            ap.on_gps(gps)
        c = ap.on_sensor(imu)
        ap.post_tick()
        world.step(c.controls, c.armed, dt_s)
        t_us += dt_us
        tr = world.truth
        assert not tr.crashed, tr.crash_reason
        if tr.on_ground and touchdown is None:
            touchdown = (k * dt_s, tr.pos_ned_m.copy(), float(world.plant._vg[2]))
        if touchdown is not None:
            armed_after.append(ap.status.armed)
            max_alt_after = max(max_alt_after, -float(tr.pos_ned_m[2]))
            if not ap.status.armed and k * dt_s > touchdown[0] + 20:
                break
    # THEN it touched down (gently: under 2 m/s sink) beyond the land point on the final's line
    assert touchdown is not None, "the wing never touched down"
    t_td, pos_td, sink_m_s = touchdown
    assert sink_m_s < 2.0 and math.hypot(*pos_td[:2]) < 600.0
    # and the commander disarmed it within 20 s, on the ground, with the mission complete
    assert not ap.status.armed and ap.status.landed_state == st.LANDED_ON_GROUND
    assert armed_after.index(False) * dt_s < 20.0
    assert ap.nav.mission_state == st.MISSION_COMPLETE
    assert max_alt_after == 0.0  # it never climbed away


def test_the_reported_current_item_outside_auto_is_where_auto_resumes():
    # GIVEN a mission flown in AUTO past its first waypoints, WHEN another mode takes over
    a = Auto([HOME_ITEM, item(ms.NAV_TAKEOFF, alt=10.0), item(ms.NAV_WAYPOINT, 30, 0),
              item(ms.NAV_WAYPOINT, 30, 30), item(ms.NAV_WAYPOINT, 0, 30)])
    a.run(40)
    flying = a.out.mission_seq
    assert flying >= 3
    assert a.cmdr.request_mode(a.cmdr.modes.number("LOITER"), a.t_us)[0] == 0
    a.run(1)
    # THEN the navigator still reports the item AUTO resumes at (MISSION_CURRENT), not seq 1
    assert a.out.mission_seq == flying
    # and a set-current while outside AUTO is reported at once
    a.mission.set_current(2)
    a.run(0.2)
    assert a.out.mission_seq == 2
