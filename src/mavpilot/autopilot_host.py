"""Autopilot host: several autopilots in one process, each with its own plant link and sysid.

``mavpilot sitl --count N`` starts about one host per core rather than N
autopilot processes: each :class:`HostedVehicle` is a complete, separate
autopilot (its own :class:`~mavpilot.autopilot.Autopilot`, parameter store,
router, ground-station links and sysid) that shares only the process and
its event loop. ``mavpilot autopilot`` is the same loop with one vehicle.

The loop waits on every simulator socket at once. When a vehicle's
HIL_SENSOR arrives it runs that vehicle's control tick and answers
HIL_ACTUATOR_CONTROLS at once (the plant is waiting on it); the
ground-station work (:meth:`GcsInterface.tick`) of the vehicles that ticked
runs afterwards, while the plant steps. Each vehicle's flight depends only
on its own sensor stream, so the order in which vehicles are served never
changes a flight.

    python -m mavpilot.autopilot_host --spec host.json

``host.json`` (written by the launcher): ``{"members": [{"index", "vehicle",
"law", "home": [lat, lon, alt], "sim": "tcp:H:P", "outs": [ADDR, ...]}],
"params": FILE|null, "tlog_dir": DIR|null, "signing_key": FILE|null,
"flight_log_dir": DIR|null}``;
member ``index`` flies as sysid ``index + 1``. Exit codes: 0 on
SIGTERM/SIGINT, 3 when the plant closes a simulator link, 2 bad spec.
"""

from __future__ import annotations

import argparse
import json
import select
import signal
import sys
from pathlib import Path

from mavpilot.autopilot import Autopilot
from mavpilot.cli import CliError
from mavpilot.mavlink import hil
from mavpilot.mavlink.gcs import GcsInterface
from mavpilot.mavlink.links import open_link
from mavpilot.mavlink.router import Router
from mavpilot.mavlink.spin_wait import SpinWait
from mavpilot.mavlink.tlog import TlogWriter
from mavpilot.models import VehicleFileError, load_vehicle
from mavpilot.navigation.geodesy import DEFAULT_HOME, GeoOrigin
from mavpilot.params import ParamError, ParamStore

EXIT_PLANT_GONE = 3
_TRUTH_ID = 115  # HIL_STATE_QUATERNION


class PlantGone(Exception):
    """A simulator link closed."""


def open_links(outs: list[str], router: Router, sysid: int, clock, tlog_dir: str | None = None,
               signing_key: str | None = None, tag: str = "") -> list[TlogWriter]:
    """Open each ground-station address on ``router``; returns the tlog writers to close."""
    tlogs: list[TlogWriter] = []
    tdir = Path(tlog_dir) if tlog_dir else None
    if tdir:
        tdir.mkdir(parents=True, exist_ok=True)
    for i, address in enumerate(outs):
        tlog = None
        if tdir:
            name = f"{tag}link{i}_{address.replace(':', '_').replace('/', '_')}.tlog"
            tlog = TlogWriter(tdir / name, clock)
            tlogs.append(tlog)
        try:
            link = open_link(address, source_system=sysid, source_component=1, signing=signing_key, tlog=tlog)
        except (ValueError, OSError) as exc:
            raise CliError(f"cannot open link {address!r}: {exc}") from None
        router.add_link(link)
    return tlogs


class SocketIO:
    """Blocking read/write of a connected socket ``self.sock``: the simulator link's I/O.

    ``spin`` (a :class:`~mavpilot.mavlink.spin_wait.SpinWait`) polls before a read
    blocks: flat-out lockstep with the plant on another CPU. The default, a
    budget of 0, blocks at once and keeps no state, so it can be shared.
    """

    reconnects = False
    spin = SpinWait(0)

    def fileno(self) -> int:
        return self.sock.fileno()

    def read(self) -> bytes:
        """What the plant sent (blocks until something arrives); ``b""`` when it closed."""
        try:
            return self.spin.recv(self.sock)
        except ConnectionError:
            return b""

    def write(self, data: bytes) -> None:
        try:
            self.sock.sendall(data)
        except (BrokenPipeError, ConnectionError):
            pass  # the next read reports the closed link

    def close(self) -> None:
        self.sock.close()


class HostedVehicle:
    """One autopilot, its ground-station interface and its simulator link.

    Parameters
    ----------
    autopilot : Autopilot
    sim : SimLink-like
        Has ``read()`` (bytes, ``b""`` = hung up), ``write(bytes)``,
        ``fileno()``, ``address``, ``close()`` and ``reconnects`` (True:
        ``reopen()`` after a hang-up, as :class:`mavpilot.process.SerialSimLink`);
        a :class:`SocketIO` with ``sock`` and ``address`` set is one.
    outs : list of str
        Ground-station link addresses.
    sysid : int
    flight_log_dir : str or None
        Write the full-rate flight log ``<tag>flight.tlog`` (or
        ``sysid<N>.flight.tlog``) here, flushed every second of sim time.
    """

    def __init__(self, autopilot: Autopilot, sim, outs: list[str], sysid: int,
                 tlog_dir: str | None = None, signing_key: str | None = None, tag: str = "",
                 flight_log_dir: str | None = None) -> None:
        self.ap, self.sysid = autopilot, sysid
        self.sim = sim
        self.router = Router(sysid, 1)
        self.tlogs = open_links(outs, self.router, sysid, self.now_us, tlog_dir, signing_key, tag)
        self.gcs = GcsInterface(autopilot, self.router, sysid)
        self.writer = hil.FrameWriter(sysid, 1)
        self.reader = hil.FrameReader()
        self.t_us = 0
        self._last_sensor_us = -1
        self._last_gps_us = -1
        self._answer = b""  # the last HIL_ACTUATOR_CONTROLS frame, re-sent for a repeated sample
        self.flight_log = None
        if flight_log_dir:
            self.flight_log = open_flight_log(flight_log_dir, autopilot, sysid, tag or f"sysid{sysid}.")
            autopilot.attach_flight_log(self.flight_log)

    def now_us(self) -> int:
        return self.ap.state.timestamp_us if self.ap.state is not None else 0

    def hello(self) -> None:
        """PX4 convention: the autopilot speaks first, with a HEARTBEAT."""
        self.sim.write(self.writer.message(self.gcs.telemetry.heartbeat()))

    def serve(self) -> bool:
        """Read the simulator link once and act on it; True if a control tick ran."""
        data = self.sim.read()
        if not data:
            if not self.sim.reconnects:
                raise PlantGone(f"sysid {self.sysid}: the plant closed the simulator link {self.sim.address}")
            self._reconnect()
            return False
        ticked = False
        ap = self.ap
        # Lazily decoded: the answer to a HIL_SENSOR goes out before what follows it in
        # the read (the plant's truth) costs any parsing.
        for mid, f in self.reader.messages(data):
            if mid == hil.HIL_SENSOR_ID:
                if f.time_usec <= self._last_sensor_us:
                    # A sample we already answered (the plant re-sent it after a lost
                    # answer or a reconnect): answer again, do not tick twice.
                    self.sim.write(self._answer)
                    continue
                controls = ap.on_sensor(hil.msg_to_sensor(f))
                self._answer = self.writer.actuators(controls)
                self.sim.write(self._answer)
                ap.post_tick()  # while the plant steps
                self._last_sensor_us = f.time_usec
                self.t_us = controls.timestamp_us
                ticked = True
            elif mid == hil.HIL_GPS_ID:
                if f.time_usec > self._last_gps_us:  # a re-sent frame repeats its fix: fuse it once
                    self._last_gps_us = f.time_usec
                    ap.on_gps(hil.msg_to_gps(f))
            elif mid == _TRUTH_ID:
                self.gcs.telemetry.truth = f
            elif mid == hil.BATTERY_STATUS_ID:
                ap.on_battery(*hil.msg_to_battery(f, self.t_us))
        return ticked

    def _reconnect(self) -> None:
        t_s = self.t_us * 1e-6
        print(f"autopilot: sysid {self.sysid}: plant link {self.sim.address} hung up at t = {t_s:.2f} s; "
              f"reopening", file=sys.stderr, flush=True)
        if self.flight_log is not None:
            self.flight_log.flush()
        self.sim.reopen()
        self.reader = hil.FrameReader()  # drop a frame cut in half by the unplug
        self.hello()
        print(f"autopilot: sysid {self.sysid}: plant link {self.sim.address} back", file=sys.stderr, flush=True)

    def close(self) -> None:
        for t in self.tlogs:
            t.close()
        if self.flight_log is not None:
            self.flight_log.close()
        self.router.close()
        self.sim.close()


def open_flight_log(directory: str, autopilot: Autopilot, sysid: int, tag: str):
    """A FlightLogWriter for ``autopilot`` at ``directory/<tag>flight.tlog`` (throttle channel, home)."""
    from mavpilot.flightlog import for_vehicle

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    return for_vehicle(d / f"{tag}flight.tlog", autopilot.vehicle, autopilot.home, source_system=sysid)


def run_host(vehicles: list[HostedVehicle]) -> None:
    """Serve ``vehicles`` until a simulator link closes (PlantGone) or a signal stops the process."""
    for v in vehicles:
        v.hello()
    if len(vehicles) == 1:  # one link: a blocking read is the cheapest wait
        v = vehicles[0]
        while True:
            if v.serve():
                v.gcs.tick(v.t_us)
    by_fd = {v.sim.fileno(): v for v in vehicles}
    poller = select.epoll()
    try:
        for fd in by_fd:
            poller.register(fd, select.EPOLLIN)
        while True:
            ticked = []
            for fd, _ in poller.poll():
                v = by_fd.get(fd)
                if v is None:
                    continue
                if v.serve():
                    ticked.append(v)
                if v.sim.fileno() != fd:  # a serial link reopened on a new descriptor
                    poller.unregister(fd)
                    del by_fd[fd]
                    by_fd[v.sim.fileno()] = v
                    poller.register(v.sim.fileno(), select.EPOLLIN)
            for v in ticked:
                v.gcs.tick(v.t_us)
    finally:
        poller.close()


def load_spec(path: str) -> dict:
    """The host spec at ``path``, checked: CliError naming the file, member and field at fault."""
    try:
        spec = json.loads(Path(path).read_text())
    except ValueError as exc:
        raise CliError(f"{path}: not JSON ({exc})") from None
    members = spec.get("members") if isinstance(spec, dict) else None
    if not isinstance(members, list) or not members:
        raise CliError(f"{path}: needs a non-empty \"members\" list")
    for i, m in enumerate(members):
        check_member(m, f"{path}: member {i}")
    return spec


def check_member(member, where: str) -> None:
    """Raise CliError (prefixed ``where``) unless ``member`` has the fields the module docstring lists."""
    if not isinstance(member, dict):
        raise CliError(f"{where}: expected an object, got {type(member).__name__}")
    for key, kind, what in (("index", int, "an integer"), ("vehicle", str, "a string"), ("sim", str, "a string")):
        if key not in member:
            raise CliError(f"{where}: missing \"{key}\"")
        if not isinstance(member[key], kind) or isinstance(member[key], bool):
            raise CliError(f"{where}: \"{key}\" must be {what}, got {member[key]!r}")
    if not 0 <= member["index"] <= 254:
        raise CliError(f"{where}: \"index\" {member['index']} is outside 0..254 (sysid = index + 1)")
    home = member.get("home")
    if home is not None and not (isinstance(home, list) and len(home) == 3
                                 and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in home)):
        raise CliError(f"{where}: \"home\" must be [lat, lon, alt], got {home!r}")
    outs = member.get("outs", [])
    if not (isinstance(outs, list) and all(isinstance(o, str) for o in outs)):
        raise CliError(f"{where}: \"outs\" must be a list of link addresses, got {outs!r}")
    if member.get("law") is not None and not isinstance(member["law"], str):
        raise CliError(f"{where}: \"law\" must be a law name or null, got {member['law']!r}")


def build_vehicle(member: dict, params_file: str | None, tlog_dir: str | None, signing_key: str | None,
                  sim_factory, flight_log_dir: str | None = None) -> HostedVehicle:
    """A HostedVehicle from one spec member, as :func:`load_spec` checked it."""
    vehicle = load_vehicle(member["vehicle"])
    home = GeoOrigin(*member["home"]) if member.get("home") else DEFAULT_HOME
    sysid = int(member["index"]) + 1
    params = ParamStore()
    try:
        ap = Autopilot(vehicle, member.get("law"), params, home)
    except ValueError as exc:
        raise CliError(f"sysid {sysid}: {exc}") from None
    if params_file:
        ignored = params.load(params_file, strict=False)
        if ignored:  # as a single autopilot says it (mavpilot.process)
            print(f"autopilot: sysid {sysid}: {params_file}: ignored {', '.join(ignored)}", file=sys.stderr)
    sim = sim_factory(member["sim"])
    tag = f"sysid{sysid}_"
    return HostedVehicle(ap, sim, list(member.get("outs", [])), sysid, tlog_dir, signing_key, tag,
                         flight_log_dir=flight_log_dir)


def main(argv=None) -> int:
    from mavpilot.process import open_sim_link

    p = argparse.ArgumentParser(prog="python -m mavpilot.autopilot_host", description=__doc__.splitlines()[0])
    p.add_argument("--spec", required=True, metavar="FILE.json")
    args = p.parse_args(argv)
    vehicles: list[HostedVehicle] = []

    def _stop(signum, _frame):
        raise SystemExit(0)

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    try:
        spec = load_spec(args.spec)
        for m in spec["members"]:
            vehicles.append(build_vehicle(m, spec.get("params"), spec.get("tlog_dir"), spec.get("signing_key"),
                                          lambda addr: open_sim_link(addr, connect_attempts=600),
                                          spec.get("flight_log_dir")))
    except (CliError, VehicleFileError, ParamError, KeyError, OSError, ValueError) as exc:
        print(f"autopilot host: error: {exc}", file=sys.stderr, flush=True)
        for v in vehicles:
            v.close()
        return 2
    ids = ", ".join(str(v.sysid) for v in vehicles)
    print(f"autopilot host: sysids {ids} ({len(vehicles)} vehicles)", file=sys.stderr, flush=True)
    try:
        run_host(vehicles)
    except PlantGone as exc:
        t_s = max(v.t_us for v in vehicles) * 1e-6
        print(f"autopilot host: {exc} at t = {t_s:.2f} s", file=sys.stderr, flush=True)
        return EXIT_PLANT_GONE
    finally:
        for v in vehicles:
            v.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
