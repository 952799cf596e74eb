"""``mavpilot sitl``: start a plant process and an autopilot process, supervise both.

With ``--count N`` or ``--team FILE`` it starts a team instead: ONE plant
process stepping every vehicle on one lockstep clock, and a few autopilot
host processes (about one per core, :mod:`mavpilot.autopilot_host`), each
running several complete autopilots. Member i is sysid i + 1 at instance
``--instance + i``, so each gets the per-instance ports below, and all of
them send to the one ground-station port 14550.

Ports follow what ArduPilot and PX4 SITL users expect, offset per instance:

- simulator link: TCP 4560 + instance (the plant is the server, PX4 style)
- MAVLink TCP server: 5760 + 10 * instance (ArduPilot style)
- UDP out to 127.0.0.1:14550 (every instance: one ground-station port
  carries every vehicle) and to 127.0.0.1:14540 + instance (PX4's API port,
  what MAVSDK's ``udpin://0.0.0.0:14540`` listens on)

Supervision is process management, not flight code, so it may use the wall
clock: it polls the children, and when either exits it stops the other and
reports why (the child that died first, with its last words; a
SIGKILLed child says nothing, so its signal is the reason) and exits with
that child's code, or 1 for a killed one. Ctrl-C / SIGTERM stop both (by
PID) and exit 0.

One vehicle's plant and autopilot each get a CPU of their own (``--cpu``,
by default the instance's pair counted down from the last allowed CPU) and poll the
simulator link a bounded number of times before a read blocks
(:mod:`mavpilot.mavlink.spin_wait`): in lockstep they hand every step back
and forth, and a blocking hand-over across CPUs costs a cross-CPU wake-up,
which on a virtual machine whose idle vCPUs halt costs more than the step's
own work (tools/bench_sitl.py prints both). Polling removes the wake-up and
lets the autopilot's post-answer work overlap the plant's step. On one CPU
both share it and block. A team is not pinned: its hosts run in parallel.
Several single-vehicle SITLs at once on fewer than two CPUs per vehicle
oversubscribe the machine with polling processes: there ``auto`` runs an
instance whose pair another running SITL has unpinned and blocking (it
looks for bound simulator ports), and ``--cpu none`` for every instance lets
the scheduler pair them up (two at once on a 2-CPU VM, each with a reading
ground station: ~79x each with ``none``, 88x + 35x with ``auto``, ~43x each
with both pinned to one pair).

``--sim-pty`` runs the simulator link over a pseudo-terminal pair at
921600 baud (the plant's ``--pty``, the autopilot's ``--sim serial:``),
the path a flight board's serial HIL link takes.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from threading import Thread

from mavpilot.cpu_placement import choose_placement, pin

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


EXIT_PEER_GONE = 3  # a child's exit code when the process on the other end of its link went away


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
        argv.append(f"--home={args.home}")  # one token: a southern latitude starts with "-"
    for opt in ("wind", "gusts", "turbulence", "gps_outage", "start", "alt", "battery_start"):
        value = getattr(args, opt, None)
        if value is not None:
            argv.append(f"--{opt.replace('_', '-')}={value}")
    for glitch in getattr(args, "gps_glitch", None) or []:
        argv.append(f"--gps-glitch={glitch}")
    if getattr(args, "no_noise", False):
        argv.append("--no-noise")
    return argv


def autopilot_argv(args, instance: int, ports: InstancePorts, sim: str | None = None) -> list[str]:
    argv = [sys.executable, "-m", "mavpilot.cli", "autopilot", "--vehicle", args.vehicle,
            "--sim", sim or f"tcp:127.0.0.1:{ports.sim_port}", "--sysid", str(args.sysid),
            "--out", f"tcpin:0.0.0.0:{ports.tcp_port}"]
    if args.law:
        argv += ["--law", args.law]
    if args.home:
        argv.append(f"--home={args.home}")
    for out in ports.outs:
        argv += ["--out", out]
    for opt in ("params", "tlog_dir", "signing_key", "flight_log"):
        value = getattr(args, opt, None)
        if value:
            argv.append(f"--{opt.replace('_', '-')}={value}")
    return argv


SIM_PTY_BAUD = 921600


def _main_single(args) -> int:
    ports = instance_ports(args.instance, args.out, default_outs=not args.no_default_outs)
    place = choose_placement(getattr(args, "cpu", "auto"), args.instance, sim_port_base=SIM_PORT_BASE)
    p_argv, sim, workdir = plant_argv(args, args.instance, ports.sim_port), None, None
    if getattr(args, "sim_pty", False):
        # The plant creates the pty and links its board end here; the autopilot opens it.
        workdir = Path(tempfile.mkdtemp(prefix="mavpilot_pty_"))
        link = workdir / "board"
        p_argv += ["--pty", str(link)]
        sim = f"serial:{link}:{SIM_PTY_BAUD}"
        place.spin_wait = 0  # a serial read waits in the driver
    spin = ["--spin-wait", str(place.spin_wait)] if place.spin_wait else []
    children: list[_Child] = []
    try:  # whatever stops start-up (Ctrl-C in it, an error) stops the children already started
        plant = _Child("plant", p_argv + spin, echo=args.verbose)
        children.append(plant)
        time.sleep(0.3)  # let the plant bind before the autopilot connects (it retries anyway)
        ap = _Child("autopilot", autopilot_argv(args, args.instance, ports, sim) + spin, echo=args.verbose)
        children.append(ap)
        place = pin(place, plant.proc.pid, ap.proc.pid)
        print(f"mavpilot sitl: {args.vehicle} instance {args.instance} (sysid {args.sysid}), "
              f"speedup {args.speedup:g}, seed {args.seed}", flush=True)
        print(f"  plant pid {plant.proc.pid}, autopilot pid {ap.proc.pid}{place.describe()}", flush=True)
        print(f"  ground stations: {', '.join(_where_to_connect(args, ports))}", flush=True)
        if sim:
            print(f"  simulator link: {sim} (pseudo-terminal)", flush=True)
        return supervise(children)
    finally:
        for c in children:
            c.stop()
        if workdir is not None:
            for f in workdir.iterdir():
                f.unlink()
            workdir.rmdir()


def _where_to_connect(args, ports: InstancePorts) -> list[str]:
    """The banner's ground-station addresses: the outs this instance sends to, and its TCP server."""
    api = API_UDP_PORT_BASE + args.instance
    named = {f"udpout:127.0.0.1:{GCS_UDP_PORT}": f"udp 127.0.0.1:{GCS_UDP_PORT} (QGroundControl, MAVProxy "
                                                 f"--master=udpin:0.0.0.0:{GCS_UDP_PORT})",
             f"udpout:127.0.0.1:{api}": f"udp 127.0.0.1:{api} (MAVSDK udpin://0.0.0.0:{api})"}
    return [named.get(o, o) for o in ports.outs] + [f"tcp 127.0.0.1:{ports.tcp_port}"]


def _describe_exit(rc: int) -> str:
    if rc < 0:
        try:
            return f"was killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"was killed by signal {-rc}"
    return f"exited with code {rc}"


def supervise(children: list[_Child], settle_s: float = 0.5) -> int:
    """Wait until a signal (-> 0) or a child's exit (-> non-zero), then stop every child by PID.

    When a child dies the others usually follow (their link closed, exit
    code 3); after ``settle_s`` every dead child is reported with the last
    line it printed, the root cause (not a "peer gone" exit) first.
    """
    stopping = {"signal": None}

    def _on_signal(signum, _frame):
        stopping["signal"] = signum

    previous = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    code = 0
    try:
        while stopping["signal"] is None:
            if any(c.proc.poll() is not None for c in children):
                time.sleep(settle_s)
                dead = [c for c in children if c.proc.poll() is not None]
                dead.sort(key=lambda c: c.proc.returncode == EXIT_PEER_GONE)
                for c in dead:
                    c._thread.join(timeout=1.0)  # the last lines it printed
                    reason = next((line for line in reversed(c.tail) if line.strip()), "no output")
                    print(f"mavpilot sitl: {c.name} (pid {c.proc.pid}) {_describe_exit(c.proc.returncode)}: "
                          f"{reason}", file=sys.stderr, flush=True)
                rc = dead[0].proc.returncode
                code = rc if rc and rc > 0 else 1
                break
            time.sleep(0.1)
    finally:
        for c in reversed(children):
            c.stop()
        for s, handler in previous.items():
            signal.signal(s, handler)
    if stopping["signal"] is not None:
        print("mavpilot sitl: stopped", flush=True)
    return code


def main(args) -> int:
    if getattr(args, "team", None) or getattr(args, "count", 1) != 1:
        return _main_team(args)
    return _main_single(args)


def _member_outs(args, instance: int) -> list[str]:
    ports = instance_ports(instance, args.out, default_outs=not args.no_default_outs)
    return [f"tcpin:0.0.0.0:{ports.tcp_port}"] + ports.outs


def _team(args):
    from mavpilot.cli import CliError
    from mavpilot.process import parse_home
    from mavpilot.sitl_team import TeamError, line_team, load_team

    home = parse_home(args.home)
    try:
        if args.team:
            return load_team(args.team, home)
        return line_team(args.count, args.vehicle, args.law, home, args.spacing)
    except TeamError as exc:
        raise CliError(str(exc)) from None


def _main_team(args) -> int:
    from mavpilot.cli import CliError
    from mavpilot.sitl_team import split_hosts

    if getattr(args, "sim_pty", False):
        raise CliError("--sim-pty runs one vehicle; a team's simulator links are TCP")
    members = _team(args)
    n = len(members)
    n_hosts = args.hosts if args.hosts else min(n, os.cpu_count() or 1)
    if n_hosts < 1:
        raise CliError(f"--hosts must be >= 1, got {n_hosts}")
    base = args.instance
    workdir = Path(tempfile.mkdtemp(prefix="mavpilot_team_"))
    plant_spec = workdir / "plant.json"
    plant_spec.write_text(json.dumps({"members": [m.to_dict() for m in members],
                                      "port_base": SIM_PORT_BASE + base}))
    argv = plant_argv(args, 0, SIM_PORT_BASE + base)
    argv = argv[:3] + ["--team", str(plant_spec)] + argv[3:]
    children: list[_Child] = []
    try:  # whatever stops start-up (Ctrl-C in it, an error) stops the children already started
        children.append(_Child("plant", argv, echo=args.verbose))
        time.sleep(0.3)
        for h, idx in enumerate(split_hosts(n, n_hosts)):
            spec = {"members": [dict(members[i].to_dict(), sim=f"tcp:127.0.0.1:{SIM_PORT_BASE + base + i}",
                                     outs=_member_outs(args, base + i)) for i in idx],
                    "params": args.params, "tlog_dir": args.tlog_dir, "signing_key": args.signing_key,
                    "flight_log_dir": getattr(args, "flight_log", None)}
            path = workdir / f"host{h + 1}.json"
            path.write_text(json.dumps(spec))
            ids = f"{idx[0] + 1}" if len(idx) == 1 else f"{idx[0] + 1}-{idx[-1] + 1}"
            children.append(_Child(f"autopilot host {h + 1} (sysids {ids})",
                                   [sys.executable, "-m", "mavpilot.autopilot_host", "--spec", str(path)],
                                   echo=args.verbose))
        kinds = ", ".join(f"{sum(m.vehicle == v for m in members)} {v}" for v in dict.fromkeys(m.vehicle for m in members))
        print(f"mavpilot sitl: team of {n} ({kinds}), sysids 1..{n}, instances {base}..{base + n - 1}, "
              f"speedup {args.speedup:g}, seed {args.seed} (+ index per vehicle)", flush=True)
        print(f"  plant pid {children[0].proc.pid}; autopilot hosts: "
              + ", ".join(f"{c.name} pid {c.proc.pid}" for c in children[1:]), flush=True)
        shared = ", ".join(list(args.out)
                           + ([f"udp 127.0.0.1:{GCS_UDP_PORT}"] if not args.no_default_outs else []))
        api = "" if args.no_default_outs else f", MAVSDK udp {API_UDP_PORT_BASE + base}+i"
        print(f"  ground stations: {shared or 'none'} carries every vehicle; per vehicle i (sysid i+1): "
              f"tcp 127.0.0.1:{TCP_PORT_BASE + 10 * base}+10i{api}, simulator tcp {SIM_PORT_BASE + base}+i", flush=True)
        for m in members[:10]:
            inst = base + m.index
            print(f"    sysid {m.sysid:3d} {m.vehicle:7s} tcp:{TCP_PORT_BASE + 10 * inst} "
                  f"home {m.home.lat_deg:.7f},{m.home.lon_deg:.7f}", flush=True)
        if n > 10:
            print(f"    ... and {n - 10} more", flush=True)
        return supervise(children)
    finally:
        for c in children:
            c.stop()
        for f in workdir.iterdir():
            f.unlink()
        workdir.rmdir()


