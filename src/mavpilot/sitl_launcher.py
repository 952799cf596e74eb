"""``mavpilot sitl``: start a plant process and an autopilot process, supervise both.

Ports follow what ArduPilot and PX4 SITL users expect, offset per instance:

- simulator link: TCP 4560 + instance (the plant is the server, PX4 style)
- MAVLink TCP server: 5760 + 10 * instance (ArduPilot style)
- UDP out to 127.0.0.1:14550 (every instance: one ground-station port
  carries every vehicle) and to 127.0.0.1:14540 + instance (PX4's API port,
  what MAVSDK's ``udpin://0.0.0.0:14540`` listens on)

Supervision is process management, not flight code, so it may use the wall
clock: it polls the children, and when either exits it stops the other and
reports why. Ctrl-C / SIGTERM stop both (by PID) and exit 0.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from threading import Thread

SIM_PORT_BASE = 4560
TCP_PORT_BASE = 5760
GCS_UDP_PORT = 14550
API_UDP_PORT_BASE = 14540


@dataclass
class InstancePorts:
    sim_port: int
    tcp_port: int
    outs: list[str]


def instance_ports(instance: int, extra_outs: list[str] | None = None, default_outs: bool = True) -> InstancePorts:
    outs = []
    if default_outs:
        outs += [f"udpout:127.0.0.1:{GCS_UDP_PORT}", f"udpout:127.0.0.1:{API_UDP_PORT_BASE + instance}"]
    outs += list(extra_outs or [])
    return InstancePorts(SIM_PORT_BASE + instance, TCP_PORT_BASE + 10 * instance, outs)


class _Child:
    """A supervised child process whose stderr is echoed and its tail kept."""

    def __init__(self, name: str, argv: list[str], echo: bool) -> None:
        self.name = name
        self.tail: deque[str] = deque(maxlen=20)
        self.proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True, bufsize=1, start_new_session=True)
        self._thread = Thread(target=self._pump, args=(echo,), daemon=True)
        self._thread.start()

    def _pump(self, echo: bool) -> None:
        for line in self.proc.stderr:
            self.tail.append(line.rstrip())
            if echo:
                print(f"[{self.name}] {line.rstrip()}", file=sys.stderr, flush=True)

    def stop(self, grace_s: float = 5.0) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                return
            try:
                self.proc.wait(grace_s)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._thread.join(timeout=1.0)


def plant_argv(args, instance: int, sim_port: int) -> list[str]:
    argv = [sys.executable, "-m", "sitl", "--vehicle", args.vehicle, "--port", str(sim_port),
            "--speedup", str(args.speedup), "--seed", str(args.seed + instance)]
    if args.home:
        argv += ["--home", args.home]
    for opt in ("wind", "gusts", "turbulence", "gps_outage", "start", "alt"):
        value = getattr(args, opt, None)
        if value is not None:
            argv += [f"--{opt.replace('_', '-')}", str(value)]
    if getattr(args, "no_noise", False):
        argv.append("--no-noise")
    return argv


def autopilot_argv(args, instance: int, ports: InstancePorts) -> list[str]:
    argv = [sys.executable, "-m", "mavpilot.cli", "autopilot", "--vehicle", args.vehicle,
            "--sim", f"tcp:127.0.0.1:{ports.sim_port}", "--sysid", str(args.sysid),
            "--out", f"tcpin:0.0.0.0:{ports.tcp_port}"]
    if args.law:
        argv += ["--law", args.law]
    if args.home:
        argv += ["--home", args.home]
    for out in ports.outs:
        argv += ["--out", out]
    for opt in ("params", "tlog_dir", "signing_key"):
        value = getattr(args, opt, None)
        if value:
            argv += [f"--{opt.replace('_', '-')}", str(value)]
    return argv


def main(args) -> int:
    ports = instance_ports(args.instance, args.out, default_outs=not args.no_default_outs)
    plant = _Child("plant", plant_argv(args, args.instance, ports.sim_port), echo=args.verbose)
    time.sleep(0.3)  # let the plant bind before the autopilot connects (it retries anyway)
    ap = _Child("autopilot", autopilot_argv(args, args.instance, ports), echo=args.verbose)
    children = [plant, ap]
    print(f"mavpilot sitl: {args.vehicle} instance {args.instance} (sysid {args.sysid}), "
          f"speedup {args.speedup:g}, seed {args.seed}", flush=True)
    print(f"  plant pid {plant.proc.pid}, autopilot pid {ap.proc.pid}", flush=True)
    print(f"  ground stations: udp 127.0.0.1:{GCS_UDP_PORT} (QGroundControl, MAVProxy "
          f"--master=udpin:0.0.0.0:{GCS_UDP_PORT}), udp 127.0.0.1:{API_UDP_PORT_BASE + args.instance} "
          f"(MAVSDK udpin://0.0.0.0:{API_UDP_PORT_BASE + args.instance}), "
          f"tcp 127.0.0.1:{ports.tcp_port}", flush=True)
    stopping = {"signal": None}

    def _on_signal(signum, _frame):
        stopping["signal"] = signum

    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    code = 0
    try:
        while stopping["signal"] is None:
            dead = [c for c in children if c.proc.poll() is not None]
            if dead:
                c = dead[0]
                rc = c.proc.returncode
                reason = next((line for line in reversed(c.tail) if line.strip()), "no output")
                print(f"mavpilot sitl: {c.name} exited with code {rc}: {reason}", file=sys.stderr, flush=True)
                code = rc if rc not in (0, None) else 1
                break
            time.sleep(0.1)
    finally:
        for c in reversed(children):
            c.stop()
    if stopping["signal"] is not None:
        print("mavpilot sitl: stopped", flush=True)
    return code


