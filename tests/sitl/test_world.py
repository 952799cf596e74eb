"""World: plant + wind + sensors on one clock, seeded."""

import math

import numpy as np
import pytest

from mavpilot.models.vehicle_file import load_vehicle
from sitl.battery import Battery, BatteryConfig
from sitl.sensors import SensorSuite
from sitl.world import World

HELI, WING = load_vehicle("heli"), load_vehicle("elevon")


def _fly(world, n, controls, armed=True, dt=0.02):
    imu, gps = [], []
    for _ in range(n):
        world.step(controls, armed, dt)
        s, g = world.sample_sensors()
        imu.append(s)
        if g is not None:
            gps.append(g)
    return imu, gps


def test_heli_world_rests_disarmed_in_wind_and_reports_gps_at_5hz():
    w = World(HELI, wind={"speed_m_s": 5.0, "turbulence": "light"}, seed=1)
    imu, gps = _fly(w, 500, [0, 0, 0.5, 0], armed=False)
    assert w.truth.on_ground and w.truth.pos_ned_m == pytest.approx([0, 0, -0.15])
    assert w.t_us == 10_000_000 and len(gps) == 50
    assert all(math.isnan(s.airspeed_m_s) for s in imu)  # no pitot on the helicopter


def test_same_seed_same_flight_other_seed_differs():
    def run(seed):
        w = World(HELI, start={"airborne": True, "alt_m": 10.0}, wind={"gusts_max_m_s": 1.0, "turbulence": "light"},
                  seed=seed)
        imu, gps = _fly(w, 300, [0.01, 0, 0, 0])
        return w.truth.pos_ned_m, imu[-1].gyro_body_rad_s, gps[-1].lat_deg
    a, b, c = run(3), run(3), run(4)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[1], c[1])


def test_elevon_world_flies_in_turbulence_with_a_pitot():
    w = World(WING, start={"alt_m": 120.0}, wind={"turbulence": "moderate"}, seed=2)
    imu, _ = _fly(w, 300, [0, 0, 16384 / 32767], dt=1 / 30)
    t = w.truth
    assert not t.crashed and not t.on_ground
    assert np.std([s.airspeed_m_s for s in imu]) > 0.1  # gusts reach the airspeed
    assert abs(np.mean([s.airspeed_m_s for s in imu]) - 20.7) < 2.0
    assert t.pos_ned_m[0] > 150.0


def test_coast_carries_a_flying_wing_along_its_velocity_and_nothing_else():
    w = World(WING, start={"airborne": True, "alt_m": 120.0}, seed=1)
    before = w.truth
    w.coast(-3.0)
    after = w.truth
    np.testing.assert_allclose(after.pos_ned_m, before.pos_ned_m - 3.0 * before.vel_ned_m_s, atol=1e-9)
    np.testing.assert_array_equal(after.vel_ned_m_s, before.vel_ned_m_s)
    np.testing.assert_array_equal(after.euler_rad, before.euler_rad)
    assert after.timestamp_us == before.timestamp_us
    heli = World(HELI, seed=1)  # at rest on the ground: nothing to carry
    p0 = heli.truth.pos_ned_m.copy()
    heli.coast(5.0)
    np.testing.assert_array_equal(heli.truth.pos_ned_m, p0)


def test_bad_options_raise():
    with pytest.raises(ValueError, match="unknown sensor option"):
        World(HELI, sensors={"gyro": 1})
    with pytest.raises(TypeError):
        World(HELI, start={"altitude": 3})
    with pytest.raises(ValueError, match="dt_s"):
        World(HELI).step([0, 0, 0, 0], True, math.nan)


def test_the_battery_step_waits_for_settle_or_a_reading_and_none_is_lost():
    v = load_vehicle("heli")
    ctl = np.array([0.0, 0.0, 0.3, 0.0])
    eager = Battery(BatteryConfig.from_vehicle(v), v.kind)
    w = World(v, start={"airborne": True}, seed=1)
    for k in range(1, 100):
        w.step(ctl, True, 0.02)
        eager.step(ctl, True, 0.02)
        if k % 10 == 0:
            w.settle()  # what the HIL server does after each send
        ctl[2] = 0.0  # the world keeps its own copy of the step's controls
    assert w.battery.energy_wh != eager.energy_wh  # step 99 is still pending
    assert w.battery_reading().remaining_frac == eager.remaining_frac
    assert w.battery.energy_wh == eager.energy_wh


@pytest.mark.parametrize("name, controls", [("heli", [0.05, -0.03, 0.1, 0.02]), ("elevon", [0.1, -0.05, 0.6])])
def test_kinematics_is_the_truths_motion_as_floats_and_both_follow_each_step(name, controls):
    v = load_vehicle(name)
    w = World(v, start={"airborne": True}, seed=2)
    for _ in range(3):
        w.step(controls, True, 0.02)
        k, t = w.plant.kinematics, w.truth
        assert k.timestamp_us == t.timestamp_us == w.t_us
        for f in ("pos_ned_m", "vel_ned_m_s", "euler_rad", "quat_wxyz", "rate_body_rad_s", "accel_body_m_s2"):
            assert type(getattr(k, f)) is tuple and list(getattr(k, f)) == getattr(t, f).tolist(), f
        assert k.airspeed_m_s == t.airspeed_m_s
    # The sensors read either the same way: one seed, the same samples.
    a, b = (SensorSuite(None, 7, w.home, has_pitot=name == "elevon") for _ in range(2))
    sa, sb = a.sample_imu(k, w.t_us), b.sample_imu(t, w.t_us)
    for f in ("gyro_body_rad_s", "accel_body_m_s2", "mag_body_gauss"):
        assert getattr(sa, f).tolist() == getattr(sb, f).tolist(), f
    assert (sa.baro_alt_m, repr(sa.airspeed_m_s)) == (sb.baro_alt_m, repr(sb.airspeed_m_s))
    ga, gb = a.sample_gps(k, w.t_us + 200_000), b.sample_gps(t, w.t_us + 200_000)
    assert (ga.lat_deg, ga.lon_deg, ga.alt_m, ga.vel_ned_m_s.tolist()) == (gb.lat_deg, gb.lon_deg, gb.alt_m,
                                                                           gb.vel_ned_m_s.tolist())


@pytest.mark.parametrize("name", ["heli", "elevon"])
def test_a_prepared_step_flies_as_an_unprepared_one(name):
    v = load_vehicle(name)
    opts = dict(start={"airborne": True}, seed=4,
                wind={"speed_m_s": 5.0, "turbulence": "moderate", "gusts_max_m_s": 3.0})
    lazy, early = World(v, **opts), World(v, **opts)
    rng = np.random.default_rng(0)
    dt_s, dt_us = 0.02, 20000
    for k in range(1, 200):
        u = (rng.normal(0.0, 0.05, 4) if name == "heli" else [0.1, 0.1, 0.5] + rng.normal(0.0, 0.05, 3)).tolist()
        early.settle()
        early.prepare(dt_s, k * dt_us)
        for w in (lazy, early):
            w.step(u, True, dt_s)
        a, b = lazy.sample_sensors(k * dt_us)[0], early.sample_sensors(k * dt_us)[0]
        assert a.gyro_body_rad_s.tolist() == b.gyro_body_rad_s.tolist() and a.baro_alt_m == b.baro_alt_m
    assert lazy.plant.kinematics == early.plant.kinematics
    # A step other than the prepared one is refused and the prepared wind kept for the right one.
    early.prepare(dt_s, 200 * dt_us)
    with pytest.raises(ValueError, match="prepared for a 0.02 s step"):
        early.step(u, True, 0.01)
    early.prepare(dt_s, 200 * dt_us)  # already prepared: draws nothing
    for w in (lazy, early):
        w.step(u, True, dt_s)
    assert lazy.plant.kinematics == early.plant.kinematics
    a, b = lazy.sample_sensors(200 * dt_us)[0], early.sample_sensors(200 * dt_us)[0]
    assert a.gyro_body_rad_s.tolist() == b.gyro_body_rad_s.tolist()
    # So is a step after the vehicle moved (its wind was drawn where it was), and a coast.
    early.prepare(dt_s, 201 * dt_us)
    early.plant.translate_ned(1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="moved since"):
        early.step(u, True, dt_s)
    with pytest.raises(RuntimeError, match="after prepare"):
        early.coast(1.0)
