"""``mavpilot autopilot``: the autopilot process.

Connects to the plant (a SITL simulator over TCP, PX4 convention), opens
the ground-station links, and runs one control tick per HIL_SENSOR: the
sensor sample's ``time_usec`` is the only clock. After each tick it answers
HIL_ACTUATOR_CONTROLS at once (lockstep latency first), then serves the
ground stations for that tick.

Exit codes: 0 on SIGTERM/SIGINT; 3 when the plant closes the simulator
link (reported on stderr with the simulation time); 2 for bad arguments.
"""

from __future__ import annotations

import signal
import socket
import sys
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mavpilot.autopilot import Autopilot
from mavpilot.cli import CliError
from mavpilot.mavlink import hil
from mavpilot.mavlink.gcs import GcsInterface
from mavpilot.mavlink.links import open_link
from mavpilot.mavlink.router import Router
from mavpilot.mavlink.tlog import TlogWriter
from mavpilot.models import load_vehicle
from mavpilot.navigation.geodesy import DEFAULT_HOME, GeoOrigin
from mavpilot.params import ParamStore

EXIT_PLANT_GONE = 3


class PlantGone(Exception):
    """The simulator link closed."""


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


def _open_links(args, router: Router, sysid: int, clock) -> list[TlogWriter]:
    outs = list(args.out)
    if args.serial:
        outs.append(f"serial:{args.serial}:{args.baud}")
    tlogs: list[TlogWriter] = []
    tlog_dir = Path(args.tlog_dir) if args.tlog_dir else None
    if tlog_dir:
        tlog_dir.mkdir(parents=True, exist_ok=True)
    for i, address in enumerate(outs):
        tlog = None
        if tlog_dir:
            tlog = TlogWriter(tlog_dir / f"link{i}_{address.replace(':', '_').replace('/', '_')}.tlog", clock)
            tlogs.append(tlog)
        try:
            link = open_link(address, source_system=sysid, source_component=1,
                             signing=args.signing_key, tlog=tlog)
        except (ValueError, OSError) as exc:
            raise CliError(f"cannot open link {address!r}: {exc}") from None
        router.add_link(link)
    return tlogs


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
    router = Router(sysid, 1)
    clock = lambda: ap.state.timestamp_us if ap.state is not None else 0  # noqa: E731
    tlogs = _open_links(args, router, sysid, clock)
    gcs = GcsInterface(ap, router, sysid)
    sim = SimLink(args.sim, sysid)

    def _stop(signum, _frame):
        raise SystemExit(0)

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    print(f"autopilot: {vehicle.name} ({ap.law_name}) sysid {sysid}, plant {args.sim}", file=sys.stderr, flush=True)
    code = 0
    try:
        sim.send(gcs.telemetry.heartbeat())
        while True:
            for msg in sim.recv():
                kind = msg.get_type()
                if kind == "HIL_SENSOR":
                    controls = ap.on_sensor(hil.msg_to_sensor(msg))
                    sim.send(hil.actuators_to_msg(controls))
                    gcs.tick(controls.timestamp_us)
                elif kind == "HIL_GPS":
                    ap.on_gps(hil.msg_to_gps(msg))
                elif kind == "HIL_STATE_QUATERNION":
                    gcs.telemetry.truth = msg
    except PlantGone as exc:
        t_s = ap.state.timestamp_us * 1e-6 if ap.state is not None else 0.0
        print(f"autopilot: {exc} at t = {t_s:.2f} s", file=sys.stderr, flush=True)
        code = EXIT_PLANT_GONE
    finally:
        for t in tlogs:
            t.close()
        router.close()
        sim.close()
    return code
