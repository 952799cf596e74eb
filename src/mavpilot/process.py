"""``mavpilot autopilot``: the autopilot process.

Connects to the plant (a SITL simulator over TCP, PX4 convention), opens
the ground-station links, and runs one control tick per HIL_SENSOR: the
sensor sample's ``time_usec`` is the only clock. After each tick it answers
HIL_ACTUATOR_CONTROLS at once (lockstep latency first), then serves the
ground stations for that tick. The loop is the autopilot host's
(:mod:`mavpilot.autopilot_host`) with one vehicle.

Exit codes: 0 on SIGTERM/SIGINT; 3 when the plant closes the simulator
link (reported on stderr with the simulation time); 2 for bad arguments.
"""

from __future__ import annotations

import signal
import socket
import sys
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.autopilot import Autopilot
from mavpilot.autopilot_host import EXIT_PLANT_GONE, HostedVehicle, PlantGone, run_host
from mavpilot.cli import CliError
from mavpilot.models import load_vehicle
from mavpilot.navigation.geodesy import DEFAULT_HOME, GeoOrigin
from mavpilot.params import ParamStore

__all__ = ["EXIT_PLANT_GONE", "PlantGone", "SimLink", "main", "parse_home"]


def parse_home(text: str | None) -> GeoOrigin:
    if not text:
        return DEFAULT_HOME
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise CliError(f"--home must be LAT,LON,ALT in degrees and metres, got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise CliError(f"--home {text!r} is not a position on Earth")
    return GeoOrigin(lat, lon, alt)


class SimLink:
    """The plant link: a blocking TCP client that yields the plant's messages.

    Blocking is right here: in lockstep nothing can happen until the plant
    sends the next sensor sample. Connecting retries for a while at start
    (the plant may still be binding); that is process start-up, not flight.
    """

    def __init__(self, address: str, sysid: int, connect_attempts: int = 100) -> None:
        kind, _, rest = address.partition(":")
        host, _, port = rest.rpartition(":")
        if kind != "tcp" or not host or not port.isdigit():
            raise CliError(f"--sim must be tcp:HOST:PORT, got {address!r}")
        self.address = address
        for attempt in range(connect_attempts):
            try:
                self.sock = socket.create_connection((host, int(port)))
                break
            except OSError:
                if attempt == connect_attempts - 1:
                    raise CliError(f"cannot connect to the plant at {address}") from None
                time.sleep(0.1)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self._parser = mavlink2.MAVLink(None)

    def send(self, msg) -> None:
        self.sock.sendall(msg.pack(self._mav))

    def recv(self) -> list:
        data = self.sock.recv(65536)
        if not data:
            raise PlantGone("the plant closed the simulator link")
        return self._parser.parse_buffer(data) or []

    def close(self) -> None:
        self.sock.close()


def main(args) -> int:
    vehicle = load_vehicle(args.vehicle)
    home = parse_home(args.home)
    params = ParamStore()
    try:
        ap = Autopilot(vehicle, args.law, params, home)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    if args.params:
        ignored = params.load(args.params, strict=False)
        if ignored:
            print(f"autopilot: {args.params}: ignored {', '.join(ignored)}", file=sys.stderr)
    sysid = args.sysid
    outs = list(args.out)
    if args.serial:
        outs.append(f"serial:{args.serial}:{args.baud}")
    sim = SimLink(args.sim, sysid)
    v = HostedVehicle(ap, sim, outs, sysid, args.tlog_dir, args.signing_key)

    def _stop(signum, _frame):
        raise SystemExit(0)

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    print(f"autopilot: {vehicle.name} ({ap.law_name}) sysid {sysid}, plant {args.sim}", file=sys.stderr, flush=True)
    code = 0
    try:
        run_host([v])
    except PlantGone as exc:
        t_s = ap.state.timestamp_us * 1e-6 if ap.state is not None else 0.0
        print(f"autopilot: {exc} at t = {t_s:.2f} s", file=sys.stderr, flush=True)
        code = EXIT_PLANT_GONE
    finally:
        v.close()
    return code
