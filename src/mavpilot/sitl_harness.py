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

import os
import signal
import socket
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _tcp_port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_instance(start: int = 20, count: int = 1) -> int:
    """An instance number N whose simulator (4560+N+i) and TCP (5760+10(N+i)) ports are free, i < count."""
    for n in range(start + (os.getpid() % 7) * 5, start + 400):
        if all(_tcp_port_free(4560 + n + i) and _tcp_port_free(5760 + 10 * (n + i)) for i in range(count)):
            return n
    raise RuntimeError("no free SITL instance ports")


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


def start_sitl(vehicle: str, tmp_path: Path, *extra: str, speedup: float = 0.0,
               n_extra_outs: int = 0, seed: int = 1) -> Sitl:
    instance = free_instance()
    gcs_port = free_udp_port()
    extra_ports = [free_udp_port() for _ in range(n_extra_outs)]
    log_path = tmp_path / f"sitl_{vehicle}_{instance}.log"
    argv = [sys.executable, "-m", "mavpilot.cli", "sitl", "--vehicle", vehicle, "--instance", str(instance),
            "--speedup", str(speedup), "--seed", str(seed), "--no-default-outs", "-v",
            "--out", f"udpout:127.0.0.1:{gcs_port}"]
    for p in extra_ports:
        argv += ["--out", f"udpout:127.0.0.1:{p}"]
    argv += list(extra)
    log = open(log_path, "w")
    proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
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
    argv = [sys.executable, "-m", "mavpilot.cli", "sitl", "--vehicle", vehicle, "--instance", str(instance),
            "--speedup", str(speedup), "--seed", str(seed), "--no-default-outs", "-v",
            "--out", f"udpout:127.0.0.1:{gcs_port}"]
    argv += ["--team", str(team)] if team is not None else ["--count", str(count)]
    if hosts:
        argv += ["--hosts", str(hosts)]
    argv += list(extra)
    log = open(log_path, "w")
    proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    return Sitl(proc, vehicle, instance, gcs_port, [], log_path, count=n)
