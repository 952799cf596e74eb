"""Failsafes: GCS link rule (1x and 100x), battery, geofence; each announced once."""

import numpy as np
import pytest

from mavpilot.commander import status as st
from mavpilot.commander.commander import Commander
from mavpilot.commander.failsafe import BatteryMonitor, GcsLinkMonitor, fence_breach
from mavpilot.params import ParamStore
from mavpilot.topics import VehicleState


def vs(t_us, pos=(0, 0, -10)):
    return VehicleState(t_us, np.zeros(3), np.zeros(3), np.zeros(3), np.array(pos, float))


def flying(kind="helicopter", **params):
    """A commander armed in LOITER at 10 m (20 m for the wing)."""
    p = ParamStore()
    c = Commander(kind, p)
    for k, v in params.items():
        p.set(k, v)
    c.update(0, vs(0, (0, 0, 0)))
    assert c.request_arm(True, False, 0)[0] == st.MAV_RESULT_ACCEPTED
    c.update(50_000, vs(50_000, (0, 0, -20)))
    c.pop_messages()
    return c


class GcsSim:
    """Heartbeats every ``period_s`` of sim time (1 s at 1x, 100 s at 100x) until ``stop_s``."""

    def __init__(self, period_s, start_s=0.0, stop_s=1e9):
        self.period_s, self.start_s, self.stop_s = period_s, start_s, stop_s

    def at(self, t_us):
        t = t_us * 1e-6
        if t < self.start_s:
            return st.GcsLinkStatus()
        last = min(t, self.stop_s)
        n = int((last - self.start_s) / self.period_s) + 1
        last_us = int((self.start_s + (n - 1) * self.period_s) * 1e6)
        return st.GcsLinkStatus(True, last_us, n, last_us)


def run_link(c, gcs, t0_s, t1_s, rate_hz=10):
    events = []
    for k in range(int((t1_s - t0_s) * rate_hz)):
        t_us = int((t0_s + k / rate_hz) * 1e6)
        s = c.update(t_us, vs(t_us), None, gcs.at(t_us))
        if st.FS_GCS in s.failsafes and not events:
            events.append(t_us * 1e-6)
    return s, events


@pytest.mark.parametrize("speedup", [1, 100])
def test_gcs_heartbeats_at_any_speedup_do_not_trip(speedup):
    # GIVEN a GCS whose 1 Hz wall-clock heartbeats arrive every `speedup` sim seconds
    c = flying()
    s, events = run_link(c, GcsSim(period_s=1.0 * speedup), 0.1, 30.0 * speedup, rate_hz=10 / speedup ** 0.5)
    # THEN the link failsafe never fires
    assert events == [] and s.mode_name == "LOITER"


@pytest.mark.parametrize("speedup", [1, 100])
def test_gcs_loss_trips_after_five_missed_heartbeats(speedup):
    c = flying()
    stop = 10.0 * speedup
    s, events = run_link(c, GcsSim(1.0 * speedup, stop_s=stop), 0.1, 20.0 * speedup, rate_hz=10 / speedup ** 0.5)
    assert len(events) == 1
    # lost at last heartbeat + 5 periods (FS_GCS_MISSED), within one tick
    expected = 10.0 * speedup + 5.0 * speedup
    assert abs(events[0] - expected) <= 0.2 * speedup ** 0.5 + 1e-6
    assert s.mode_name == "RTL"
    texts = [m for _, m in c.pop_messages()]
    assert texts == [f"GCS failsafe: no GCS for {5 * speedup} s: RTL"]


def test_no_gcs_failsafe_before_two_heartbeats_or_without_any():
    # pymavlink scripts send no heartbeat: never trips
    c = flying()
    s, ev = run_link(c, GcsSim(1.0, start_s=1e9), 0.1, 60.0)
    assert ev == [] and s.mode_name == "LOITER"
    # a single heartbeat measures no period yet: not armed either
    m = GcsLinkMonitor()
    assert not m.update(100_000_000, st.GcsLinkStatus(True, 0, 1, 0), 5.0, 5.0)
    assert not m.active


def test_gcs_action_land_and_regain_message():
    c = flying(FS_GCS_ENABLE=2)
    gcs = GcsSim(1.0, stop_s=5.0)
    s, ev = run_link(c, gcs, 0.1, 12.0)
    assert s.mode_name == "LAND"
    gcs.stop_s = 1e9  # heartbeats come back
    s, _ = run_link(c, gcs, 12.0, 13.0)
    assert st.FS_GCS not in s.failsafes
    assert c.pop_messages()[-1] == (st.SEV_NOTICE, "GCS link regained")


def test_gcs_period_median_ignores_one_lost_heartbeat():
    m = GcsLinkMonitor()
    times = [0, 1, 2, 3, 5, 6, 7]  # heartbeat 4 lost (30 % loss style)
    for i, t in enumerate(times):
        m.update(int(t * 1e6), st.GcsLinkStatus(True, int(t * 1e6), i + 1, int(t * 1e6)), 5.0, 5.0)
    assert m.period_s == pytest.approx(1.0)
    assert m.timeout_s(5.0, 5.0) == pytest.approx(5.0)


def test_battery_low_triggers_rtl_once_after_its_timer():
    c = flying(BATT_LOW_PCT=20, BATT_LOW_TIME_S=5)
    t = 100_000
    for k in range(60):  # 6 s at 10 Hz with 15 % left
        t = 100_000 + k * 100_000
        c.set_battery(st.BatteryStatus(t, 11.1, 0.15))
        s = c.update(t, vs(t))
        if k == 40:
            assert s.mode_name == "LOITER"  # 4 s: not yet
    assert s.mode_name == "RTL" and st.FS_BATTERY in s.failsafes
    assert [m for _, m in c.pop_messages()] == ["Battery failsafe: battery 15% below 20%: RTL"]
    assert "battery low" in s.prearm_failures


def test_battery_voltage_action_land():
    m = BatteryMonitor()
    assert not m.update(0, st.BatteryStatus(0, 10.0), 10.5, 0.0, 1.0)
    assert m.update(1_000_000, st.BatteryStatus(1_000_000, 10.0), 10.5, 0.0, 1.0)
    assert "10.00 V below 10.50 V" in m.reason
    c = flying(FS_BATT_ACT=2, BATT_LOW_VOLT=10.5, BATT_LOW_TIME_S=0)
    c.set_battery(st.BatteryStatus(0, 10.0))
    assert c.update(200_000, vs(200_000)).mode_name == "LAND"


# (position NED, radius, max alt, breached?)
FENCE = [
    ((100, 0, -10), 300, 100, ""),                 # inside
    ((250, 250, -10), 300, 100, "354 m from home > 300 m"),      # 354 m out
    ((0, 0, -120), 300, 100, "altitude 120 m > 100 m"),         # too high
    ((0, 0, -120), 300, 0, ""),                    # ceiling disabled
]


@pytest.mark.parametrize("pos, radius, alt, frag", FENCE)
def test_fence_cylinder(pos, radius, alt, frag):
    why = fence_breach(np.array(pos, float), radius, alt)
    assert (frag in why) if frag else why == ""


def test_fence_breach_rtl_announced_once():
    c = flying(FENCE_ENABLE=1, FENCE_RADIUS_M=50)
    for k in range(20):
        t = 100_000 * (k + 2)
        s = c.update(t, vs(t, (60, 0, -10)))
    assert s.mode_name == "RTL" and st.FS_FENCE in s.failsafes
    assert [m for _, m in c.pop_messages()] == ["Fence failsafe: 60 m from home > 50 m: RTL"]


def test_wing_failsafes_never_land():
    c = flying("fixed_wing", FENCE_ENABLE=1, FENCE_RADIUS_M=50)
    s = c.update(200_000, vs(200_000, (80, 0, -50)))
    assert s.mode_name == "RTL"
    with pytest.raises(Exception, match="outside"):
        c.params.set("FS_GCS_ENABLE", 2)  # LAND is not an action the wing offers
