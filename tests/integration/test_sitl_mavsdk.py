"""MAVSDK (4.x native binding) flies ``mavpilot sitl``: both vehicles, scored on truth.

The client is the unchanged ``mavsdk`` package talking to the SITL's
ground-station UDP stream (``udpin://127.0.0.1:port``). A second,
independent pymavlink listener on another out port records the plant's
truth (SIM_STATE ``lat_int``/``lon_int`` degE7 and ``alt``) and the
autopilot's simulation time (ATTITUDE ``time_boot_ms``): every flight
assertion is on that truth, not on what MAVSDK reports.

Speed-up 10: MAVSDK's timeouts are wall-clock (3 s system lost, 0.5 s
command retries), so the vehicle must not outrun them; at 10x a 1 Hz
(wall) MAVSDK heartbeat is 0.1 Hz of simulation time, which the
autopilot's GCS-loss monitor measures and tolerates. Waits are on
simulation time (``sim_s``); a generous wall deadline only guards hangs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry  # noqa: E402

from mavpilot.sitl_harness import TruthListener  # noqa: E402
from mavpilot.navigation.geodesy import GeoOrigin, lla_to_ned, ned_to_lla  # noqa: E402

pytestmark = pytest.mark.integration

SPEEDUP = 10.0
WALL_GUARD_S = 60.0  # per wait; only against hangs (sim-time limits decide)


def offset_deg(home: GeoOrigin, north_m: float, east_m: float) -> tuple[float, float]:
    """Latitude/longitude of a point ``north_m``/``east_m`` from ``home`` (flat-earth, < 1 km)."""
    lat, lon, _ = ned_to_lla((north_m, east_m, 0.0), home)
    return lat, lon


@pytest.fixture
def flight(sitl_factory):
    """``start(vehicle, *args)`` -> (sitl, truth, system, telemetry, action, mission)."""
    made = []

    def start(vehicle: str, *extra: str):
        s = sitl_factory(vehicle, *extra, speedup=SPEEDUP, n_extra_outs=1)
        truth = TruthListener(s.extra_ports[0], source_system=201)
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        made.append((truth, sdk))
        assert sdk.add_any_connection(f"udpin://127.0.0.1:{s.gcs_port}") == mavsdk.ConnectionResult.SUCCESS
        system = sdk.first_autopilot(20.0)
        assert system is not None, f"MAVSDK found no autopilot; SITL log:\n{s.log()}"
        return s, truth, system, Telemetry(system), Action(system), Mission(system)

    yield start
    for truth, sdk in made:
        truth.close()
        sdk.destroy()


def wait_healthy(tel: Telemetry, truth: TruthListener) -> None:
    truth.wait(lambda: truth.home is not None and tel.health().is_global_position_ok
               and tel.health().is_home_position_ok, 30.0, "MAVSDK health (global position, home)")


def test_heli_mavsdk_full_flight(flight):
    s, truth, system, tel, act, mis = flight("heli")
    assert system.has_autopilot() and 1 <= system.get_system_id() <= 255
    wait_healthy(tel, truth)

    # Telemetry: MAVSDK sees the vehicle where the plant has it.
    home = truth.home
    mh = tel.home()
    assert abs(mh.latitude_deg - home.lat_deg) < 1e-6 and abs(mh.longitude_deg - home.lon_deg) < 1e-6
    pos = tel.position()
    est_ne = lla_to_ned(pos.latitude_deg, pos.longitude_deg, 0.0, home)
    assert math.hypot(est_ne[0] - truth.pos_ned[0], est_ne[1] - truth.pos_ned[1]) < 3.0
    att = tel.attitude_euler()
    assert abs(att.roll_deg) < 10 and abs(att.pitch_deg) < 10 and math.isfinite(att.yaw_deg)
    assert FlightMode(tel.flight_mode()) == FlightMode.HOLD  # LOITER at start
    # (Not asserted before arming: a disarmed heli whose baro estimate drifts
    # above LANDED_ALT_M is reported IN_AIR by the commander; see the report.)
    assert truth.height_m < 1.0

    # Arm and take off to 10 m (MAVSDK switches to GUIDED itself).
    act.set_takeoff_altitude(10.0)
    act.arm()
    truth.wait(lambda: truth.armed, 5.0, "armed (heartbeat)")
    act.takeoff()
    truth.wait(lambda: truth.height_m > 9.0, 40.0, "takeoff to 10 m")
    truth.wait(lambda: abs(truth.height_m - 10.0) < 1.0 and tel.in_air(), 20.0, "hover at 10 m")
    assert FlightMode(tel.flight_mode()) == FlightMode.OFFBOARD  # MAVSDK's name for ArduCopter GUIDED

    # goto_location: absolute (MSL) altitude, 20 m north at 15 m above home.
    lat, lon = offset_deg(home, 20.0, 0.0)
    act.goto_location(lat, lon, home.alt_m + 15.0, float("nan"))
    truth.wait(lambda: math.hypot(truth.pos_ned[0] - 20.0, truth.pos_ned[1]) < 1.5
               and abs(truth.height_m - 15.0) < 1.0, 60.0, "goto 20 m N at 15 m")

    # Mission: MAVSDK puts its first waypoint at seq 0 (flown: not at home).
    corners = [(20.0, 20.0), (0.0, 20.0), (0.0, 0.0)]
    items = []
    for n, e in corners:
        la, lo = offset_deg(home, n, e)
        items.append(MissionItem(latitude_deg=la, longitude_deg=lo, relative_altitude_m=12.0,
                                 is_fly_through=True, acceptance_radius_m=2.0))
    mis.upload_mission(MissionPlan(items))
    start_idx = len(truth.track)
    mis.start_mission()
    truth.wait(lambda: mis.is_mission_finished(), 120.0, "MAVSDK mission finished")
    prog = mis.mission_progress()
    assert (prog.current, prog.total) == (3, 3)
    # The listener is a second client on its own port: give it the tick MAVSDK may be ahead by.
    truth.wait(lambda: truth.reached[-3:] == [0, 1, 2], 2.0, "MISSION_ITEM_REACHED 0, 1, 2 on the listener")
    for n, e in corners:
        assert truth.min_dist_h((n, e), start_idx) < 2.5, f"mission corner {(n, e)} not flown"
    assert abs(truth.height_m - 12.0) < 1.5

    # RTL: climbs to NAV_RTL_ALT_M (15 m) and comes home; land over home from there.
    act.return_to_launch()
    truth.wait(lambda: FlightMode(tel.flight_mode()) == FlightMode.RETURN_TO_LAUNCH, 5.0, "RTL mode")
    # Over home and settled (RTL brakes onto home): a LAND sent while still moving lands where
    # the vehicle stops, up to a metre further on.
    truth.wait(lambda: math.hypot(truth.pos_ned[0], truth.pos_ned[1]) < 1.5 and truth.height_m > 5.0
               and math.hypot(*truth.vel_ned_m_s[:2]) < 0.3, 60.0, "RTL back over home, settled")
    act.land()
    truth.wait(lambda: not truth.armed, 90.0, "landed and disarmed")
    assert truth.height_m < 0.5, f"disarmed at {truth.height_m:.1f} m: {truth.texts[-8:]}"
    assert math.hypot(truth.pos_ned[0], truth.pos_ned[1]) < 2.0
    assert LandedState(tel.landed_state()) == LandedState.ON_GROUND


def test_wing_mavsdk_mission(flight):
    # Hand launch at 100 m: the disarmed glide gives ~20 s of sim time to arm.
    s, truth, system, tel, act, mis = flight("elevon", "--alt", "100")
    wait_healthy(tel, truth)
    assert tel.in_air() and truth.height_m > 20.0
    act.arm()
    truth.wait(lambda: truth.armed, 5.0, "armed (heartbeat)")

    home = truth.home
    corners = [(600.0, 0.0), (600.0, 600.0), (0.0, 600.0)]
    items = []
    for n, e in corners:
        la, lo = offset_deg(home, n, e)
        items.append(MissionItem(latitude_deg=la, longitude_deg=lo, relative_altitude_m=100.0,
                                 is_fly_through=True, acceptance_radius_m=30.0))
    mis.upload_mission(MissionPlan(items))
    start_idx = len(truth.track)
    mis.start_mission()
    truth.wait(lambda: FlightMode(tel.flight_mode()) == FlightMode.MISSION, 5.0, "AUTO (MISSION) mode")
    truth.wait(lambda: mis.mission_progress().current >= 1, 60.0, "progress past item 0")
    truth.wait(lambda: mis.is_mission_finished(), 200.0, "MAVSDK mission finished")
    prog = mis.mission_progress()
    assert (prog.current, prog.total) == (3, 3)
    # The listener is a second client on its own port: give it the tick MAVSDK may be ahead by.
    truth.wait(lambda: truth.reached[-3:] == [0, 1, 2], 2.0, "MISSION_ITEM_REACHED 0, 1, 2 on the listener")
    # Straight in to the first corner: within its acceptance radius. The wing
    # turns wide (~150 m radius), so later corners are passed "along track".
    assert truth.min_dist_h(corners[0], start_idx) < 35.0
    for n, e in corners[1:]:
        assert truth.min_dist_h((n, e), start_idx) < 160.0, f"wing corner {(n, e)} not flown"
    pts = np.array(truth.track[start_idx:])
    assert pts[:, 0].max() > 580.0 and pts[:, 1].max() > 580.0  # went round the far corner
    assert abs(truth.height_m - 100.0) < 25.0
    assert -pts[:, 2].min() > 30.0  # never near the ground once armed
