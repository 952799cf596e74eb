"""Start and stop real ``mavpilot sitl`` processes: for tests, benchmarks and users' CI.

Each SITL gets its own instance number (so its simulator and TCP ports do
not collide with another run's) and sends its ground-station stream to a
free UDP port that the caller's client listens on. :meth:`Sitl.stop`
stops the launcher by PID (SIGTERM; it stops its children by PID too).

    from mavpilot.sitl_harness import start_sitl
    s = start_sitl("heli", log_dir)
    m = mavutil.mavlink_connection(s.url())
    ...
    s.stop()

    team = start_team(log_dir, count=3)      # sysids 1..3, all on team.url()
    m2 = mavutil.mavlink_connection(team.tcp_url(2))   # one vehicle's own port
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink import mavutil

from mavpilot.navigation.geodesy import GeoOrigin, lla_to_ned


_UDP_HANDED_OUT: set[int] = set()


def free_udp_port() -> int:
    """A loopback UDP port nobody has bound, never one this process handed out before.

    The kernel may give the same ephemeral port to the next ``bind(0)`` once
    it is released; a SITL's outs are bound by their listeners only later, so
    two calls must not return one port (both links would land on it).
    """
    for _ in range(100):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if port not in _UDP_HANDED_OUT:
            _UDP_HANDED_OUT.add(port)
            return port
    raise RuntimeError("no fresh loopback UDP port in 100 tries")


def _tcp_port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


_HANDED_OUT: set[int] = set()  # instances returned in this process: their ports may not be bound yet


def free_instance(start: int = 20, count: int = 1) -> int:
    """An instance number N whose simulator (4560+N+i) and TCP (5760+10(N+i)) ports are free, i < count.

    Never one this process handed out before: a SITL started a moment ago has
    not bound its ports yet, so they still look free.
    """
    for n in range(start + (os.getpid() % 7) * 5, start + 400):
        ids = range(n, n + count)
        if _HANDED_OUT.isdisjoint(ids) and all(
                _tcp_port_free(4560 + i) and _tcp_port_free(5760 + 10 * i) for i in ids):
            _HANDED_OUT.update(ids)
            return n
    raise RuntimeError("no free SITL instance ports")


def release_instance(n: int, count: int = 1) -> None:
    """Give back what :func:`free_instance` handed out (its SITL stopped)."""
    _HANDED_OUT.difference_update(range(n, n + count))


@dataclass
class Sitl:
    """A running ``mavpilot sitl`` and where to reach it."""

    proc: subprocess.Popen
    vehicle: str
    instance: int
    gcs_port: int  # the client listens here: udpin:127.0.0.1:gcs_port
    extra_ports: list[int] = field(default_factory=list)
    log_path: Path | None = None
    count: int = 1

    @property
    def tcp_port(self) -> int:
        return 5760 + 10 * self.instance

    def tcp_url(self, sysid: int = 1) -> str:
        """The MAVLink TCP server of team member ``sysid`` (instance + sysid - 1)."""
        return f"tcp:127.0.0.1:{5760 + 10 * (self.instance + sysid - 1)}"

    def url(self, port: int | None = None) -> str:
        return f"udpin:127.0.0.1:{port or self.gcs_port}"

    def log(self) -> str:
        return self.log_path.read_text() if self.log_path and self.log_path.exists() else ""

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        release_instance(self.instance, self.count)
        return self.proc.returncode

    def child_pids(self) -> list[int]:
        out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(self.proc.pid)],
                             capture_output=True, text=True).stdout
        return [int(p) for p in out.split()]

    def child_commands(self) -> dict[int, str]:
        """PID -> command line of each child (to pick, e.g., an autopilot host)."""
        out = subprocess.run(["ps", "-o", "pid=,args=", "--ppid", str(self.proc.pid)],
                             capture_output=True, text=True).stdout
        rows = (line.strip().split(None, 1) for line in out.splitlines() if line.strip())
        return {int(r[0]): (r[1] if len(r) > 1 else "") for r in rows}


def _launch(vehicle: str, instance: int, gcs_port: int, speedup: float, seed: int, args: list[str],
            log_path: Path) -> subprocess.Popen:
    """``mavpilot sitl`` for a test: no default outs, verbose, its output in ``log_path``."""
    argv = [sys.executable, "-m", "mavpilot.cli", "sitl", "--vehicle", vehicle, "--instance", str(instance),
            "--speedup", str(speedup), "--seed", str(seed), "--no-default-outs", "-v",
            "--out", f"udpout:127.0.0.1:{gcs_port}", *args]
    with open(log_path, "w") as log:  # the child keeps its own descriptor
        return subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def start_sitl(vehicle: str, tmp_path: Path, *extra: str, speedup: float = 0.0,
               n_extra_outs: int = 0, seed: int = 1) -> Sitl:
    instance = free_instance()
    gcs_port = free_udp_port()
    extra_ports = [free_udp_port() for _ in range(n_extra_outs)]
    log_path = tmp_path / f"sitl_{vehicle}_{instance}.log"
    args = [a for p in extra_ports for a in ("--out", f"udpout:127.0.0.1:{p}")] + list(extra)
    proc = _launch(vehicle, instance, gcs_port, speedup, seed, args, log_path)
    return Sitl(proc, vehicle, instance, gcs_port, extra_ports, log_path)


def start_team(tmp_path: Path, *extra: str, count: int | None = None, team: str | Path | None = None,
               vehicle: str = "heli", speedup: float = 0.0, seed: int = 1, hosts: int | None = None) -> Sitl:
    """Start ``mavpilot sitl --count N`` (or ``--team FILE``); every vehicle sends to one UDP port."""
    if (count is None) == (team is None):
        raise ValueError("give count or team")
    n = count
    if team is not None:
        from mavpilot.sitl_team import load_team

        n = len(load_team(team))
    instance = free_instance(count=n)
    gcs_port = free_udp_port()
    log_path = tmp_path / f"sitl_team_{instance}.log"
    args = ["--team", str(team)] if team is not None else ["--count", str(count)]
    if hosts:
        args += ["--hosts", str(hosts)]
    proc = _launch(vehicle, instance, gcs_port, speedup, seed, args + list(extra), log_path)
    return Sitl(proc, vehicle, instance, gcs_port, [], log_path, count=n)


def sim_state_ned(msg, home) -> np.ndarray:
    """A SIM_STATE's truth as NED metres from ``home`` (a GeoOrigin or (lat, lon, alt))."""
    origin = home if isinstance(home, GeoOrigin) else GeoOrigin(*home)
    return lla_to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7, msg.alt, origin)


class TruthListener:
    """Plant truth and autopilot events from a pymavlink listener on one of a SITL's out ports.

    Keeps the latest SIM_STATE as ``pos_ned`` (m from the autopilot's HOME_POSITION) and the
    truth ``track``, the simulation time ``sim_s`` (from ATTITUDE), the last HEARTBEAT, the
    MISSION_ITEM_REACHED seqs, STATUSTEXTs and PARAM_VALUEs, so a test scores flown truth.
    """

    def __init__(self, port: int, source_system: int = 202, wall_guard_s: float = 60.0) -> None:
        self.wall_guard_s = wall_guard_s
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=source_system)
        self.home: GeoOrigin | None = None
        self.sim_s = 0.0
        self.pos_ned = None
        self.vel_ned_m_s = (math.nan, math.nan, math.nan)  # the plant's truth (SIM_STATE vn, ve, vd)
        self.track: list[np.ndarray] = []
        self.heartbeat = None
        self.reached: list[int] = []
        self.params: dict[str, float] = {}
        self.texts: list[tuple[float, str]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "ATTITUDE":
                self.sim_s = msg.time_boot_ms * 1e-3
            elif kind == "HOME_POSITION":
                self.home = GeoOrigin(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
            elif kind == "SIM_STATE" and self.home is not None:
                self.pos_ned = sim_state_ned(msg, self.home)
                self.vel_ned_m_s = (float(msg.vn), float(msg.ve), float(msg.vd))
                self.track.append(self.pos_ned)
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.heartbeat = msg
            elif kind == "MISSION_ITEM_REACHED":
                self.reached.append(int(msg.seq))
            elif kind == "PARAM_VALUE":
                self.params[msg.param_id] = float(msg.param_value)
            elif kind == "STATUSTEXT":
                self.texts.append((round(self.sim_s, 1), msg.text))

    @property
    def height_m(self) -> float:
        return -float(self.pos_ned[2])

    @property
    def armed(self) -> bool:
        hb = self.heartbeat
        return hb is not None and bool(hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def custom_mode(self) -> int | None:
        return None if self.heartbeat is None else int(self.heartbeat.custom_mode)

    def read_param(self, name: str) -> float:
        """PARAM_REQUEST_READ by name from this listener (not through MAVProxy)."""
        self.params.pop(name, None)
        self.conn.mav.param_request_read_send(self.heartbeat.get_srcSystem(), 1, name.encode(), -1)
        self.wait(lambda: name in self.params, 10.0, f"PARAM_VALUE {name}")
        return self.params[name]

    def wait(self, pred, sim_s: float, what: str) -> None:
        """Until ``pred()`` holds, for at most ``sim_s`` of simulation time.

        The wall-clock guard (``wall_guard_s`` plus ``sim_s``, i.e. the
        simulation may run as slow as real time) only stops a stalled
        simulation; the error says which limit ended the wait.
        """
        t0_sim = self.sim_s
        t_end_sim = t0_sim + sim_s
        wall0 = time.monotonic()
        t_end_wall = wall0 + self.wall_guard_s + sim_s
        while True:
            if self.pos_ned is not None and pred():
                return
            over_sim, over_wall = self.sim_s > t_end_sim, time.monotonic() > t_end_wall
            if over_sim or over_wall:
                limit = (f"not reached within {sim_s:g} s of sim time" if over_sim else
                         f"wall-clock guard: only {self.sim_s - t0_sim:.1f} of {sim_s:g} s of sim time "
                         f"in {time.monotonic() - wall0:.0f} s of wall time (simulation stalled or slow)")
                raise AssertionError(f"{what}: {limit} (sim t = {self.sim_s:.1f} s, truth {self.pos_ned}, "
                                     f"texts {self.texts[-8:]})")
            time.sleep(0.02)

    def min_dist_h(self, point_ne, since: int = 0) -> float:
        pts = np.array(self.track[since:])
        return float(np.min(np.hypot(pts[:, 0] - point_ne[0], pts[:, 1] - point_ne[1])))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.conn.close()
