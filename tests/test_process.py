"""The autopilot process loop (HostedVehicle) against a fake plant on a socketpair."""

import socket

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.autopilot import Autopilot
from mavpilot.autopilot_host import HostedVehicle, PlantGone, SocketIO
from mavpilot.cli import CliError
from mavpilot.mavlink import hil
from mavpilot.models import load_vehicle
from mavpilot.navigation.geodesy import DEFAULT_HOME
from mavpilot.params import ParamStore
from mavpilot.process import SimLink, parse_home
from mavpilot.topics import GpsSample, SensorSample
from sitl.plant_server import truth_to_msg
from sitl.world import World


class _Sim(SocketIO):
    def __init__(self, sock):
        self.sock, self.address = sock, "socketpair"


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
        SimLink("udp:127.0.0.1:4560")
    with pytest.raises(CliError, match="LAT,LON,ALT"):
        parse_home("1,2")
    assert parse_home("10,20,30").alt_m == 30.0


# -- the serial plant link on a real pty ----------------------------------------------
def _pty_at(link):
    """A raw pty whose slave device is linked at ``link``; returns (master fd, slave fd)."""
    import os
    import tty

    master, slave = os.openpty()
    tty.setraw(slave)
    tmp = str(link) + ".tmp"
    os.symlink(os.ttyname(slave), tmp)
    os.replace(tmp, link)
    return master, slave


def _read_frames(fd, reader, want_id, timeout_s=5.0):
    import os
    import select

    out = []
    while not any(mid == want_id for mid, _ in out):
        r, _, _ = select.select([fd], [], [], timeout_s)
        assert r, f"nothing from the autopilot (waiting for msg {want_id})"
        out += reader.feed(os.read(fd, 65536))
    return out


def test_serial_plant_link_answers_repeats_once_feeds_battery_and_survives_an_unplug(tmp_path):
    import os
    import threading

    from mavpilot.process import SerialSimLink, open_sim_link

    link = tmp_path / "board"
    master, slave = _pty_at(link)
    sim = open_sim_link(f"serial:{link}:921600")
    assert isinstance(sim, SerialSimLink) and sim.reconnects
    ap = Autopilot(load_vehicle("heli"), None, ParamStore(), DEFAULT_HOME)
    v = HostedVehicle(ap, sim, [], 3)
    r, w = hil.FrameReader(), hil.FrameWriter(3, 51)
    v.hello()
    _read_frames(master, r, mavlink2.MAVLINK_MSG_ID_HEARTBEAT)
    world = World(load_vehicle("heli"), seed=2)
    imu, _ = world.sample_sensors(0)
    frame = w.message(hil.battery_to_msg(11.1, 9.5, 0.42)) + w.sensor(imu)
    os.write(master, frame)
    assert v.serve() is True
    (mid, act), = _read_frames(master, r, hil.HIL_ACTUATOR_CONTROLS_ID)
    assert act.time_usec == 0 and ap.battery.remaining_frac == 0.42 and ap.battery_current_a == 9.5
    assert ap.commander._battery_in is ap.battery
    os.write(master, w.sensor(imu))  # the same sample again: answered, no second tick
    assert v.serve() is False
    (mid, again), = _read_frames(master, r, hil.HIL_ACTUATOR_CONTROLS_ID)
    assert again.get_msgbuf() == act.get_msgbuf()

    # Unplug: our side closes and the device link disappears; it comes back 0.3 s later.
    os.close(master)
    os.close(slave)
    os.unlink(link)
    new = {}
    timer = threading.Timer(0.3, lambda: new.update(fds=_pty_at(link)))
    timer.start()
    assert v.serve() is False  # hung up -> reopened (blocks until the device is back)
    timer.join()
    master, slave = new["fds"]
    assert sim.reopens == 1
    _read_frames(master, hil.FrameReader(), mavlink2.MAVLINK_MSG_ID_HEARTBEAT)  # hello again
    imu, _ = world.sample_sensors(20_000)
    os.write(master, w.sensor(imu))
    assert v.serve() is True and v.t_us == 20_000
    v.close()
    os.close(master)
    os.close(slave)


def test_bad_serial_sim_addresses_are_cli_errors(tmp_path):
    from mavpilot.process import SerialSimLink, open_sim_link

    with pytest.raises(CliError, match="serial:DEVICE:BAUD"):
        open_sim_link("serial:/dev/ttyX")
    with pytest.raises(CliError, match="cannot open"):
        SerialSimLink(str(tmp_path / "missing"), 921600, retry_s=0.05, wait_s=0.1)
