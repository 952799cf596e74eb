"""The SITL plant process: Worlds behind the PX4 simulator TCP convention.

Each vehicle's World is served on its own TCP port (``4560 + instance``);
its autopilot connects and sends a HEARTBEAT; from then on the plant sends,
every control step, in one write: a HIL_GPS when one is due, BATTERY_STATUS
at ``battery_rate_hz``, the HIL_SENSOR (whose ``time_usec`` is the simulation
clock), so an autopilot that acts on HIL_SENSOR has already read everything
its tick uses, and last the HIL_STATE_QUATERNION (truth) of the step
before at ``truth_rate_hz``: truth is only relayed to ground stations, so
the autopilot answers the sensor sample before it decodes the truth, and
the plant packs it after sending, while the autopilot computes.

One process can serve a whole team on one clock: at each tick every vehicle
whose step is due (helicopters at 50 Hz, wings at 30 Hz, on one integer
microsecond clock) gets its sensor sample; the tick ends when each of them
answered. Lockstep (the default): a vehicle's world advances only on its
own HIL_ACTUATOR_CONTROLS, so a seed gives the same flight at any speed and
in any order of arrival (worlds share nothing). Each world is stepped as
soon as its answer arrives and its next sensor frame is packed at once, so
the plant's work overlaps the autopilots'. ``speedup`` paces simulation
time to that many times wall-clock time (the only wall clock here, and it
only ever sleeps: it never changes what is computed); 0 runs flat out.
"""

from __future__ import annotations

import math
import select
import socket
import sys
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.mavlink import hil
from mavpilot.mavlink.spin_wait import SpinWait
from sitl.serial_port import SerialPort
from sitl.truth import TruthState
from sitl.world import World

SIM_PORT_BASE = 4560
BATTERY_RATE_HZ = 1.0  # BATTERY_STATUS on the simulator link, in simulation time
SERIAL_RESEND_S = 0.2  # wall seconds of silence on a serial link before the frame is re-sent
_SIM_COMPID = 51  # any non-autopilot component id: the plant is not the vehicle


class AutopilotGone(Exception):
    """An autopilot closed its simulator connection."""


def truth_to_msg(t: TruthState, home) -> mavlink2.MAVLink_hil_state_quaternion_message:
    from mavpilot.navigation.geodesy import ned_to_lla

    lat, lon, alt = ned_to_lla(t.pos_ned_m, home)
    q = [float(x) for x in t.quat_wxyz]
    w = t.rate_body_rad_s.tolist()
    v = t.vel_ned_m_s.tolist()
    a_mg = [int(round(x / 9.80665 * 1000.0)) for x in t.accel_body_m_s2.tolist()]
    air_cm_s = int(round(t.airspeed_m_s * 100.0)) if math.isfinite(t.airspeed_m_s) else 0
    return mavlink2.MAVLink_hil_state_quaternion_message(
        int(t.timestamp_us), q, w[0], w[1], w[2],
        int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0)),
        int(round(v[0] * 100)), int(round(v[1] * 100)), int(round(v[2] * 100)),
        air_cm_s, air_cm_s, *a_mg)


class VehicleEndpoint:
    """One World, its simulator port (TCP, or a :class:`SerialPort`), and its frame codec."""

    def __init__(self, world: World, sensor_rate_hz: float, port: int, host: str, sysid: int,
                 truth_rate_hz: float, serial: SerialPort | None = None,
                 battery_rate_hz: float = BATTERY_RATE_HZ, spin_wait: int = 0) -> None:
        if not (math.isfinite(sensor_rate_hz) and sensor_rate_hz > 0):
            raise ValueError(f"sensor_rate_hz must be > 0, got {sensor_rate_hz!r}")
        self.world, self.port, self.host, self.sysid = world, port, host, sysid
        self.dt_s = 1.0 / sensor_rate_hz
        self.dt_us = int(round(self.dt_s * 1e6))
        self.truth_every = max(1, int(round(sensor_rate_hz / truth_rate_hz)))
        self.battery_every = max(1, int(round(sensor_rate_hz / battery_rate_hz))) if battery_rate_hz > 0 else 0
        self.n_act = len(world.vehicle.section("actuators", "names"))
        self.idle = [0.0] * self.n_act
        self.writer = hil.FrameWriter(sysid, _SIM_COMPID)
        self.reader = hil.FrameReader()
        self.serial = serial
        self.sock = None  # a TCP socket, or the SerialPort
        self.spin = SpinWait(spin_wait)  # TCP: poll before blocking (0: block at once)
        self.listener: socket.socket | None = None
        self.k = 0  # steps done
        self.frame = b""  # the packed messages of step k, ready to send
        self._truth_msg = None  # HIL_STATE_QUATERNION of the last step sent, for the next frame
        self.controls = None  # latest actuator fields (free-run)
        self.unplug_requested = False  # set by the plant's SIGUSR1 (serial: simulated unplug)
        self.replug_requested = False  # SIGUSR2
        self.resends = 0

    @property
    def next_t_us(self) -> int:
        return self.k * self.dt_us

    def describe(self) -> str:
        return self.serial.describe() if self.serial else f"tcp:{self.host}:{self.port}"

    def listen(self) -> None:
        if self.serial is not None:
            self.serial.open()
            self.sock = self.serial
            return
        ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            ls.bind((self.host, self.port))
            ls.listen(1)
        except OSError as exc:
            ls.close()
            raise OSError(exc.errno, f"simulator port tcp:{self.host}:{self.port}: {exc.strerror}"
                                     " (another SITL instance? try --instance N)") from None
        self.listener = ls

    def accept(self) -> tuple:
        if self.serial is None:
            sock, peer = self.listener.accept()
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.sock = sock
        else:
            peer = (self.serial.describe(), 0)
        # PX4 convention: the autopilot speaks first (a HEARTBEAT).
        self._wait_heartbeat()
        self.pack()
        return peer

    def _wait_heartbeat(self) -> None:
        while not any(mid == hil.HEARTBEAT_ID for mid, _ in self._recv(resend=False)):
            pass

    def _recv(self, resend: bool = True) -> list:
        if self.serial is not None:
            return self._recv_serial(resend)
        try:
            data = self.spin.recv(self.sock)
        except ConnectionError:
            data = b""
        if not data:
            raise AutopilotGone(f"autopilot of sysid {self.sysid} ({self.describe()}) "
                                f"closed the simulator connection")
        return self.reader.feed(data)

    def _recv_serial(self, resend: bool) -> list:
        """Serial: a UART has no hang-up and can lose a frame, so while waiting the
        current frame is re-sent every :data:`SERIAL_RESEND_S` of silence and at
        once when the autopilot says HEARTBEAT again (it reconnected)."""
        port = self.serial
        if self.unplug_requested:
            self._unplug()
        if not port.readable(SERIAL_RESEND_S):
            if resend and self.frame:
                self.resends += 1
                port.sendall(self.frame)
            return []
        msgs = self.reader.feed(port.recv(65536))
        if resend and self.frame and any(mid == hil.HEARTBEAT_ID for mid, _ in msgs):
            port.sendall(self.frame)
        return msgs

    def _unplug(self) -> None:
        """Simulated USB unplug: close our side until SIGUSR2, then wait for the autopilot."""
        self.unplug_requested = self.replug_requested = False
        print(f"plant: sysid {self.sysid}: {self.serial.describe()} unplugged at t = {self.next_t_us * 1e-6:.2f} s",
              file=sys.stderr, flush=True)
        self.serial.unplug()
        while not self.replug_requested:
            time.sleep(0.02)  # process I/O, not the simulation: sim time stands still
        self.replug_requested = False
        self.serial.replug()
        self.reader = hil.FrameReader()
        print(f"plant: sysid {self.sysid}: {self.serial.describe()} plugged in again", file=sys.stderr, flush=True)

    def pack(self) -> None:
        """Sample the sensors at step ``k`` and pack its frames (in the module docstring's order)."""
        world, k, w = self.world, self.k, self.writer
        imu, gps = world.sample_sensors(k * self.dt_us)
        parts = []
        if gps is not None:
            parts.append(hil.gps_frame(w, gps))
        if self.battery_every and k % self.battery_every == 0:
            b = world.battery_reading()
            parts.append(w.message(hil.battery_to_msg(b.voltage_v, b.current_a, b.remaining_frac)))
        parts.append(w.sensor(imu))
        if self._truth_msg is not None:  # packed last, so the link's sequence numbers stay in order
            parts.append(w.message(self._truth_msg))
            self._truth_msg = None
        self.frame = b"".join(parts)

    def send(self) -> None:
        """Send step ``k``'s frame, then do what the next frame needs but this one did not.

        That work overlaps the autopilot's: the truth of step ``k`` (built
        now, it travels at the end of the next frame), the world's
        bookkeeping (:meth:`World.settle`) and the control-free part of the
        next step and sample (:meth:`World.prepare`).
        """
        self.sock.sendall(self.frame)
        world = self.world
        if self.k % self.truth_every == 0:
            self._truth_msg = truth_to_msg(world.truth, world.home)
        world.settle()
        world.prepare(self.dt_s, (self.k + 1) * self.dt_us)

    def actuators(self) -> list:
        """HIL_ACTUATOR_CONTROLS messages in what the socket has now (blocks until data arrives).

        On a serial link only answers to the current step count: a late answer
        to a re-sent frame must not be taken for the next step's.
        """
        acts = [m for mid, m in self._recv() if mid == hil.HIL_ACTUATOR_CONTROLS_ID]
        if self.serial is not None:
            acts = [m for m in acts if m.time_usec == self.next_t_us]
        return acts

    def step(self, msg) -> None:
        """Advance the world one step with ``msg`` (HIL_ACTUATOR_CONTROLS) or idle, then pack."""
        if msg is None:  # free-running and nothing heard yet: servos at trim, disarmed
            self.world.step(self.idle, False, self.dt_s)
        else:
            self.world.step(msg.controls[:self.n_act], bool(msg.mode & hil.ARMED_FLAG), self.dt_s)
        self.k += 1
        self.pack()

    def close(self) -> None:
        for s in (self.sock, self.listener):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass


class PlantServer:
    """Serve one World (or a team of Worlds) to autopilots over TCP. See the module docstring.

    Parameters
    ----------
    worlds : World or list of World
        One per vehicle; vehicle ``i`` has sysid ``sysids[i]`` (default ``i + 1``).
    sensor_rate_hz : float or list of float
        Control-step (= HIL_SENSOR) rate per vehicle.
    ports : int or list of int
        TCP port per vehicle.
    speedup : float
        Times real time; 0 = as fast as possible.
    lockstep : bool
        Wait for each step's actuator answer (default); False free-runs with
        the latest answer heard.
    duration_s : float
        Stop after this much simulation time.
    spin_wait : int
        One vehicle over TCP: poll its socket up to this many times before a
        read blocks (:mod:`mavpilot.mavlink.spin_wait`); 0 = block at once.
    """

    def __init__(self, worlds, sensor_rate_hz, ports, host: str = "127.0.0.1", speedup: float = 1.0,
                 truth_rate_hz: float = 10.0, lockstep: bool = True, duration_s: float = math.inf,
                 log=sys.stderr, sysids: list[int] | None = None, serial: SerialPort | None = None,
                 spin_wait: int = 0) -> None:
        worlds = [worlds] if isinstance(worlds, World) else list(worlds)
        n = len(worlds)
        rates = [sensor_rate_hz] * n if isinstance(sensor_rate_hz, (int, float)) else list(sensor_rate_hz)
        ports = [ports] if isinstance(ports, int) else list(ports)
        sysids = list(sysids) if sysids is not None else list(range(1, n + 1))
        if not (n and len(rates) == len(ports) == len(sysids) == n):
            raise ValueError(f"need one rate, port and sysid per world: {n} worlds, {len(rates)} rates, "
                             f"{len(ports)} ports, {len(sysids)} sysids")
        if not (math.isfinite(speedup) and speedup >= 0):
            raise ValueError(f"speedup must be >= 0 (0 = flat out), got {speedup!r}")
        if serial is not None and n != 1:
            raise ValueError(f"a serial plant link serves one vehicle, not {n}")
        if spin_wait < 0:
            raise ValueError(f"spin_wait must be >= 0, got {spin_wait!r}")
        spin = spin_wait if n == 1 and serial is None else 0  # a team waits in epoll, serial in the driver
        self.vehicles = [VehicleEndpoint(w, r, p, host, s, truth_rate_hz, serial=serial, spin_wait=spin)
                         for w, r, p, s in zip(worlds, rates, ports, sysids)]
        self.speedup, self.lockstep, self.duration_s, self.log = speedup, lockstep, duration_s, log
        self.t_us = 0

    def listen(self) -> None:
        for v in self.vehicles:
            v.listen()
            print(f"plant: {v.world.vehicle.name} (sysid {v.sysid}) simulator listening on "
                  f"{v.describe()}", file=self.log, flush=True)

    def accept(self) -> None:
        """Accept every vehicle's autopilot, in whatever order they connect."""
        for v in self.vehicles:
            if v.serial is not None:
                v.accept()
                print(f"plant: autopilot of sysid {v.sysid} spoke on {v.describe()}", file=self.log, flush=True)
        waiting = {v.listener.fileno(): v for v in self.vehicles if v.serial is None}
        while waiting:
            ready, _, _ = select.select(list(waiting), [], [])
            for fd in ready:
                v = waiting.pop(fd)
                peer = v.accept()
                print(f"plant: autopilot of sysid {v.sysid} connected from {peer[0]}:{peer[1]}",
                      file=self.log, flush=True)

    def run(self) -> int:
        """Step until ``duration_s`` of simulation time (forever by default)."""
        vehicles = self.vehicles
        by_fd = {v.sock.fileno(): v for v in vehicles}
        poller = select.epoll() if hasattr(select, "epoll") else None
        if poller is not None:
            for fd in by_fd:
                poller.register(fd, select.EPOLLIN)
        wall0 = time.monotonic()
        try:
            while True:
                t_us = min(v.next_t_us for v in vehicles)
                if t_us * 1e-6 >= self.duration_s:
                    return 0
                self.t_us = t_us
                due = [v for v in vehicles if v.next_t_us == t_us]
                for v in due:
                    v.send()
                if self.lockstep:
                    self._await(due, by_fd, poller)
                else:
                    self._free_run(due, by_fd)
                if self.speedup > 0:
                    ahead_s = min(v.next_t_us for v in vehicles) * 1e-6 / self.speedup - (time.monotonic() - wall0)
                    if ahead_s > 0:
                        time.sleep(ahead_s)
        finally:
            if poller is not None:
                poller.close()

    def _await(self, due: list, by_fd: dict, poller) -> None:
        if len(due) == 1:  # one vehicle due: a plain blocking read is the cheapest wait
            v = due[0]
            while True:
                acts = v.actuators()
                if acts:
                    v.step(acts[-1])
                    return
        pending = {v.sock.fileno() for v in due}
        while pending:
            if poller is not None:
                ready = [fd for fd, _ in poller.poll()]
            else:
                ready, _, _ = select.select(list(pending), [], [])
            for fd in ready:
                v = by_fd[fd]
                acts = v.actuators()
                if acts and fd in pending:
                    pending.discard(fd)
                    v.step(acts[-1])

    def _free_run(self, due: list, by_fd: dict) -> None:
        ready, _, _ = select.select(list(by_fd), [], [], 0)
        for fd in ready:
            acts = by_fd[fd].actuators()
            if acts:
                by_fd[fd].controls = acts[-1]
        for v in due:
            v.step(v.controls)

    def request_unplug(self) -> None:
        """Simulate unplugging every serial link (signal-safe: sets a flag the wait loop reads)."""
        for v in self.vehicles:
            if v.serial is not None:
                v.unplug_requested = True

    def request_replug(self) -> None:
        for v in self.vehicles:
            v.replug_requested = True

    def close(self) -> None:
        for v in self.vehicles:
            v.close()
