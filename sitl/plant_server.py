"""The SITL plant process: a World behind the PX4 simulator TCP convention.

The plant is the TCP server on ``4560 + instance``. The autopilot connects
and sends a HEARTBEAT; from then on the plant sends, every step, a
HIL_SENSOR (whose ``time_usec`` is the simulation clock), a HIL_GPS when
one is due and a HIL_STATE_QUATERNION (truth) at ``truth_rate_hz``.

Lockstep (the default): after each HIL_SENSOR the plant waits for the
autopilot's HIL_ACTUATOR_CONTROLS before it advances, so a seed gives the
same flight at any speed. ``speedup`` paces simulation time to that many
times wall-clock time (the only wall clock in the simulation, and it only
ever sleeps: it never changes what is computed); 0 runs flat out.
"""

from __future__ import annotations

import math
import socket
import sys
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink import hil
from sitl.truth import TruthState
from sitl.world import World

SIM_PORT_BASE = 4560


class AutopilotGone(Exception):
    """The autopilot closed the simulator connection."""


def truth_to_msg(t: TruthState, home) -> mavlink2.MAVLink_hil_state_quaternion_message:
    from mavpilot.navigation.geodesy import ned_to_lla

    lat, lon, alt = ned_to_lla(t.pos_ned_m, home)
    q = [float(x) for x in t.quat_wxyz]
    w = t.rate_body_rad_s
    v = t.vel_ned_m_s
    a_mg = [int(round(x / 9.80665 * 1000.0)) for x in t.accel_body_m_s2]
    air_cm_s = int(round(t.airspeed_m_s * 100.0)) if math.isfinite(t.airspeed_m_s) else 0
    return mavlink2.MAVLink_hil_state_quaternion_message(
        int(t.timestamp_us), q, float(w[0]), float(w[1]), float(w[2]),
        int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0)),
        int(round(v[0] * 100)), int(round(v[1] * 100)), int(round(v[2] * 100)),
        air_cm_s, air_cm_s, *a_mg)


class PlantServer:
    """Serve one World to one autopilot over TCP. See the module docstring."""

    def __init__(self, world: World, sensor_rate_hz: float, port: int, host: str = "127.0.0.1",
                 speedup: float = 1.0, truth_rate_hz: float = 10.0, lockstep: bool = True,
                 duration_s: float = math.inf, log=sys.stderr) -> None:
        self.world = world
        self.dt_s = 1.0 / sensor_rate_hz
        self.dt_us = int(round(self.dt_s * 1e6))
        self.truth_every = max(1, int(round(sensor_rate_hz / truth_rate_hz)))
        self.host, self.port = host, port
        self.speedup = speedup
        self.lockstep = lockstep
        self.duration_s = duration_s
        self.log = log
        self._mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=51)  # 51: MAV_COMP_ID_SIM? (any non-autopilot id)
        self._parser = mavlink2.MAVLink(None)
        self._sock: socket.socket | None = None
        self._listener: socket.socket | None = None
        self._n_act = len(world.vehicle.section("actuators", "names"))
        self.steps = 0
        self._idle = [0.0] * self._n_act

    def listen(self) -> None:
        ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        ls.bind((self.host, self.port))
        ls.listen(1)
        self._listener = ls
        print(f"plant: {self.world.vehicle.name} simulator listening on tcp:{self.host}:{self.port}",
              file=self.log, flush=True)

    def accept(self) -> None:
        sock, peer = self._listener.accept()
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = sock
        print(f"plant: autopilot connected from {peer[0]}:{peer[1]}", file=self.log, flush=True)
        # PX4 convention: the autopilot speaks first (a HEARTBEAT).
        self._wait_for(lambda m: m.get_type() == "HEARTBEAT")

    def _recv(self) -> list:
        data = self._sock.recv(65536)
        if not data:
            raise AutopilotGone("autopilot closed the simulator connection")
        return self._parser.parse_buffer(data) or []

    def _wait_for(self, pred):
        while True:
            for m in self._recv():
                if pred(m):
                    return m

    def _send(self, msg) -> None:
        self._sock.sendall(msg.pack(self._mav))

    def run(self) -> int:
        """Step until ``duration_s`` of simulation time (forever by default)."""
        world = self.world
        controls = None
        wall0 = time.monotonic()
        k = 0
        while k * self.dt_s < self.duration_s:
            t_us = k * self.dt_us
            imu, gps = world.sample_sensors(t_us)
            out = [hil.sensor_to_msg(imu)]
            if gps is not None:
                out.append(hil.gps_to_msg(gps))
            if k % self.truth_every == 0:
                out.append(truth_to_msg(world.truth, world.home))
            self._sock.sendall(b"".join(m.pack(self._mav) for m in out))
            if self.lockstep:
                msg = self._wait_for(lambda m: m.get_type() == "HIL_ACTUATOR_CONTROLS")
                controls = hil.msg_to_actuators(msg, self._n_act)
            else:
                controls = self._latest_controls(controls)
            if controls is not None:
                world.step(controls.controls, controls.armed, self.dt_s)
            else:  # free-running and nothing heard yet: servos at trim, disarmed
                world.step(self._idle, False, self.dt_s)
            k += 1
            self.steps = k
            if self.speedup > 0:
                ahead_s = k * self.dt_s / self.speedup - (time.monotonic() - wall0)
                if ahead_s > 0:
                    time.sleep(ahead_s)
        return 0

    def _latest_controls(self, previous):
        self._sock.setblocking(False)
        latest = previous
        try:
            for m in self._recv():
                if m.get_type() == "HIL_ACTUATOR_CONTROLS":
                    latest = hil.msg_to_actuators(m, self._n_act)
        except BlockingIOError:
            pass
        finally:
            self._sock.setblocking(True)
        return latest

    def close(self) -> None:
        for s in (self._sock, self._listener):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
