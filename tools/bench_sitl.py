#!/usr/bin/env python3
"""Benchmark ``mavpilot sitl``: lockstep speed with a ground station, and command latency.

1. For each vehicle, start SITL flat out (``--speedup 0``, lockstep, the
   default ``--cpu auto`` placement) with a pymavlink ground station
   attached that reads every message, and measure simulated seconds per
   wall second from the vehicle's ``time_boot_ms`` over ``--seconds`` of
   wall time, flying: the helicopter hovering at 10 m in GUIDED after a
   take-off (every loop of the cascaded law running at its full 50 Hz),
   the wing in its hand-launched flight. Median of ``--runs`` runs; the
   target is 100x for the helicopter. Also prints each process's CPU time
   per control step (from /proc, over the same window; it includes the
   polling of ``--cpu auto``, so it is not the compute) and the ground
   station's own, which on a 2-CPU machine it takes from the autopilot's
   CPU; then the same with the ground station reading nothing, and (when
   the ``mavsdk`` package is installed, ``--no-mavsdk`` to skip) with
   MAVSDK, a compiled client, as the one reading.
2. Where a lockstep step goes: the same plant endpoint and hosted
   autopilot (with one ground-station link), flying as in 1, stepped in
   *one* process over a socketpair give the compute per step with no
   process switch; two
   processes bouncing a HIL-sized frame over loopback TCP give the cost of
   the two hand-overs a lockstep step needs: blocking across CPUs, blocking
   on one CPU, and polling across CPUs (what ``mavpilot sitl --cpu auto``
   does). On a virtual machine whose idle vCPUs halt, the blocking
   cross-CPU round trip costs more than a step's work.
3. At 1x, send ``--commands`` COMMAND_LONGs (REQUEST_MESSAGE for
   AUTOPILOT_VERSION, which every autopilot answers) and print the
   command-to-ACK latency percentiles in wall milliseconds.

    python tools/bench_sitl.py [--runs 3] [--seconds 10] [--commands 100]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from mavpilot.sitl_harness import start_sitl  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent / "examples"))
import pymavlink_flight  # noqa: E402  (the example's take-off: GUIDED, arm, NAV_TAKEOFF)

MAV = mavutil.mavlink
HOVER_ALT_M = 10.0
TARGET_X = 100.0  # the speed target: the helicopter at its full control rate, a ground station attached


def _connect(s, port: int | None = None):
    """A pymavlink link to SITL ``s`` (its GCS port, or ``port``), after the first heartbeat."""
    m = mavutil.mavlink_connection(s.url(port), source_system=246, source_component=190)
    if m.wait_heartbeat(timeout=60) is None:
        raise RuntimeError(f"no heartbeat from SITL:\n{s.log()}")
    return m


def _fly_to_measure(m, vehicle: str) -> None:
    """Put the vehicle in the flight the speed is measured in: the helicopter hovering at
    ``HOVER_ALT_M`` after the example's take-off; the wing is already flying."""
    if vehicle != "heli":
        return
    with contextlib.redirect_stdout(io.StringIO()):  # the example narrates its steps
        # A long window is several minutes of flight: keep hovering through the
        # low-battery warning instead of landing (which is cheaper to simulate).
        pymavlink_flight.tune(m, "FS_BATT_ACT", 0)
        pymavlink_flight.wait_prearm(m)
        pymavlink_flight.takeoff(m, HOVER_ALT_M)


STEP_S = {"heli": 1 / 50, "elevon": 1 / 30}


def _cpu_s(pids: list[int]) -> dict[int, float]:
    """User + system CPU seconds of each pid so far (Linux /proc)."""
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for pid in pids:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            out[pid] = (int(fields[11]) + int(fields[12])) / tick
        except (OSError, IndexError, ValueError):
            out[pid] = float("nan")
    return out


def _latest_boot_ms(m, live_s: float = 0.1) -> int | None:
    """The vehicle's clock now: the last time_boot_ms after draining what is queued and then
    reading live traffic for ``live_s`` of wall time.

    After a window of not reading, the socket buffer holds only the first few seconds
    of sim time after it filled (the kernel drops the rest): the drain can empty it
    before a new datagram arrives, so its last message alone would be seconds old.
    """
    boot = None
    deadline = time.monotonic() + 5.0
    live_until = None
    while time.monotonic() < deadline:
        msg = m.recv_match(blocking=False)
        if msg is None:
            if boot is not None and live_until is None:
                live_until = time.monotonic() + live_s  # drained: now read what arrives
            if live_until is not None and time.monotonic() >= live_until:
                return boot
            time.sleep(0.0005)
        elif hasattr(msg, "time_boot_ms"):
            boot = msg.time_boot_ms
    return boot


def speed_run(vehicle: str, seconds: float, log_dir: Path) -> tuple[float, dict[str, float], float]:
    """(simulated s per wall s, {process: CPU us per control step}, the speed with nobody
    reading): first ``seconds`` with a ground station reading everything and heartbeating,
    then ``seconds`` in which it reads nothing (the telemetry is still sent; the kernel
    drops what overflows), which is the speed without the client's share of the CPUs."""
    s = start_sitl(vehicle, log_dir, speedup=0)
    try:
        m = _connect(s)
        _fly_to_measure(m, vehicle)
        names = {pid: ("plant" if " sitl " in f" {cmd} " or "-m sitl" in cmd else "autopilot")
                 for pid, cmd in s.child_commands().items()}
        cpu0 = None
        own0 = 0.0
        t_first = None
        wall0 = time.monotonic()
        next_hb = wall0
        boot_ms = None
        n_msgs = 0
        while time.monotonic() - wall0 < seconds:
            if time.monotonic() >= next_hb:  # like a real GCS: 1 Hz wall-clock heartbeat
                m.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_hb += 1.0
            msg = m.recv_match(blocking=True, timeout=0.5)
            if msg is None:
                continue
            n_msgs += 1
            if hasattr(msg, "time_boot_ms"):
                boot_ms = msg.time_boot_ms
                if t_first is None:
                    t_first = (boot_ms, time.monotonic())
                    cpu0 = _cpu_s(list(names))
                    own0 = time.process_time()
        wall = time.monotonic() - t_first[1]
        cpu1 = _cpu_s(list(names))
        steps = max(1.0, (boot_ms - t_first[0]) / 1000.0 / STEP_S.get(vehicle, 1 / 50))
        per_step = {names[p]: (cpu1[p] - cpu0[p]) / steps * 1e6 for p in names}
        per_step["this ground station"] = (time.process_time() - own0) / steps * 1e6
        b0, t0 = _latest_boot_ms(m), time.monotonic()
        time.sleep(seconds)
        b1 = _latest_boot_ms(m)
        unread = (b1 - b0) / 1000.0 / (time.monotonic() - t0) if b0 is not None and b1 is not None else math.nan
        return (boot_ms - t_first[0]) / 1000.0 / wall, per_step, unread
    finally:
        s.stop()


def mavsdk_speed_run(vehicle: str, seconds: float, log_dir: Path) -> tuple[float, float]:
    """(simulated s per wall s, the client's CPU us per control step) with MAVSDK, a compiled
    (C++) ground-station library, as the only client reading the telemetry: the helicopter
    takes off through a pymavlink link on a second port that is then closed, and the
    simulation clock is MAVSDK's attitude ``timestamp_us`` (the vehicle's time_boot)."""
    from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
    from mavsdk.plugins.telemetry import Telemetry

    s = start_sitl(vehicle, log_dir, speedup=0, n_extra_outs=1)
    sdk = None
    try:
        m = _connect(s, s.extra_ports[0])
        _fly_to_measure(m, vehicle)
        m.close()
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        if sdk.add_any_connection(f"udpin://127.0.0.1:{s.gcs_port}") != ConnectionResult.SUCCESS:
            raise RuntimeError("MAVSDK could not open its UDP port")
        system = sdk.first_autopilot(20.0)
        if system is None:
            raise RuntimeError(f"MAVSDK found no autopilot:\n{s.log()}")
        tel = Telemetry(system)
        time.sleep(1.0)  # let its plugins subscribe and its rates settle
        us0, t0, c0 = tel.attitude_euler().timestamp_us, time.monotonic(), time.process_time()
        time.sleep(seconds)
        us1, t1, c1 = tel.attitude_euler().timestamp_us, time.monotonic(), time.process_time()
        sim_s = (us1 - us0) * 1e-6
        return sim_s / (t1 - t0), (c1 - c0) / max(1.0, sim_s / STEP_S.get(vehicle, 1 / 50)) * 1e6
    finally:
        if sdk is not None:
            sdk.destroy()
        s.stop()


def compute_per_step(vehicle: str, steps: int = 3000) -> float:
    """CPU us per control step of plant + autopilot + its GCS tick in one process (no switches),
    in the flight the speed runs measure: the helicopter armed in GUIDED and hovering at
    ``HOVER_ALT_M`` after its take-off (on the ground, disarmed, the law does almost nothing),
    the wing in its hand-launched flight."""
    import socket

    from mavpilot.autopilot import Autopilot
    from mavpilot.autopilot_host import HostedVehicle, SocketIO
    from mavpilot.commander.modes import ModeTable
    from mavpilot.models import load_vehicle
    from mavpilot.params import ParamStore
    from sitl.plant_server import VehicleEndpoint
    from sitl.world import World

    v = load_vehicle(vehicle)
    world = World(v, start={"airborne": v.kind == "fixed_wing"}, seed=1)
    plant_sock, ap_sock = socket.socketpair()
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.setblocking(False)
    ep = VehicleEndpoint(world, 1.0 / STEP_S[vehicle], 0, "127.0.0.1", 1, 10.0)
    ep.sock = plant_sock

    class _Sim(SocketIO):
        sock, address = ap_sock, "socketpair"

    ap = Autopilot(v, None, ParamStore(), world.home)
    hv = HostedVehicle(ap, _Sim(), [f"udpout:127.0.0.1:{gcs.getsockname()[1]}"], 1)
    rate_hz = round(1.0 / STEP_S[vehicle])

    def step() -> None:
        ep.send()
        hv.serve()
        hv.gcs.tick(hv.t_us)
        ep.step(ep.actuators()[-1])
        try:
            while True:
                gcs.recv(65536)
        except BlockingIOError:
            pass

    try:
        hv.hello()
        ep._wait_heartbeat()
        ep.pack()
        warm = 200
        if vehicle == "heli":  # GUIDED, arm once the pre-arm checks pass, take off, settle
            guided = ModeTable(ap.kind).number("GUIDED")
            k = 0
            while not (ap.status is not None and ap.status.armed):
                step()
                k += 1
                if k % rate_hz == 0 and ap.set_mode(guided)[0] == 0 and ap.arm(True)[0] == 0:
                    ap.takeoff(HOVER_ALT_M)
                if k > 120 * rate_hz:
                    raise RuntimeError("compute_per_step: the helicopter never armed")
            warm = 30 * rate_hz
        for _ in range(warm):
            step()
        t0 = time.thread_time()
        for _ in range(steps):
            step()
        return (time.thread_time() - t0) / steps * 1e6
    finally:
        hv.close()
        plant_sock.close()
        gcs.close()


def switch_round_trip_us(n: int = 5000, mode: str = "block") -> float:
    """Median wall us of a 120-byte / 60-byte exchange between two processes over loopback TCP.

    ``mode``: "block" (each on its own CPU, blocking reads), "one-cpu" (both on one
    CPU, blocking) or "poll" (each on its own CPU, SpinWait reads: ``--cpu auto``).
    """
    import socket

    from mavpilot.mavlink.spin_wait import SpinWait
    from mavpilot.cpu_placement import SPIN_WAIT_TRIES

    ls = socket.socket()
    ls.bind(("127.0.0.1", 0))
    ls.listen(1)
    allowed = sorted(os.sched_getaffinity(0))
    old = os.sched_getaffinity(0)
    cpus = (allowed[-1], allowed[-1]) if mode == "one-cpu" else (allowed[-1], allowed[0])
    spins = SPIN_WAIT_TRIES if mode == "poll" else 0
    os.sched_setaffinity(0, {cpus[0]})
    pid = os.fork()
    if pid == 0:  # the echoing peer: no work, just the exchange
        try:
            os.sched_setaffinity(0, {cpus[1]})
            c = socket.create_connection(ls.getsockname())
            c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            w = SpinWait(spins)
            for _ in range(n):
                w.recv(c, 256)
                c.sendall(b"a" * 60)
        finally:
            os._exit(0)
    s, _ = ls.accept()
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    w = SpinWait(spins)
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        s.sendall(b"s" * 120)
        w.recv(s, 256)
        times.append(time.perf_counter() - t0)
    os.waitpid(pid, 0)
    s.close()
    ls.close()
    os.sched_setaffinity(0, old)
    return statistics.median(times) * 1e6


def latency_run(vehicle: str, n: int, log_dir: Path) -> list[float]:
    s = start_sitl(vehicle, log_dir, speedup=1)
    lat_ms = []
    try:
        m = _connect(s)
        for _ in range(n):
            t0 = time.perf_counter()
            m.mav.command_long_send(m.target_system, 1, MAV.MAV_CMD_REQUEST_MESSAGE, 0,
                                    MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
            while True:
                ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
                if ack is None or ack.command == MAV.MAV_CMD_REQUEST_MESSAGE:
                    break
            if ack is not None:
                lat_ms.append((time.perf_counter() - t0) * 1000.0)
            time.sleep(0.05)  # distinct commands, not a burst of duplicates
    finally:
        s.stop()
    return lat_ms


def pct(values: list[float], q: float) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, int(round(q / 100.0 * (len(v) - 1))))]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--commands", type=int, default=100)
    p.add_argument("--vehicles", default="heli,elevon")
    p.add_argument("--mavsdk", action=argparse.BooleanOptionalAction, default=None,
                   help="also measure with MAVSDK as the ground station (default: when installed)")
    args = p.parse_args(argv)
    if args.mavsdk is None:
        import importlib.util

        args.mavsdk = importlib.util.find_spec("mavsdk") is not None
    log_dir = Path(tempfile.mkdtemp(prefix="bench_sitl_"))
    print("lockstep speed with a ground station attached (simulated s per wall s)")
    print(f"  ({os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} before the runs)")
    reading: dict[str, float] = {}  # helicopter: client -> median speed while it reads everything
    for vehicle in args.vehicles.split(","):
        results = [speed_run(vehicle, args.seconds, log_dir) for _ in range(args.runs)]
        ratios = [r for r, _, _ in results]
        if vehicle == "heli":
            reading["pymavlink"] = statistics.median(ratios)
        runs = ", ".join(f"{r:.1f}" for r in ratios)
        cpu = {k: statistics.median(c[k] for _, c, _ in results if k in c)
               for k in ("plant", "autopilot", "this ground station") if any(k in c for _, c, _ in results)}
        cpu_txt = ", ".join(f"{k} {v:.0f}" for k, v in cpu.items())
        state = f"hovering at {HOVER_ALT_M:g} m" if vehicle == "heli" else "flying"
        print(f"  {vehicle:7s} median {statistics.median(ratios):6.1f}x   runs: {runs}   ({state}; a pymavlink "
              f"GCS reading everything; CPU us/step, median, incl. polling: {cpu_txt})")
        print(f"  {'':7s} with the GCS reading nothing: median {statistics.median(u for _, _, u in results):6.1f}x")
        if args.mavsdk:
            sdk = [mavsdk_speed_run(vehicle, args.seconds, log_dir) for _ in range(args.runs)]
            if vehicle == "heli":
                reading["MAVSDK"] = statistics.median(r for r, _ in sdk)
            print(f"  {'':7s} with MAVSDK (C++) reading: median {statistics.median(r for r, _ in sdk):6.1f}x   "
                  f"runs: {', '.join(f'{r:.1f}' for r, _ in sdk)}   (its CPU "
                  f"{statistics.median(c for _, c in sdk):.0f} us/step)")
    if reading:
        worst = min(reading.values())
        print(f"  target: the helicopter at >= {TARGET_X:g}x with a ground station reading: "
              f"{'met' if worst >= TARGET_X else 'NOT met'} ("
              + ", ".join(f"{k} {v:.1f}x" for k, v in reading.items()) + ")")
    print("\nwhere a lockstep step goes (CPU us per step; median of --runs)")
    rt = {mode: statistics.median(switch_round_trip_us(mode=mode) for _ in range(args.runs))
          for mode in ("block", "one-cpu", "poll")}
    print(f"  two-process round trip with no work: {rt['block']:.0f} us blocking across CPUs, "
          f"{rt['one-cpu']:.0f} us blocking on one CPU, {rt['poll']:.0f} us polling across CPUs "
          f"(mavpilot sitl --cpu auto)")
    for vehicle in args.vehicles.split(","):
        c = statistics.median(compute_per_step(vehicle) for _ in range(args.runs))
        print(f"  {vehicle:7s} compute in one process {c:6.0f} us (= {STEP_S[vehicle] * 1e6 / c:5.1f}x run serially "
              f"with free switches; two processes overlap part of it)")
    if args.commands <= 0:
        return 0
    print("\ncommand-to-ACK latency at 1x (wall ms)")
    for vehicle in args.vehicles.split(","):
        lat = latency_run(vehicle, args.commands, log_dir)
        print(f"  {vehicle:7s} n={len(lat):3d}  p50 {pct(lat, 50):6.2f}  p90 {pct(lat, 90):6.2f}  "
              f"p99 {pct(lat, 99):6.2f}  max {max(lat):6.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
