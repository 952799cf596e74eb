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


def free_instance(start: int = 20) -> int:
    """An instance number whose simulator (4560+N) and TCP (5760+10N) ports are free."""
    for n in range(start + (os.getpid() % 7) * 5, start + 200):
        if _tcp_port_free(4560 + n) and _tcp_port_free(5760 + 10 * n):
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

    @property
    def tcp_port(self) -> int:
        return 5760 + 10 * self.instance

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
