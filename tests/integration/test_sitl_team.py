"""Multi-vehicle SITL: ``mavpilot sitl --count 3`` and a mixed team file, flown through pymavlink.

All vehicles are heard on one UDP port; each is commanded on its own TCP
port (5760 + 10 x instance, ArduPilot style). Take-offs are checked against
the plant's truth (SIM_STATE per sysid), not only the vehicles' reports.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from mavpilot.navigation.geodesy import GeoOrigin, lla_to_ned
from mavpilot.sitl_harness import start_team

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools" / "examples"))
import pymavlink_flight as ex  # noqa: E402

pytestmark = pytest.mark.integration
MAV = mavutil.mavlink
TEAMS = Path(__file__).resolve().parents[2] / "src" / "mavpilot" / "models" / "teams"


@pytest.fixture
def team_factory(tmp_path):
    started = []

    def start(**kw):
        s = start_team(tmp_path, **kw)
        started.append(s)
        return s

    yield start
    for s in started:
        s.stop()


def heard(url: str, n: int, types=("HEARTBEAT",), timeout_s: float = 60.0) -> dict:
    """{sysid: {type: latest msg}} from one UDP port until ``n`` sysids sent every type."""
    m = mavutil.mavlink_connection(url, source_system=250, source_component=190)
    got: dict = {}
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            msg = m.recv_match(type=list(types), blocking=True, timeout=0.5)
            if msg is not None:
                got.setdefault(msg.get_srcSystem(), {})[msg.get_type()] = msg
            if len(got) >= n and all(len(v) == len(types) for v in got.values()):
                break
    finally:
        m.close()
    return got


def truth_by_sysid(url: str, n: int) -> dict:
    """(lat_deg, lon_deg, alt_m) of each sysid's plant truth (SIM_STATE degE7 fields)."""
    return {sid: (d["SIM_STATE"].lat_int * 1e-7, d["SIM_STATE"].lon_int * 1e-7, d["SIM_STATE"].alt)
            for sid, d in heard(url, n, ("SIM_STATE",)).items()}


def _east_m(lon_a: float, lon_b: float, lat: float) -> float:
    return float(lla_to_ned(lat, lon_b, 0.0, GeoOrigin(lat, lon_a, 0.0))[1])


def test_count_3_heard_on_one_port_each_armable_two_take_off(team_factory):
    team = team_factory(count=3, speedup=0)
    hb = heard(team.url(), 3)
    assert sorted(hb) == [1, 2, 3], team.log()
    assert all(d["HEARTBEAT"].type == MAV.MAV_TYPE_HELICOPTER for d in hb.values())
    ground = truth_by_sysid(team.url(), 3)
    alt0 = {sid: t[2] for sid, t in ground.items()}

    # Vehicle 3: armable on its own port, then disarmed again.
    m3 = ex.connect(team.tcp_url(3))
    assert m3.target_system == 3
    ex.set_mode(m3, "GUIDED")
    ex.arm(m3)
    m3.arducopter_disarm()
    ex.wait_until(m3, lambda msg: msg.get_type() == "HEARTBEAT" and not msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED,
                  "disarm", 20)
    m3.close()

    # Vehicles 1 and 2: guided take-offs to different heights.
    for sid, alt in ((1, 6.0), (2, 9.0)):
        m = ex.connect(team.tcp_url(sid))
        assert m.target_system == sid
        ex.takeoff(m, alt)
        m.close()
    t = truth_by_sysid(team.url(), 3)
    assert t[1][2] - alt0[1] == pytest.approx(6.0, abs=0.8)
    assert t[2][2] - alt0[2] == pytest.approx(9.0, abs=0.8)
    assert abs(t[3][2] - alt0[3]) < 0.3, "vehicle 3 was only armed and must still be on the ground"
    # Default start positions: a line east of home, 5 m apart, and take-offs stay separated.
    lat = t[1][0]
    assert _east_m(t[1][1], t[2][1], lat) == pytest.approx(5.0, abs=1.5)
    assert _east_m(ground[1][1], ground[3][1], lat) == pytest.approx(10.0, abs=0.5)


def test_mixed_team_file_heli_and_wing(team_factory):
    team = team_factory(team=TEAMS / "mixed.toml", speedup=0)
    got = heard(team.url(), 2, ("HEARTBEAT", "SIM_STATE", "VFR_HUD"))
    assert sorted(got) == [1, 2], team.log()
    assert got[1]["HEARTBEAT"].type == MAV.MAV_TYPE_HELICOPTER
    assert got[2]["HEARTBEAT"].type == MAV.MAV_TYPE_FIXED_WING
    assert got[2]["VFR_HUD"].groundspeed > 5.0, "the wing starts airborne and flies"
    m = ex.connect(team.tcp_url(1))
    ex.takeoff(m, 5.0)
    m.close()
    t = truth_by_sysid(team.url(), 2)
    assert t[1][2] - got[1]["SIM_STATE"].alt == pytest.approx(5.0, abs=0.8)


def test_killing_one_autopilot_host_is_reported(team_factory):
    team = team_factory(count=3, speedup=0, hosts=2)
    assert sorted(heard(team.url(), 3)) == [1, 2, 3], team.log()
    hosts = [pid for pid, cmd in team.child_commands().items() if "autopilot_host" in cmd]
    assert len(hosts) == 2
    os.kill(hosts[1], signal.SIGKILL)
    assert team.proc.wait(30) != 0
    log = team.log()
    assert "autopilot host 2 (sysids 3)" in log and "was killed by SIGKILL" in log, log
    first = next(line for line in log.splitlines() if line.startswith("mavpilot sitl:") and "pid" in line
                 and ("killed" in line or "exited" in line))
    assert "autopilot host 2" in first, "the root cause is reported first"
