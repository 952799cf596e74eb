"""The autopilot process loop (HostedVehicle) against a fake plant on a socketpair."""

import socket

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.autopilot import Autopilot
from mavpilot.autopilot_host import HostedVehicle, PlantGone
from mavpilot.cli import CliError
from mavpilot.mavlink import hil
from mavpilot.models import load_vehicle
from mavpilot.navigation.geodesy import DEFAULT_HOME
from mavpilot.params import ParamStore
from mavpilot.process import SimLink, parse_home
from mavpilot.topics import GpsSample, SensorSample
from sitl.plant_server import truth_to_msg
from sitl.world import World


class _Sim:
    def __init__(self, sock):
        self.sock, self.address = sock, "socketpair"

    def close(self):
        self.sock.close()


def _vehicle(sysid=4):
    plant_end, ap_end = socket.socketpair()
    ap = Autopilot(load_vehicle("heli"), None, ParamStore(), DEFAULT_HOME)
    return HostedVehicle(ap, _Sim(ap_end), [], sysid), plant_end


def test_each_sensor_sample_is_answered_with_its_timestamp_after_gps_and_truth():
    v, plant = _vehicle()
    v.hello()
    r, w = hil.FrameReader(), hil.FrameWriter(4, 51)
    assert [mid for mid, _ in r.feed(plant.recv(4096))] == [mavlink2.MAVLINK_MSG_ID_HEARTBEAT]
    world = World(load_vehicle("heli"), seed=2)
    for k in range(3):
        imu, gps = world.sample_sensors(k * 20_000)
        frames = [w.message(truth_to_msg(world.truth, world.home))]
        if k == 0:
            frames.insert(0, hil.gps_frame(w, GpsSample(0, 3, DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg,
                                                         DEFAULT_HOME.alt_m, np.zeros(3))))
        plant.sendall(b"".join(frames) + w.sensor(imu))
        assert v.serve() is True
        (mid, f), = r.feed(plant.recv(4096))
        act = hil.msg_to_actuators(f, 4)
        assert mid == hil.HIL_ACTUATOR_CONTROLS_ID and act.timestamp_us == k * 20_000 == v.t_us
        assert f.flags & hil.LOCKSTEP_FLAG
    assert v.ap.last_gps is not None and v.ap.last_gps.timestamp_us == 0
    assert v.gcs.telemetry.truth.get_type() == "HIL_STATE_QUATERNION"
    v.close()
    plant.close()


def test_a_message_without_a_sensor_sample_runs_no_tick_and_a_closed_plant_is_reported():
    v, plant = _vehicle(sysid=9)
    plant.sendall(hil.FrameWriter(9, 51).message(mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3)))
    assert v.serve() is False and v.ap.state is None
    plant.close()
    with pytest.raises(PlantGone, match="sysid 9"):
        v.serve()
    v.close()


def test_bad_sim_address_and_home_are_cli_errors():
    with pytest.raises(CliError, match="tcp:HOST:PORT"):
        SimLink("udp:127.0.0.1:4560", 1)
    with pytest.raises(CliError, match="LAT,LON,ALT"):
        parse_home("1,2")
    assert parse_home("10,20,30").alt_m == 30.0
