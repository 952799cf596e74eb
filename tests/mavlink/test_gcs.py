"""GcsInterface over a real UDP link with a pymavlink client: MAV_CMD_PREFLIGHT_CALIBRATION.

One thread: each tick samples the (grounded, still) helicopter's sensors,
runs the autopilot and the ground-station side on simulation time, then
drains what the client received. The plant is not stepped: the vehicle
stands on its skids, level, with the seeded accelerometer bias.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: E402

from mavpilot.autopilot import Autopilot  # noqa: E402
from mavpilot.mavlink.gcs import GcsInterface  # noqa: E402
from mavpilot.mavlink.links import open_link  # noqa: E402
from mavpilot.mavlink.router import Router  # noqa: E402
from mavpilot.models import load_vehicle  # noqa: E402
from sitl.world import World  # noqa: E402

CAL = M.MAV_CMD_PREFLIGHT_CALIBRATION


class Bench:
    """Autopilot + GcsInterface on a UDP link, a pymavlink client, one simulation clock."""

    def __init__(self, seed: int = 3) -> None:
        vehicle = load_vehicle("heli")
        self.world = World(vehicle, start={"airborne": False}, seed=seed)
        self.ap = Autopilot(vehicle, "cascaded", home=self.world.home)
        self.router = Router(1, 1)
        link = open_link("udpin:127.0.0.1:0")
        self.router.add_link(link)
        self.gcs = GcsInterface(self.ap, self.router)
        self.client = mavutil.mavlink_connection(f"udpout:127.0.0.1:{link.local_address[1]}",
                                                 source_system=255, source_component=190)
        self.dt_us = int(round(1e6 / self.ap.base_rate_hz))
        self.k = 0
        self.got: list = []

    def close(self) -> None:
        self.client.close()
        self.router.close()

    def run(self, seconds: float, until=None) -> None:
        """Tick ``seconds`` of simulation time (stop early once ``until(got)`` holds)."""
        for _ in range(int(round(seconds * 1e6 / self.dt_us))):
            t_us = self.k * self.dt_us
            self.k += 1
            imu, gps = self.world.sample_sensors(t_us)
            if gps is not None:
                self.ap.on_gps(gps)
            self.ap.on_sensor(imu)
            self.ap.post_tick()
            self.gcs.tick(t_us)
            self._drain()
            if until is not None and until(self.got):
                return

    def _drain(self, wait_s: float = 0.0) -> None:
        deadline = time.monotonic() + wait_s
        while True:
            msg = self.client.recv_match(blocking=wait_s > 0, timeout=0.05)
            if msg is not None:
                self.got.append(msg)
            elif time.monotonic() >= deadline:
                return

    def command(self, *params: float) -> list:
        """Send PREFLIGHT_CALIBRATION with ``params`` (p1..p7) and tick until its first ACK."""
        self.got.clear()
        p = list(params) + [0.0] * (7 - len(params))
        self.client.mav.command_long_send(1, 1, CAL, 0, *p)
        time.sleep(0.01)  # let the datagram land before the next poll
        self.run(1.0, until=lambda got: bool(self.acks(got)))
        return self.acks()

    def acks(self, got=None) -> list[int]:
        return [m.result for m in (self.got if got is None else got)
                if m.get_type() == "COMMAND_ACK" and m.command == CAL]

    def of(self, mtype: str) -> list:
        return [m for m in self.got if m.get_type() == mtype]

    def texts(self) -> list[str]:
        return [m.text for m in self.of("STATUSTEXT")]

    def offsets_sent(self) -> dict[str, float]:
        return {m.param_id: m.param_value for m in self.of("PARAM_VALUE") if m.param_id.startswith("EST_ACC_OFS")}


@pytest.fixture
def bench():
    b = Bench()
    b.run(3.0)  # boot: estimator aligned, GPS fix
    yield b
    b.close()


def test_simple_calibration_acks_in_progress_then_sends_offsets_text_and_accepted(bench):
    assert bench.command(0, 0, 0, 0, 4) == [M.MAV_RESULT_IN_PROGRESS]
    bench.run(2.5, until=lambda got: len(bench.acks(got)) >= 2)
    bench._drain(0.2)
    assert bench.acks() == [M.MAV_RESULT_IN_PROGRESS, M.MAV_RESULT_ACCEPTED]
    done = [m for m in bench.of("STATUSTEXT") if m.text.startswith("Accel calibration done")]
    assert len(done) == 1 and done[0].severity == M.MAV_SEVERITY_INFO
    # The STATUSTEXT saying why comes before the final ACK (same tick, text first).
    final = next(i for i, m in enumerate(bench.got) if m.get_type() == "COMMAND_ACK"
                 and m.result == M.MAV_RESULT_ACCEPTED)
    assert bench.got.index(done[0]) < final
    sent = bench.offsets_sent()
    bias = bench.world.sensors.accel_bias_m_s2
    assert sorted(sent) == ["EST_ACC_OFS_X", "EST_ACC_OFS_Y", "EST_ACC_OFS_Z"]
    np.testing.assert_allclose([sent["EST_ACC_OFS_X"], sent["EST_ACC_OFS_Y"]], bias[:2], atol=0.01)
    # z: the bias plus the plant's g (9.81) minus the estimator's (9.80665).
    assert sent["EST_ACC_OFS_Z"] == pytest.approx(bias[2] + 9.81 - 9.80665, abs=0.01)
    assert bench.ap.params["EST_ACC_OFS_Y"] == pytest.approx(sent["EST_ACC_OFS_Y"], abs=1e-6)
    # The estimate is level now (the grounded vehicle is level): roll was ~ -b_y/g = -2.7 deg.
    assert np.degrees(np.abs(bench.ap.state.euler_rad[:2])).max() < 0.2


def test_board_level_sets_x_and_y_only(bench):
    assert bench.command(0, 0, 0, 0, 2) == [M.MAV_RESULT_IN_PROGRESS]
    bench.run(2.5, until=lambda got: len(bench.acks(got)) >= 2)
    bench._drain(0.2)
    assert bench.acks()[-1] == M.MAV_RESULT_ACCEPTED
    assert sorted(bench.offsets_sent()) == ["EST_ACC_OFS_X", "EST_ACC_OFS_Y"]
    assert bench.ap.params["EST_ACC_OFS_Z"] == 0.0
    assert any(t.startswith("Accel calibration done (level)") for t in bench.texts())


def test_a_noisy_vehicle_fails_with_text_and_failed_ack_and_keeps_the_offsets(bench):
    bench.ap.params.set("EST_CAL_ACC_SD", 0.005)  # below the accel noise (0.015 m/s^2): "moving"
    assert bench.command(0, 0, 0, 0, 4) == [M.MAV_RESULT_IN_PROGRESS]
    bench.run(2.5, until=lambda got: len(bench.acks(got)) >= 2)
    bench._drain(0.2)
    assert bench.acks() == [M.MAV_RESULT_IN_PROGRESS, M.MAV_RESULT_FAILED]
    assert "Accel calibration FAILED: vehicle moved" in bench.texts()
    assert bench.offsets_sent() == {}


@pytest.mark.parametrize("params, text", [
    ((0, 0, 0, 0, 1), "Calibration param5 1 unsupported: use 4 or 2"),  # 6-point: needs the user
    ((1, 0, 0, 0, 0), "Calibration param1 1 unsupported"),              # gyro
    ((0, 0, 0, 0, 0), "Calibration param5 0 unsupported: use 4 or 2"),
    ((0, 0, 0, 0, 4, 0, 1), "Calibration param7 1 unsupported"),        # ESC, with an accel request
])
def test_other_calibrations_are_unsupported_with_a_reason(bench, params, text):
    assert bench.command(*params) == [M.MAV_RESULT_UNSUPPORTED]
    bench._drain(0.2)
    assert text in bench.texts()
    assert not bench.ap.estimator.accel_cal_running


def test_refused_while_armed_or_already_running(bench):
    assert bench.command(0, 0, 0, 0, 4, math.nan, math.nan) == [M.MAV_RESULT_IN_PROGRESS]  # NaN = 0
    bench.run(2.5, until=lambda got: len(bench.acks(got)) >= 2)
    assert bench.acks()[-1] == M.MAV_RESULT_ACCEPTED
    bench.ap.params.set("EST_CAL_T", 10.0)
    assert bench.command(0, 0, 0, 0, 2) == [M.MAV_RESULT_IN_PROGRESS]
    bench.run(2.1)  # past the duplicate window: a new request, not a retransmission
    assert bench.command(0, 0, 0, 0, 4) == [M.MAV_RESULT_TEMPORARILY_REJECTED]
    bench._drain(0.2)
    assert "Accel calibration already running" in bench.texts()
    result, _ = bench.ap.arm(True, force=True)
    assert result == M.MAV_RESULT_ACCEPTED
    bench.run(0.5)
    # (NaN p6: not the same request as the one above, which would be a duplicate)
    assert bench.command(0, 0, 0, 0, 4, math.nan) == [M.MAV_RESULT_TEMPORARILY_REJECTED]
    bench._drain(0.2)
    assert "Accel calibration: disarm first" in bench.texts()


# -- guided setpoints: POSITION_TARGET_TYPEMASK per axis ---------------------------------

@pytest.fixture
def guided(bench):
    """The bench in GUIDED, with the navigator's guided_target calls recorded."""
    from mavpilot.commander.modes import ModeTable

    assert bench.ap.set_mode(ModeTable("helicopter").number("GUIDED"))[0] == M.MAV_RESULT_ACCEPTED
    bench.run(0.2)
    calls = []
    bench.ap.guided_target = lambda pos, vel, yaw, yaw_rate: calls.append((pos, vel, yaw, yaw_rate)) or (True, "")
    bench.calls = calls
    return bench


def _sent(bench, send) -> tuple:
    bench.calls.clear()
    send(bench.client.mav)
    time.sleep(0.01)
    bench.run(0.1, until=lambda got: bool(bench.calls))
    assert bench.calls, "the setpoint did not reach the navigator"
    return bench.calls[-1]


VEL_YAW_IGNORED = (0b111 << 3) | (0b111 << 6) | (1 << 10) | (1 << 11)


def test_an_ignored_z_is_not_commanded_but_x_and_y_are(guided):
    pos, vel, yaw, _ = _sent(guided, lambda mav: mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, VEL_YAW_IGNORED | 0b100, 3.0, -2.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0))
    np.testing.assert_array_equal(pos[:2], [3.0, -2.0])
    assert math.isnan(pos[2])  # z = 0 in the message, but ignored: keep the altitude
    assert vel is None and math.isnan(yaw)


def test_velocity_axes_are_masked_one_by_one(guided):
    pos, vel, _, _ = _sent(guided, lambda mav: mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b111 | (0b100 << 3) | (0b111 << 6) | (1 << 10) | (1 << 11),
        0, 0, 0, 1.5, -0.5, 9.0, 0, 0, 0, 0, 0))
    assert pos is None
    np.testing.assert_array_equal(vel[:2], [1.5, -0.5])
    assert math.isnan(vel[2])


def test_body_frame_offset_with_one_horizontal_axis_ignored_is_rotated_by_the_heading(guided):
    yaw = float(guided.ap.state.euler_rad[2])
    here = np.array(guided.ap.state.pos_ned_m, float)
    pos, _, _, _ = _sent(guided, lambda mav: mav.set_position_target_local_ned_send(
        0, 1, 1, M.MAV_FRAME_BODY_OFFSET_NED, VEL_YAW_IGNORED | 0b110, 5.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0))
    # 5 m straight ahead (the ignored y is no sideways offset), z not commanded
    # (the estimate moves a little over the ticks the message takes to arrive)
    np.testing.assert_allclose(pos[:2] - here[:2], [5.0 * math.cos(yaw), 5.0 * math.sin(yaw)], atol=0.1)
    assert math.isnan(pos[2])


def test_a_global_target_with_its_altitude_ignored_keeps_the_altitude(guided):
    home = guided.ap.home
    pos, _, _, _ = _sent(guided, lambda mav: mav.set_position_target_global_int_send(
        0, 1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, VEL_YAW_IGNORED | 0b100,
        int(round(home.lat_deg * 1e7)) + 900, int(round(home.lon_deg * 1e7)), 0.0, 0, 0, 0, 0, 0, 0, 0, 0))
    assert pos[0] == pytest.approx(10.0, abs=0.2) and abs(pos[1]) < 0.2
    assert math.isnan(pos[2])


# -- commands: NaN means "unchanged", specific results ------------------------------------

def _ack(bench, command: int, *params: float) -> int:
    """Send COMMAND_LONG ``command`` with ``params`` (p1..p7) and tick until its ACK; the result."""
    bench.got.clear()
    p = list(params) + [0.0] * (7 - len(params))
    bench.client.mav.command_long_send(1, 1, command, 0, *p)
    time.sleep(0.01)

    def acked(got):
        return any(m.get_type() == "COMMAND_ACK" and m.command == command for m in got)

    bench.run(1.0, until=acked)
    acks = [m.result for m in bench.got if m.get_type() == "COMMAND_ACK" and m.command == command]
    assert acks, f"no COMMAND_ACK for {command}"
    return acks[-1]


def test_arm_with_a_nan_force_parameter_arms_unforced(bench):
    assert _ack(bench, M.MAV_CMD_COMPONENT_ARM_DISARM, 1, math.nan) == M.MAV_RESULT_ACCEPTED
    assert bench.ap.status.armed


def test_set_mode_refuses_a_fractional_mode_number(bench):
    assert _ack(bench, M.MAV_CMD_DO_SET_MODE, 1, 4.7) == M.MAV_RESULT_DENIED
    assert bench.ap.status.mode_name != "GUIDED"
    assert _ack(bench, M.MAV_CMD_DO_SET_MODE, 1, 4) == M.MAV_RESULT_ACCEPTED


def test_change_speed_takes_no_change_and_default_and_refuses_climb_rates(bench):
    nav = bench.ap.navigator
    assert _ack(bench, M.MAV_CMD_DO_CHANGE_SPEED, 1, 3.0, -1) == M.MAV_RESULT_ACCEPTED
    assert nav._speed == 3.0
    assert _ack(bench, M.MAV_CMD_DO_CHANGE_SPEED, 1, -1, -1) == M.MAV_RESULT_ACCEPTED  # no change
    assert nav._speed == 3.0
    assert _ack(bench, M.MAV_CMD_DO_CHANGE_SPEED, 1, -2, -1) == M.MAV_RESULT_ACCEPTED  # default
    assert math.isnan(nav._speed)
    assert _ack(bench, M.MAV_CMD_DO_CHANGE_SPEED, 2, 0.5, -1) == M.MAV_RESULT_UNSUPPORTED  # a climb rate
    assert math.isnan(nav._speed)
    assert _ack(bench, M.MAV_CMD_DO_CHANGE_SPEED, math.nan, 4.0, -1) == M.MAV_RESULT_ACCEPTED  # NaN type
    assert nav._speed == 4.0
    assert _ack(bench, M.MAV_CMD_DO_CHANGE_SPEED, 1, math.nan, -1) == M.MAV_RESULT_ACCEPTED  # NaN: no change
    assert nav._speed == 4.0


def test_mission_current_outside_auto_is_the_stored_current_item(bench):
    from mavpilot.navigation import mission as ms

    home = ms.MissionItem(0, ms.FRAME_GLOBAL, ms.NAV_WAYPOINT, x=int(bench.ap.home.lat_deg * 1e7),
                          y=int(bench.ap.home.lon_deg * 1e7), z=bench.ap.home.alt_m)
    wps = [ms.MissionItem(i, ms.FRAME_GLOBAL_RELATIVE_ALT_INT, ms.NAV_WAYPOINT, x=home.x + 100 * i, y=home.y, z=10.0)
           for i in (1, 2, 3)]
    bench.ap.mission.replace_all([home, *wps])
    bench.ap.mission.set_current(3)
    bench.run(0.2)
    msg = bench.gcs.telemetry.mission_current()
    assert (msg.seq, msg.total, msg.mission_mode) == (3, 3, 2)  # suspended: another mode flies


def test_a_mode_command_repeated_after_another_mode_change_switches_again(bench):
    from mavpilot.commander.modes import ModeTable

    modes = ModeTable("helicopter")
    assert _ack(bench, M.MAV_CMD_DO_SET_MODE, 1, modes.number("GUIDED")) == M.MAV_RESULT_ACCEPTED
    assert bench.ap.set_mode(modes.number("LOITER"))[0] == M.MAV_RESULT_ACCEPTED  # e.g. SET_MODE, a failsafe
    bench.run(0.2)
    assert bench.ap.status.mode_name == "LOITER"
    assert _ack(bench, M.MAV_CMD_DO_SET_MODE, 1, modes.number("GUIDED")) == M.MAV_RESULT_ACCEPTED
    bench.run(0.2)
    assert bench.ap.status.mode_name == "GUIDED"  # run again, not answered from the duplicate cache


def test_a_refused_arm_says_each_reason_once():
    b = Bench()
    try:
        b.ap.params.set("ARM_TILT_DEG", 1.0)  # the seeded accel bias reads as ~2.7 deg of roll
        b.run(0.3)
        assert _ack(b, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_FAILED
        b._drain(0.2)
        texts = b.texts()
        assert texts and all(t.startswith("PreArm: ") for t in texts), texts
        assert len(texts) == len(set(texts))
    finally:
        b.close()


def test_takeoff_with_a_nan_altitude_climbs_to_the_default_take_off_altitude(bench):
    from mavpilot.commander.modes import ModeTable

    assert bench.ap.set_mode(ModeTable("helicopter").number("GUIDED"))[0] == M.MAV_RESULT_ACCEPTED
    assert bench.ap.arm(True)[0] == M.MAV_RESULT_ACCEPTED
    bench.run(0.2)
    assert _ack(bench, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, math.nan) == M.MAV_RESULT_ACCEPTED
    assert bench.ap.navigator._takeoff_alt == bench.ap.params["NAV_TKOFF_ALT_M"]


def test_land_with_a_position_lands_there_and_an_unset_one_lands_here(bench):
    home = bench.ap.home
    asked = []
    land_at = bench.ap.land_at
    bench.ap.land_at = lambda pos=None: asked.append(pos) or land_at(pos)
    assert _ack(bench, M.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, home.lat_deg + 20 / 111_320.0,
                home.lon_deg, 0) == M.MAV_RESULT_ACCEPTED
    assert asked[0][0] == pytest.approx(20.0, abs=0.5) and abs(asked[0][1]) < 0.5
    bench.run(2.1)
    assert _ack(bench, M.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, 0, 0, 0) == M.MAV_RESULT_ACCEPTED  # 0/0: here
    assert len(asked) == 1  # no point asked for: LAND lands where it starts
