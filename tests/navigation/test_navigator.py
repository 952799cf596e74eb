"""Navigator behaviours per mode, flown on point-mass vehicles with the real commander.

The point masses move wherever the setpoint says at bounded speed (heli) or
fly toward the target at the commanded airspeed with bank-limited turns
(wing), honouring the ControlMode flags, so the logic is tested without a
simulator.
"""

import math

import numpy as np
import pytest

from mavpilot.commander import status as st
from mavpilot.commander.commander import Commander
from mavpilot.navigation.geodesy import DEFAULT_HOME
from mavpilot.navigation.mission import Mission
from mavpilot.navigation.navigator import Navigator
from mavpilot.params import ParamStore
from mavpilot.topics import AttitudeSetpoint, VehicleState


class HeliMass:
    """Tracks position targets with gain ``kp`` at <= 6 m/s horizontal, 2.5 m/s vertical."""

    def __init__(self, pos=(0.0, 0.0, 0.0)):
        self.pos, self.vel, self.yaw = np.array(pos, float), np.zeros(3), 0.0
        self.position_valid = True

    def state(self, t_us):
        return VehicleState(t_us, np.array([0, 0, self.yaw]), np.zeros(3), self.vel.copy(),
                            self.pos.copy(), position_valid=self.position_valid)

    def step(self, out, status, dt):
        if not status.armed:
            self.vel[:] = 0.0
            return
        sp, cm = out.trajectory, status.control_mode
        cmd = np.zeros(3)
        climb = out.attitude.climb_rate_m_s
        for i in range(3):
            p, v = sp.pos_ned_m[i], sp.vel_ned_m_s[i]
            if i == 2 and not cm.velocity and cm.altitude and math.isfinite(climb):
                cmd[i] = -climb  # attitude-only with a baro climb rate, as the helicopter laws fly it
            elif math.isfinite(p) and (cm.position or (i == 2 and cm.altitude)):
                cmd[i] = (v if math.isfinite(v) else 0.0) + 1.0 * (p - self.pos[i])
            elif math.isfinite(v) and (cm.velocity or (i == 2 and cm.altitude)):
                cmd[i] = v
            elif i < 2 and not cm.velocity:
                cmd[i] = self.vel[i]  # attitude-only: keeps drifting
        h = math.hypot(cmd[0], cmd[1])
        if h > 6.0:
            cmd[:2] *= 6.0 / h
        cmd[2] = float(np.clip(cmd[2], -2.5, 2.5))
        self.vel = cmd
        self.pos = self.pos + cmd * dt
        if self.pos[2] > 0.0:  # the ground
            self.pos[2], self.vel[2] = 0.0, 0.0
        if math.isfinite(sp.yaw_rad):
            self.yaw = sp.yaw_rad


class WingMass:
    """Flies toward pos (or the heading in yaw_rad when horizontal is NaN), 35 deg bank."""

    def __init__(self, pos=(0.0, 0.0, -60.0), yaw=0.0):
        self.pos, self.yaw, self.v = np.array(pos, float), yaw, 20.7
        self.vel = np.zeros(3)
        self.turn = 9.81 * math.tan(math.radians(35)) / 20.7
        self.position_valid = True

    def state(self, t_us):
        return VehicleState(t_us, np.array([0, 0, self.yaw]), np.zeros(3), self.vel.copy(),
                            self.pos.copy(), airspeed_m_s=self.v, position_valid=self.position_valid)

    def step(self, out, status, dt):
        sp = out.trajectory
        if math.isfinite(sp.airspeed_m_s):
            self.v = sp.airspeed_m_s
        tgt = sp.pos_ned_m
        hdg = self.yaw
        if math.isfinite(tgt[0]) and status.control_mode.position:
            hdg = math.atan2(tgt[1] - self.pos[1], tgt[0] - self.pos[0])
        elif math.isfinite(sp.yaw_rad):
            hdg = sp.yaw_rad
        err = (hdg - self.yaw + math.pi) % (2 * math.pi) - math.pi
        self.yaw += float(np.clip(err, -self.turn * dt, self.turn * dt))
        vz = float(np.clip(0.5 * (tgt[2] - self.pos[2]), -3, 3)) if math.isfinite(tgt[2]) else 0.0
        self.vel = np.array([self.v * math.cos(self.yaw), self.v * math.sin(self.yaw), vz])
        self.pos = self.pos + self.vel * dt


class Rig:
    """Commander + navigator + point mass on a 20 Hz sim-time loop."""

    def __init__(self, kind="helicopter", mission=None, start=None, **params):
        self.p = ParamStore()
        self.cmdr = Commander(kind, self.p)
        self.mission = mission or Mission()
        self.nav = Navigator(kind, self.p, self.mission, DEFAULT_HOME)
        for k, v in params.items():
            self.p.set(k, v)
        self.sim = HeliMass() if kind == "helicopter" else WingMass()
        if start is not None:
            self.sim.pos = np.array(start, float)
        self.t_us, self.out, self.status = 0, None, None
        self.log = []

    def run(self, seconds, rate_hz=20):
        dt_us = int(1e6 / rate_hz)
        for _ in range(int(round(seconds * rate_hz))):
            s = self.sim.state(self.t_us)
            self.status = self.cmdr.update(self.t_us, s, self.out.status if self.out else None)
            self.out = self.nav.update(self.t_us, s, self.status)
            self.sim.step(self.out, self.status, dt_us * 1e-6)
            self.log.append((self.t_us, self.sim.pos.copy(), self.status, self.out))
            self.t_us += dt_us
        return self

    def mode(self, name):
        res, why = self.cmdr.request_named_mode(name, self.t_us)
        assert res == st.MAV_RESULT_ACCEPTED, why

    def arm(self):
        res, why = self.cmdr.request_arm(True, False, self.t_us)
        assert res == st.MAV_RESULT_ACCEPTED, why

    def airborne(self, alt_m=10.0):
        self.run(0.2).mode("GUIDED")
        self.arm()
        self.run(0.1)
        assert self.nav.takeoff(alt_m, self.t_us) == (True, "")
        self.run(alt_m / 0.8 + 5)
        return self


def test_guided_takeoff_completes_and_reports_states():
    r = Rig()
    r.run(0.2)
    assert r.nav.takeoff(10, 0)[1] == "takeoff needs the vehicle armed"
    r.airborne(10.0)
    states = [s.landed_state for _, _, s, _ in r.log]
    assert st.LANDED_TAKEOFF in states and states[-1] == st.LANDED_IN_AIR
    assert sum(o.takeoff_complete for *_, o in r.log) == 1 and not r.out.taking_off
    assert r.sim.pos[2] == pytest.approx(-10.0, abs=0.5)
    assert abs(r.sim.pos[0]) < 1e-6 and abs(r.sim.pos[1]) < 1e-6
    assert r.nav.takeoff(20, r.t_us) == (False, "already flying")


def test_takeoff_refused_outside_guided():
    r = Rig()
    r.run(0.2)
    r.arm()
    r.run(0.1)
    ok, why = r.nav.takeoff(10, r.t_us)
    assert not ok and "LOITER" in why


def test_guided_goto_respects_speed_limit_and_change_speed():
    r = Rig().airborne()
    assert r.nav.set_guided_target([40.0, 30.0, -10.0], None, t_us=r.t_us) == (True, "")
    n0 = len(r.log)
    r.run(25)
    speeds = [math.hypot(*o.trajectory.vel_ned_m_s[:2]) for *_, o in r.log[n0:]]
    assert max(speeds) == pytest.approx(3.0, abs=1e-6)  # NAV_SPEED_M_S
    assert np.allclose(r.sim.pos, [40, 30, -10], atol=0.1)
    assert r.nav.change_speed(4.5, r.t_us) == (True, "")
    assert not r.nav.change_speed(50.0, r.t_us)[0]
    r.nav.set_guided_target([0.0, 0.0, -10.0], None, t_us=r.t_us)
    n0 = len(r.log)
    r.run(20)
    assert max(math.hypot(*o.trajectory.vel_ned_m_s[:2]) for *_, o in r.log[n0:]) == pytest.approx(4.5, abs=1e-6)


def test_guided_velocity_times_out_to_a_hold():
    r = Rig().airborne()
    x0 = r.sim.pos[0]
    r.nav.set_guided_target(None, [1.0, 0.0, 0.0], t_us=r.t_us)
    r.run(2.0)
    assert r.out.trajectory.vel_ned_m_s[0] == 1.0 and math.isnan(r.out.trajectory.pos_ned_m[0])
    r.run(8.0)  # not refreshed: stops after NAV_GUID_TMO_S = 3 s
    assert abs(r.sim.vel[0]) < 0.05
    # 3 s at 1 m/s, then braking to the stop point (v^2 / 2a = 0.5 m)
    assert r.sim.pos[0] - x0 == pytest.approx(3.5, abs=0.2)
    assert r.out.trajectory.pos_ned_m[2] == pytest.approx(-10.0, abs=0.3)  # altitude held


def test_circle_flies_a_10m_circle_about_the_point_ahead():
    r = Rig().airborne()
    r.mode("CIRCLE")
    r.run(0.05)
    center = np.array([10.0, 0.0])  # 10 m ahead of a north-facing vehicle
    r.run(60)
    sp_r = [math.hypot(*(o.trajectory.pos_ned_m[:2] - center)) for *_, o in r.log[-800:]]
    veh_r = [math.hypot(*(p[:2] - center)) for _, p, _, _ in r.log[-800:]]
    assert max(abs(x - 10.0) for x in sp_r) < 1e-9
    assert max(abs(x - 10.0) for x in veh_r) < 0.3
    assert max(math.hypot(*o.trajectory.vel_ned_m_s[:2]) for *_, o in r.log[-800:]) == pytest.approx(2.0)
    yaw = r.out.trajectory.yaw_rad  # faces the centre
    p = r.log[-1][3].trajectory.pos_ned_m
    assert abs(math.atan2(center[1] - p[1], center[0] - p[0]) - yaw) % (2 * math.pi) < 0.3


def test_rtl_climbs_returns_and_lands_at_home_then_disarms():
    r = Rig().airborne(8.0)
    r.nav.set_guided_target([40.0, -30.0, -8.0], None, t_us=r.t_us)
    r.run(25)
    r.mode("RTL")
    r.run(70)
    alts = [-p[2] for _, p, _, _ in r.log]
    assert max(alts) == pytest.approx(15.0, abs=0.3)  # NAV_RTL_ALT_M
    assert np.allclose(r.sim.pos, 0.0, atol=0.3)
    assert not r.status.armed and r.status.landed_state == st.LANDED_ON_GROUND
    assert any(o.landed for *_, o in r.log)


def test_land_mode_detects_touchdown_and_disarms():
    r = Rig().airborne(6.0)
    r.mode("LAND")
    r.run(20)
    assert r.sim.pos[2] == 0.0 and not r.status.armed
    assert st.LANDED_LANDING in [s.landed_state for _, _, s, _ in r.log]


def test_gps_loss_in_loiter_holds_altitude_then_returns_to_hold_point():
    r = Rig().airborne()
    r.mode("LOITER")
    r.run(3)
    hold = r.sim.pos.copy()
    r.sim.vel[:2] = [0.5, 0.0]  # a gust as GPS goes
    r.sim.position_valid = False
    r.run(10)
    assert r.status.nav_mode == st.NavMode.ALT_HOLD
    assert math.isnan(r.out.trajectory.pos_ned_m[0])
    assert r.out.trajectory.pos_ned_m[2] == pytest.approx(hold[2], abs=0.3)
    assert r.sim.pos[0] - hold[0] > 4.0  # drifted in attitude-only flight
    r.sim.position_valid = True
    r.run(20)
    assert r.status.nav_mode == st.NavMode.HOLD
    assert np.allclose(r.sim.pos, hold, atol=0.2)


def test_attitude_target_in_stabilize_times_out_to_level():
    r = Rig()
    r.run(0.2).mode("STABILIZE")
    r.arm()
    assert r.nav.set_attitude_target(AttitudeSetpoint(r.t_us, 0.1, -0.05)) == (True, "")
    r.run(1.0)
    assert r.out.attitude.roll_rad == 0.1
    r.run(3.0)
    assert r.out.attitude.roll_rad == 0.0
    assert not r.nav.set_attitude_target(AttitudeSetpoint(0, math.nan, 0))[0]


def test_guided_attitude_target_flies_on_the_attitude_loops_then_times_out_to_a_hold():
    # GIVEN a hovering heli in GUIDED, WHEN a SET_ATTITUDE_TARGET-like target arrives
    r = Rig().airborne()
    sp = AttitudeSetpoint(r.t_us, math.radians(10), 0.0, 0.3, thrust=0.75)
    assert r.nav.set_attitude_target(sp) == (True, "")
    r.run(0.3)
    # THEN the commander closes only the attitude loops (and the baro climb) and the law gets
    # the attitude with its thrust as a climb rate: 0.75 is half way from the deadband's edge
    # (0.55) to full stick, so (0.5 - 0.1) / 0.9 of NAV_CLIMB_M_S up
    assert r.out.attitude_control and r.status.mode_name == "GUIDED"
    cm = r.status.control_mode
    assert cm.attitude and not cm.velocity and not cm.position and cm.altitude
    att = r.out.attitude
    assert (att.roll_rad, att.yaw_rad) == (math.radians(10), 0.3)
    assert att.climb_rate_m_s == pytest.approx(0.4 / 0.9 * r.p["NAV_CLIMB_M_S"])
    # WHEN no new target comes for NAV_GUID_TMO_S, THEN it holds position again
    r.run(r.p["NAV_GUID_TMO_S"] + 0.5)
    assert not r.out.attitude_control and r.status.control_mode.position
    assert np.all(np.isfinite(r.out.trajectory.pos_ned_m))


def test_a_guided_attitude_target_does_not_carry_into_alt_hold():
    r = Rig().airborne()
    r.nav.set_attitude_target(AttitudeSetpoint(r.t_us, math.radians(-10), 0.0))
    r.run(0.5)
    r.mode("ALT_HOLD")
    r.run(0.5)
    assert r.out.attitude.roll_rad == 0.0  # level: the GUIDED target was for GUIDED
    z0 = r.sim.pos[2]
    r.nav.set_attitude_target(AttitudeSetpoint(r.t_us, math.radians(5), 0.0, thrust=1.0))
    r.run(2.0)
    assert r.out.attitude.roll_rad == pytest.approx(math.radians(5))  # the ALT_HOLD stick
    assert r.sim.pos[2] < z0 - 1.0  # full thrust stick: climbing at NAV_CLIMB_M_S


def test_the_wing_refuses_attitude_targets_in_guided():
    r = Rig("fixed_wing")
    r.run(0.2).mode("GUIDED")
    r.arm()
    r.run(0.2)
    ok, why = r.nav.set_attitude_target(AttitudeSetpoint(r.t_us, 0.1, 0.0))
    assert not ok and "MANUAL" in why


def test_land_at_a_point_flies_there_at_altitude_then_descends_onto_it():
    # GIVEN a heli hovering at 10 m over home, WHEN told to LAND 20 m north-east
    r = Rig().airborne()
    assert r.nav.land([14.0, 14.0, 0.0]) == (True, "")
    r.mode("LAND")
    n0 = len(r.log)
    r.run(60)
    track = [p for _, p, _, _ in r.log[n0:]]
    # THEN it first flies over the point at its altitude (no descent while still far off) ...
    far = [p for p in track if math.hypot(p[0] - 14.0, p[1] - 14.0) > 5.0]
    assert far and max(p[2] for p in far) < -9.0
    # ... then lands on it and the navigator reports the touchdown
    assert r.sim.pos[2] == 0.0 and math.hypot(r.sim.pos[0] - 14.0, r.sim.pos[1] - 14.0) < 1.5
    assert any(o.landed for *_, o in r.log[n0:])
    assert not r.nav.land([math.nan, 1.0, 0.0])[0]


def test_land_at_a_point_after_an_earlier_landing_does_not_count_that_touchdown():
    # GIVEN a heli that landed (and disarmed) once, then took off again
    r = Rig().airborne()
    r.mode("LAND")
    r.run(30)
    assert not r.status.armed
    r.airborne()
    # WHEN told to LAND on a point 20 m away
    assert r.nav.land([14.0, 14.0, 0.0]) == (True, "")
    r.mode("LAND")
    n0 = len(r.log)
    r.run(60)
    # THEN it stays armed and reports no touchdown until it is down over the point
    for _, pos, status, out in r.log[n0:]:
        if math.hypot(pos[0] - 14.0, pos[1] - 14.0) > 3.0:
            assert status.armed and not out.landed, pos
    assert math.hypot(r.sim.pos[0] - 14.0, r.sim.pos[1] - 14.0) < 1.5 and r.sim.pos[2] == 0.0


def test_a_landing_point_not_flown_at_once_is_forgotten():
    r = Rig().airborne()
    assert r.nav.land([30.0, 0.0, 0.0]) == (True, "")
    r.mode("LOITER")  # another mode entered first: the point was for a LAND entry
    r.run(1)
    r.mode("LAND")
    r.run(30)
    assert math.hypot(r.sim.pos[0], r.sim.pos[1]) < 1.5  # landed where it was, not 30 m north


def test_wing_guided_target_without_altitude_keeps_its_altitude_and_velocity_is_refused():
    r = Rig("fixed_wing")
    r.run(0.2).mode("GUIDED")
    r.arm()
    r.run(1)
    alt = r.sim.pos[2]
    assert r.nav.set_guided_target([500.0, 0.0, math.nan], None, t_us=r.t_us) == (True, "")
    r.run(5)
    assert r.out.trajectory.pos_ned_m[0] == 500.0
    assert r.out.trajectory.pos_ned_m[2] == pytest.approx(alt, abs=1.0)
    ok, why = r.nav.set_guided_target([500.0, 0.0, -60.0], [5.0, 0.0, 0.0], t_us=r.t_us)
    assert not ok and "position targets only" in why


def test_wing_loiter_flies_the_speed_change_speed_asked():
    r = Rig("fixed_wing")
    r.run(0.2)
    r.arm()
    r.run(5)
    assert r.nav.change_speed(25.0) == (True, "")
    r.run(1)
    assert r.out.trajectory.airspeed_m_s == 25.0  # LOITER: DO_CHANGE_SPEED holds while loitering too
    assert r.nav.change_speed(0.0) == (True, "")  # back to the default
    r.run(1)
    assert r.out.trajectory.airspeed_m_s == 20.7


def test_wing_loiter_circles_at_the_loiter_radius():
    r = Rig("fixed_wing")
    r.run(0.2)
    r.arm()
    r.run(120)
    center = np.array([0.0, 0.0])
    radii = [math.hypot(*(p[:2] - center)) for _, p, _, _ in r.log[-1200:]]
    assert 74.0 < min(radii) and max(radii) < 86.0  # NAV_LOIT_RAD_M = 80 (bang-bang turn model)
    assert r.out.trajectory.airspeed_m_s == 20.7


def test_wing_gps_loss_holds_heading_and_altitude():
    r = Rig("fixed_wing")
    r.run(0.2).mode("FBWB")
    r.arm()
    r.run(1.0)
    sp = r.out.trajectory
    assert math.isnan(sp.pos_ned_m[0]) and sp.pos_ned_m[2] == pytest.approx(-60.0)
    assert sp.yaw_rad == pytest.approx(0.0)


def test_wing_takeoff_mode_climbs_out_then_loiters():
    r = Rig("fixed_wing", start=(0, 0, -20))  # hand-launched low
    r.run(0.2).mode("TAKEOFF")
    r.arm()
    r.run(40)
    assert any(o.taking_off for *_, o in r.log)
    assert sum(o.takeoff_complete for *_, o in r.log) == 1
    assert -r.sim.pos[2] == pytest.approx(50.0, abs=5.0)
    r.run(60)
    assert -r.sim.pos[2] == pytest.approx(50.0, abs=5.0)


def test_wing_refuses_velocity_targets():
    r = Rig("fixed_wing")
    assert r.nav.set_guided_target(None, [1, 0, 0])[1] == "the wing takes guided position targets only"


@pytest.mark.parametrize("start", [
    (800, 300, -60),    # below the RTL altitude: climbs to it
    (900, -400, -150),  # above: descends to it (ArduPlane; the heli keeps the higher of the two)
])
def test_wing_rtl_returns_and_loiters_over_home_at_rtl_altitude(start):
    r = Rig("fixed_wing", start=start)
    r.run(0.2)
    r.arm()
    r.mode("RTL")
    r.run(150)
    radii = [math.hypot(*p[:2]) for _, p, _, _ in r.log[-600:]]
    assert max(radii) < 90.0 and -r.sim.pos[2] == pytest.approx(100.0, abs=2.0)
    assert r.status.armed and r.nav.returner.done


@pytest.mark.parametrize("pos, vel, why", [
    ((1e30, 0.0, -10.0), None, "from home"),          # absurd distance
    ((10.0, 0.0, -1e30), None, "altitude"),           # absurd height
    (None, (3e38, 0.0, 0.0), "NAV_SPEED_MAX"),        # absurd speed
])
def test_absurd_but_finite_guided_targets_are_refused(pos, vel, why):
    from mavpilot.navigation.geodesy import DEFAULT_HOME
    from mavpilot.navigation.mission import Mission
    from mavpilot.navigation.navigator import Navigator
    from mavpilot.params import ParamStore

    p = ParamStore()
    p.declare(Navigator.param_defs("helicopter"))
    nav = Navigator("helicopter", p, Mission(), DEFAULT_HOME)
    ok, reason = nav.set_guided_target(pos, vel)
    assert not ok and why in reason


def test_wing_attitude_setpoint_carries_the_bank_feed_forward_in_position_modes_only():
    r = Rig("fixed_wing")
    r.run(0.2)
    r.arm()
    r.run(120)  # loitering on the 80 m circle (NAV_LOIT_RAD_M)
    ff = [math.degrees(o.attitude.roll_rad) for *_, o in r.log[-600:]]
    want = math.degrees(math.atan(20.7 ** 2 / (9.80665 * 80.0)))  # 28.6 deg for 80 m at 20.7 m/s
    assert np.median(ff) == pytest.approx(want, abs=3.0) and min(ff) > 0.0  # clockwise: right
    r.mode("FBWB")
    r.run(1.0)
    assert r.out.attitude.roll_rad == 0.0


def test_the_thrust_stick_holds_in_its_deadband_and_climbs_from_zero_at_its_edge():
    from mavpilot.navigation.navigator import _thrust_to_climb

    assert math.isnan(_thrust_to_climb(0.5, 2.0)) and math.isnan(_thrust_to_climb(0.549, 2.0))
    assert _thrust_to_climb(0.5501, 2.0) == pytest.approx(0.0, abs=1e-3)  # no step at the edge
    assert _thrust_to_climb(0.4499, 2.0) == pytest.approx(0.0, abs=1e-3)
    assert (_thrust_to_climb(1.0, 2.0), _thrust_to_climb(0.0, 2.0)) == (2.0, -2.0)
    assert _thrust_to_climb(7.0, 2.0) == 2.0  # clipped to the stick's range
