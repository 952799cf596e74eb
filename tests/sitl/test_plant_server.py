"""The plant server: one clock for a mixed team, lockstep determinism, and a vanished autopilot."""

import socket
import threading

import numpy as np
import pytest

from mavpilot.mavlink import hil
from mavpilot.models import load_vehicle
from mavpilot.sitl_harness import free_instance
from mavpilot.topics import ActuatorControls
from sitl.plant_server import AutopilotGone, PlantServer
from sitl.world import World


def _server(duration_s: float, seed: int = 3):
    base = 4560 + free_instance(count=2)
    worlds = [World(load_vehicle("heli"), seed=seed), World(load_vehicle("elevon"), start={"airborne": True}, seed=seed + 1)]
    srv = PlantServer(worlds, [50.0, 30.0], [base, base + 1], speedup=0, duration_s=duration_s)
    srv.listen()
    return srv, base


class _FakeAutopilot:
    """Answers every HIL_SENSOR with fixed controls; records what it received."""

    def __init__(self, port: int, sysid: int, n_act: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port))
        self.w, self.r = hil.FrameWriter(sysid, 1), hil.FrameReader()
        self.n_act = n_act
        self.sensors, self.gps, self.truth, self.battery = [], 0, 0, []
        self.truth_us = []  # (time_usec of the truth, of the sensor sample it came with)
        self.seqs = []  # MAVLink sequence number of every message from the plant, in arrival order
        self.reads = []  # message ids of each read
        from pymavlink.dialects.v20 import ardupilotmega as m
        self.sock.sendall(self.w.message(m.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3)))

    def serve(self, stop_after: int | None = None) -> None:
        while stop_after is None or len(self.sensors) < stop_after:
            data = self.sock.recv(65536)
            if not data:
                return
            msgs = self.r.feed(data)
            self.reads.append([mid for mid, _ in msgs])
            self.seqs.extend(f.get_seq() for _, f in msgs)
            for mid, f in msgs:
                if mid == hil.HIL_SENSOR_ID:
                    s = hil.msg_to_sensor(f)
                    self.sensors.append((s.timestamp_us, tuple(s.accel_body_m_s2)))
                    u = np.full(self.n_act, 0.1)
                    self.sock.sendall(self.w.actuators(ActuatorControls(s.timestamp_us, u, True)))
                elif mid == hil.HIL_GPS_ID:
                    self.gps += 1
                elif mid == hil.BATTERY_STATUS_ID:
                    self.battery.append(hil.msg_to_battery(f, 0)[0])
                else:
                    self.truth += 1
                    self.truth_us.append((f.time_usec, self.sensors[-1][0]))
        self.sock.close()


def _fly(duration_s: float, seed: int = 3):
    srv, base = _server(duration_s, seed)
    result = {}
    t = threading.Thread(target=lambda: result.setdefault("rc", (srv.accept(), srv.run())[1]))
    t.start()
    aps = [_FakeAutopilot(base, 1, 4), _FakeAutopilot(base + 1, 2, 3)]
    threads = [threading.Thread(target=a.serve) for a in aps]
    for th in threads:
        th.start()
    t.join(30)
    srv.close()
    for th in threads:
        th.join(10)
    return result.get("rc"), aps


def test_each_step_sends_gps_and_battery_before_the_sensor_sample_and_last_steps_truth_after_it():
    _, aps = _fly(1.0)
    for ap in aps:
        steps = [ids for ids in ap.reads if hil.HIL_SENSOR_ID in ids]
        assert len(steps) == len(ap.sensors)  # one write per step, read whole on loopback
        for ids in steps:
            k = ids.index(hil.HIL_SENSOR_ID)
            assert set(ids[:k]) <= {hil.HIL_GPS_ID, hil.BATTERY_STATUS_ID}
            assert ids[k + 1:] in ([], [115])  # HIL_STATE_QUATERNION (truth) last
        assert any(ids[-1] == 115 for ids in steps) and any(ids[0] == hil.HIL_GPS_ID for ids in steps)
        # The truth is built after its own frame went out, so it rides on the next one, packed
        # last: the link's sequence numbers stay in order (readers count gaps as losses).
        seqs = [seq for seq in ap.seqs]
        assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:])), seqs[:20]
        dt_us = ap.sensors[1][0]  # the first sample is at t = 0
        assert ap.truth_us and all(t_sensor - t_truth == dt_us for t_truth, t_sensor in ap.truth_us)


def test_mixed_team_runs_each_vehicle_at_its_rate_on_one_clock():
    rc, (heli, wing) = _fly(2.0)
    assert rc == 0
    assert [t for t, _ in heli.sensors] == [k * 20_000 for k in range(100)]
    assert [t for t, _ in wing.sensors] == [k * 33_333 for k in range(61)]  # 60 * 33333 us < 2 s
    assert heli.gps >= 5 and wing.gps >= 5
    # 10 Hz: every 5th heli step, every 3rd wing step; each with the next frame, so the
    # wing's last (step 60) is never sent.
    assert (heli.truth, wing.truth) == (20, 20)
    assert (len(heli.battery), len(wing.battery)) == (2, 3)  # 1 Hz of sim time: steps 0, 50 / 0, 30, 60
    b0, b1 = heli.battery
    assert 12.0 < b0.voltage_v < 12.7 and b0.remaining_frac == 1.0 and b1.voltage_v < b0.voltage_v


def test_lockstep_flight_is_the_same_for_a_seed_and_differs_for_another():
    _, a = _fly(1.0, seed=3)
    _, b = _fly(1.0, seed=3)
    _, c = _fly(1.0, seed=4)
    assert a[0].sensors == b[0].sensors and a[1].sensors == b[1].sensors
    assert a[0].sensors != c[0].sensors


def test_an_autopilot_closing_its_link_is_named():
    srv, base = _server(60.0)
    err = {}

    def run():
        try:
            srv.accept()
            srv.run()
        except AutopilotGone as exc:
            err["exc"] = exc

    t = threading.Thread(target=run)
    t.start()
    heli, wing = _FakeAutopilot(base, 1, 4), _FakeAutopilot(base + 1, 2, 3)
    th = threading.Thread(target=heli.serve)
    th.start()
    wing.serve(stop_after=10)  # then closes
    t.join(30)
    srv.close()
    th.join(10)
    assert "sysid 2" in str(err["exc"]) and str(base + 1) in str(err["exc"])
    assert srv.t_us == pytest.approx(10 * 33_333, abs=40_000)


def test_mismatched_ports_and_bad_speedup_are_refused():
    w = World(load_vehicle("heli"), seed=1)
    with pytest.raises(ValueError, match="one rate, port and sysid"):
        PlantServer([w, w], [50.0, 50.0], [5000])
    with pytest.raises(ValueError, match="speedup"):
        PlantServer(w, 50.0, 5000, speedup=-1)


def test_serial_pty_plant_resends_a_lost_frame_and_ignores_a_stale_answer(tmp_path):
    import os
    import select

    from pymavlink.dialects.v20 import ardupilotmega as m

    from sitl.serial_port import SerialPort

    link = str(tmp_path / "board")
    srv = PlantServer(World(load_vehicle("heli"), seed=1), 50.0, 0, speedup=0, duration_s=0.19,
                      serial=SerialPort(pty_link=link))
    srv.listen()
    assert os.path.islink(link)
    ep, stepped = srv.vehicles[0], []
    real_step = ep.step
    ep.step = lambda msg: (stepped.append((ep.next_t_us, msg.time_usec)), real_step(msg))
    result = {}
    t = threading.Thread(target=lambda: result.setdefault("rc", (srv.accept(), srv.run())[1]))
    t.start()
    fd = os.open(link, os.O_RDWR | os.O_NOCTTY)
    w, r = hil.FrameWriter(1, 1), hil.FrameReader()
    os.write(fd, w.message(m.MAVLink_heartbeat_message(2, 3, 0, 0, 0, 3)))
    seen = []
    while t.is_alive() or select.select([fd], [], [], 0)[0]:
        if not select.select([fd], [], [], 1.0)[0]:
            continue
        for mid, f in r.feed(os.read(fd, 65536)):
            if mid != hil.HIL_SENSOR_ID:
                continue
            seen.append(f.time_usec)
            if len(seen) == 1:
                continue  # "lost": the plant must send it again after its silence timeout
            u = np.zeros(4)
            if len(seen) == 3:  # a late duplicate of the previous step's answer comes first
                os.write(fd, w.actuators(ActuatorControls(f.time_usec - 20_000, u, True)))
            os.write(fd, w.actuators(ActuatorControls(f.time_usec, u, True)))
    t.join(10)
    os.close(fd)
    srv.close()
    assert result["rc"] == 0
    assert seen[:2] == [0, 0] and srv.vehicles[0].resends >= 1
    assert sorted(set(seen)) == [k * 20_000 for k in range(10)], str(seen)  # every step, none skipped
    assert stepped and all(t == answered for t, answered in stepped), stepped  # the stale one was ignored


def test_a_busy_simulator_port_is_named_in_the_error():
    from sitl.plant_server import VehicleEndpoint

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        ep = VehicleEndpoint(World(load_vehicle("heli"), seed=1), 50.0, port, "127.0.0.1", 1, 10.0)
        with pytest.raises(OSError, match=f"simulator port tcp:127.0.0.1:{port}: .*--instance"):
            ep.listen()
