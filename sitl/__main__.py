"""The SITL plant process: ``python -m sitl --vehicle heli --port 4560``.

Started by ``mavpilot sitl``; runnable alone for a PX4-style simulator
link (see :mod:`sitl.plant_server`). ``--team FILE.json`` (written by
``mavpilot sitl --count/--team``) serves a whole team from one process on
one clock: a JSON list of members (``index``, ``vehicle``, ``home``) plus
``port_base``; member i is sysid i + 1 on port ``port_base + i`` with seed
``--seed + i``. ``--serial DEVICE:BAUD`` / ``--pty LINK`` serve one
vehicle's simulator link on a serial device instead (see
:class:`sitl.serial_port.SerialPort`; SIGUSR1/SIGUSR2 simulate a USB
unplug/replug). The battery state goes to the autopilot as BATTERY_STATUS
at 1 Hz of simulation time. Exit codes: 0 on SIGTERM/SIGINT or end of ``--duration``;
3 when an autopilot closes its link; 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys

from mavpilot.models import VehicleFileError, load_vehicle
from mavpilot.navigation.geodesy import GeoOrigin
from mavpilot.process import parse_home
from sitl.plant_server import SIM_PORT_BASE, AutopilotGone, PlantServer
from sitl.serial_port import SerialPort
from sitl.sensors import GpsGlitch, SensorConfig
from sitl.world import World

#: Sensor sample (= control tick) rate per vehicle kind: the laws' base rates.
SENSOR_RATE_HZ = {"helicopter": 50.0, "fixed_wing": 30.0}
DEFAULT_GLITCH_S = 30.0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sitl", description="mavpilot SITL plant process")
    p.add_argument("--vehicle", default="heli")
    p.add_argument("--port", type=int, default=SIM_PORT_BASE, help="TCP port to serve (4560 + instance)")
    p.add_argument("--speedup", type=float, default=1.0, help="times real time; 0 = as fast as possible")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--home", default=None, metavar="LAT,LON,ALT")
    p.add_argument("--wind", default=None, metavar="SPEED,DIR", help="steady wind m/s from DIR degrees")
    p.add_argument("--gusts", type=float, default=None, help="random gusts up to this speed (m/s)")
    p.add_argument("--turbulence", default=None, choices=["light", "moderate", "severe"])
    p.add_argument("--gps-outage", default=None, metavar="T0:T1", help="no GPS fix from T0 to T1 s")
    p.add_argument("--start", default=None, choices=["ground", "airborne"])
    p.add_argument("--alt", type=float, default=None, help="airborne start altitude (m)")
    p.add_argument("--no-noise", action="store_true")
    p.add_argument("--free-run", action="store_true", help="do not wait for actuators (no lockstep)")
    p.add_argument("--spin-wait", type=int, default=0, metavar="N",
                   help="one vehicle over TCP: poll the simulator link up to N times (~1 us each) before a read "
                        "blocks; for flat-out lockstep with the autopilot on another CPU (mavpilot sitl sets it)")
    p.add_argument("--duration", type=float, default=float("inf"), help="stop after this many sim seconds")
    p.add_argument("--team", default=None, metavar="FILE.json",
                   help="serve a team (members and port base, JSON) instead of --vehicle/--port")
    p.add_argument("--serial", default=None, metavar="DEVICE:BAUD",
                   help="serve the simulator link on this serial device instead of TCP (e.g. one end of a socat pair)")
    p.add_argument("--pty", default=None, metavar="LINK",
                   help="serve the simulator link on a new pseudo-terminal whose device is linked at LINK; "
                        "SIGUSR1 unplugs it, SIGUSR2 plugs it in again")
    p.add_argument("--battery-start", type=float, default=None, metavar="FRAC",
                   help="battery state of charge at start, 0..1 (default: the vehicle file's)")
    p.add_argument("--gps-glitch", action="append", default=[], metavar="T:N:E[:DUR]",
                   help="GPS position jumps N m north, E m east from T s for DUR s (default 30); repeatable")
    return p


def parse_glitches(specs: list[str]) -> tuple[GpsGlitch, ...]:
    """``T:N:E[:DUR]`` strings -> GpsGlitch (times in s of simulation time, offsets in m)."""
    out = []
    for text in specs:
        try:
            vals = [float(v) for v in text.split(":")]
        except ValueError:
            vals = []
        if len(vals) not in (3, 4) or not all(math.isfinite(v) for v in vals) or (len(vals) == 4 and vals[3] <= 0):
            raise SystemExit(f"sitl: --gps-glitch must be T:N:E[:DUR] (s, m, m, s > 0), got {text!r}")
        t, n, e = vals[:3]
        out.append(GpsGlitch(t, (n, e, 0.0), vals[3] if len(vals) == 4 else DEFAULT_GLITCH_S))
    return tuple(out)


def serial_port_from_args(args) -> SerialPort | None:
    if args.serial and args.pty:
        raise SystemExit("sitl: give --serial or --pty, not both")
    if args.pty:
        return SerialPort(pty_link=args.pty)
    if args.serial:
        device, _, baud = args.serial.rpartition(":")
        if not device or not baud.isdigit():
            raise SystemExit(f"sitl: --serial must be DEVICE:BAUD, got {args.serial!r}")
        return SerialPort(device=device, baud=int(baud))
    return None


def world_from_args(args, vehicle_name: str | None = None, home: GeoOrigin | None = None,
                    seed: int | None = None) -> World:
    """The World the options describe; a team member overrides vehicle, home and seed."""
    vehicle = load_vehicle(vehicle_name or args.vehicle)
    airborne = vehicle.kind == "fixed_wing" if args.start is None else args.start == "airborne"
    start = {"airborne": airborne}
    if args.alt is not None:
        start["alt_m"] = args.alt
    wind = {}
    if args.wind:
        try:
            speed, direction = (float(v) for v in args.wind.split(","))
        except ValueError:
            raise SystemExit(f"sitl: --wind must be SPEED,DIR, got {args.wind!r}")
        wind.update(speed_m_s=speed, direction_from_deg=direction)
    if args.gusts is not None:
        wind["gusts_max_m_s"] = args.gusts
    if args.turbulence:
        wind["turbulence"] = args.turbulence
    sensors = {}
    if args.gps_outage:
        try:
            t0, t1 = (float(v) for v in args.gps_outage.split(":"))
        except ValueError:
            raise SystemExit(f"sitl: --gps-outage must be T0:T1, got {args.gps_outage!r}")
        sensors["gps_outages_s"] = ((t0, t1),)
    if args.gps_glitch:
        sensors["gps_glitches"] = parse_glitches(args.gps_glitch)
    cfg = SensorConfig.noise_free(**sensors) if args.no_noise else SensorConfig.from_dict(sensors)
    battery = {"start_frac": args.battery_start} if args.battery_start is not None else None
    if battery and not 0.0 <= args.battery_start <= 1.0:
        raise SystemExit(f"sitl: --battery-start must be in 0..1, got {args.battery_start}")
    return World(vehicle, start=start, sensors=cfg, wind=wind, seed=args.seed if seed is None else seed,
                 home=home or parse_home(args.home), battery=battery)


def server_from_args(args) -> PlantServer:
    if args.team:
        with open(args.team) as f:
            spec = json.load(f)
        from mavpilot.sitl_team import TeamMember

        members, port_base = [TeamMember.from_dict(m) for m in spec["members"]], int(spec["port_base"])
        worlds = [world_from_args(args, m.vehicle, m.home, args.seed + m.index) for m in members]
        ports = [port_base + m.index for m in members]
        sysids = [m.sysid for m in members]
    else:
        worlds, ports, sysids = [world_from_args(args)], [args.port], None
    rates = [SENSOR_RATE_HZ[w.vehicle.kind] for w in worlds]
    return PlantServer(worlds, rates, ports, speedup=args.speedup, lockstep=not args.free_run,
                       duration_s=args.duration, sysids=sysids, serial=serial_port_from_args(args),
                       spin_wait=args.spin_wait)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        server = server_from_args(args)
    except (VehicleFileError, ValueError, KeyError, OSError) as exc:
        print(f"sitl: error: {exc}", file=sys.stderr)
        return 2

    def _stop(signum, _frame):
        raise SystemExit(0)

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGUSR1, lambda *_: server.request_unplug())
    signal.signal(signal.SIGUSR2, lambda *_: server.request_replug())
    try:
        server.listen()
        server.accept()
        return server.run()
    except AutopilotGone as exc:
        print(f"plant: {exc} at t = {server.t_us * 1e-6:.2f} s", file=sys.stderr, flush=True)
        return 3
    except OSError as exc:
        print(f"plant: error: {exc}", file=sys.stderr, flush=True)
        return 1
    finally:
        server.close()


if __name__ == "__main__":
    sys.exit(main())
