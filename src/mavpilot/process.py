"""``mavpilot autopilot``: the autopilot process.

Connects to the plant (a SITL simulator over TCP, PX4 convention, or a
flight board / a plant on a serial device, ``--sim serial:DEVICE:BAUD``), opens
the ground-station links, and runs one control tick per HIL_SENSOR: the
sensor sample's ``time_usec`` is the only clock. After each tick it answers
HIL_ACTUATOR_CONTROLS at once (lockstep latency first), then serves the
ground stations for that tick. The loop is the autopilot host's
(:mod:`mavpilot.autopilot_host`) with one vehicle.

A serial plant link that hangs up (a USB unplug) is reopened without
restarting (:class:`SerialSimLink`); a TCP one that closes means the plant
process ended. ``--flight-log DIR`` writes the full-rate flight log
(``sysid<N>.flight.tlog``, :class:`mavpilot.flightlog.FlightLogWriter`).

Exit codes: 0 on SIGTERM/SIGINT; 3 when the plant closes the simulator
link (reported on stderr with the simulation time); 2 for bad arguments.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import sys
import time

from mavpilot.autopilot import Autopilot
from mavpilot.autopilot_host import EXIT_PLANT_GONE, HostedVehicle, PlantGone, SocketIO, run_host
from mavpilot.cli import CliError
from mavpilot.mavlink.spin_wait import SpinWait
from mavpilot.models import load_vehicle
from mavpilot.navigation.geodesy import DEFAULT_HOME, GeoOrigin
from mavpilot.params import ParamStore

__all__ = ["EXIT_PLANT_GONE", "PlantGone", "SerialSimLink", "SimLink", "main", "open_sim_link", "parse_home"]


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


class SimLink(SocketIO):
    """The plant link over TCP: a blocking client that yields the plant's bytes.

    Blocking is right here: in lockstep nothing can happen until the plant
    sends the next sensor sample. Connecting retries for a while at start
    (the plant may still be binding); that is process start-up, not flight.
    A closed TCP link is final (the plant process ended): :meth:`read`
    returns ``b""`` and the host reports the plant gone. ``spin_wait`` > 0
    polls that many times before a read blocks (:mod:`mavpilot.mavlink.spin_wait`).
    """

    def __init__(self, address: str, connect_attempts: int = 100, spin_wait: int = 0) -> None:
        kind, _, rest = address.partition(":")
        host, _, port = rest.rpartition(":")
        if kind != "tcp" or not host or not port.isdigit():
            raise CliError(f"--sim must be tcp:HOST:PORT or serial:DEVICE:BAUD, got {address!r}")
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
        self.spin = SpinWait(spin_wait)



class SerialSimLink:
    """The plant link to a flight board (or a plant on a pty) over a serial device.

    pyserial opens and configures the port (raw, ``baud``); reads then go
    to its descriptor in blocks (``select`` + ``os.read`` of up to 64 KiB,
    never byte by byte). A hang-up (EIO, or end-of-file on a pty whose
    other side closed, as after a USB unplug) makes :meth:`read` return
    ``b""``; the host then calls :meth:`reopen`, which retries the device
    path every ``retry_s`` wall seconds until it is back. Waiting for a
    device is I/O, not flight: simulation time stands still meanwhile
    because no sensor sample arrives.
    """

    reconnects = True

    def __init__(self, device: str, baud: int, retry_s: float = 0.1, wait_s: float = 10.0) -> None:
        if not device:
            raise CliError("--sim serial:DEVICE:BAUD needs a device path")
        if not (isinstance(baud, int) and baud > 0):
            raise CliError(f"--sim serial baud must be a positive integer, got {baud!r}")
        self.device, self.baud, self.retry_s = device, baud, float(retry_s)
        self.address = f"serial:{device}:{baud}"
        self._ser = None
        self._lost = False
        self.reopens = 0
        if not self._open():
            # Start-up: the board (or the plant's pty) may still be appearing.
            for _ in range(max(1, int(wait_s / self.retry_s))):
                time.sleep(self.retry_s)
                if self._open():
                    break
            else:
                raise CliError(f"cannot open the plant serial device {device!r}")

    def _open(self) -> bool:
        import serial

        try:
            self._ser = serial.Serial(self.device, self.baud, timeout=0, write_timeout=0)
        except (ValueError, OverflowError) as exc:
            raise CliError(f"{self.address}: {exc}") from None
        except (serial.SerialException, OSError):
            self._ser = None
            return False
        self._lost = False
        return True

    def fileno(self) -> int:
        return self._ser.fileno()

    def read(self) -> bytes:
        if self._ser is None or self._lost:
            return b""
        fd = self._ser.fileno()
        try:
            select.select([fd], [], [])
            return os.read(fd, 65536)  # empty after readable = hang-up
        except OSError:  # EIO: the other side is gone
            return b""

    def write(self, data: bytes) -> None:
        if self._ser is None or self._lost:
            return
        fd = self._ser.fileno()
        view = memoryview(data)
        try:
            while view:
                try:
                    n = os.write(fd, view)
                except BlockingIOError:
                    select.select([], [fd], [], 1.0)
                    continue
                view = view[n:]
        except OSError:
            self._lost = True

    def reopen(self) -> None:
        """Close the dead descriptor and wait until the device path opens again."""
        self._close_port()
        while not self._open():
            time.sleep(self.retry_s)
        self.reopens += 1

    def _close_port(self) -> None:
        if self._ser is not None:
            try:
                self._ser.close()
            except OSError:
                pass
        self._ser = None

    def close(self) -> None:
        self._close_port()


def open_sim_link(address: str, connect_attempts: int = 100, spin_wait: int = 0):
    """The plant link ``address``: ``tcp:HOST:PORT`` (SITL) or ``serial:DEVICE:BAUD`` (a board).

    ``spin_wait`` applies to TCP only (a serial read already waits in the driver)."""
    if address.startswith("serial:"):
        device, _, baud = address[len("serial:"):].rpartition(":")
        if not baud.isdigit():
            raise CliError(f"--sim must be serial:DEVICE:BAUD, got {address!r}")
        return SerialSimLink(device, int(baud))
    return SimLink(address, connect_attempts, spin_wait)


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
    if getattr(args, "spin_wait", 0) < 0:
        raise CliError(f"--spin-wait must be >= 0, got {args.spin_wait}")
    sim = open_sim_link(args.sim, spin_wait=getattr(args, "spin_wait", 0))
    v = HostedVehicle(ap, sim, outs, sysid, args.tlog_dir, args.signing_key,
                      flight_log_dir=getattr(args, "flight_log", None))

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
