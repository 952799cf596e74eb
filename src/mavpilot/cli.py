"""The ``mavpilot`` command line: one subcommand per job.

Handlers are imported lazily (``module:function``) so ``mavpilot --help``
stays fast and a broken optional part cannot stop the others from running.
Every handler takes the parsed ``argparse.Namespace`` and returns an exit
code; a :class:`CliError` becomes ``mavpilot: error: ...`` and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys


class CliError(Exception):
    """A user-facing error: bad option value, unknown vehicle, unreadable file."""


def _int_range(lo: int, hi: int | None = None):
    """argparse type: an integer in lo..hi (hi None: no upper bound), named in the error."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < lo or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(
                f"{value} is outside {lo}..{hi}" if hi is not None else f"{value} is below {lo}")
        return value
    return parse


def _positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"{value:g} is not > 0")
    return value


_SYSID = _int_range(1, 255)  # MAVLink system ids (0 is broadcast)
_INSTANCE = _int_range(0, 1000)  # keeps 4560 + N and 5760 + 10 N valid ports


def _handler(target: str):
    def run(args: argparse.Namespace) -> int:
        module, func = target.split(":")
        return getattr(importlib.import_module(module), func)(args)

    return run


def _add_fly(sub) -> None:
    p = sub.add_parser("fly", help="fly a vehicle in-process (plant, sensors, estimator, law)",
                       description="Closed-loop simulation without MAVLink; prints flight metrics.")
    p.add_argument("--vehicle", default="heli", help="heli, elevon, or a vehicle .toml path")
    p.add_argument("--law", default=None,
                   help="heli: cascaded | lqg; elevon: designed | field (default: cascaded / field)")
    p.add_argument("--scenario", default=None,
                   help="hover, gust-recovery, circle, gps-loss, sysid, waypoints, turbulence "
                        "(default: hover for the helicopter, waypoints for the wing)")
    p.add_argument("--duration", type=_positive_float, default=None, help="simulated seconds (default: the scenario's)")
    p.add_argument("--seed", type=int, default=1, help="seed for every noise source")
    p.add_argument("--json", action="store_true", help="print metrics as one JSON object")
    p.add_argument("--plots", metavar="DIR", default=None, help="write PNG time histories to DIR")
    p.add_argument("--no-noise", action="store_true", help="perfect sensors, no wind (for debugging a law)")
    p.add_argument("--flight-log", metavar="PATH", default=None,
                   help="write the full-rate flight log (.tlog, what `mavpilot sysid` reads)")
    p.set_defaults(func=_handler("sitl.fly:main"))


def _add_design(sub) -> None:
    p = sub.add_parser("design", help="reproduce the papers' control designs",
                       description="Compute the source designs' derived models, gains, poles and margins.")
    dsub = p.add_subparsers(dest="design_vehicle", required=True, metavar="{elevon,heli}")
    for name, target, text in (
        ("elevon", "mavpilot.design.elevon:main", "P15035 derived models, loops and modes"),
        ("heli", "mavpilot.design.heli:main", "helicopter LQR/observer gains, poles and margins"),
    ):
        q = dsub.add_parser(name, help=text, description=text)
        q.add_argument("--vehicle", default=name, help="vehicle name or .toml path")
        q.add_argument("--json", action="store_true", help="print one JSON object")
        q.add_argument("--plots", metavar="DIR", default=None, help="write root loci and step responses as PNG")
        q.set_defaults(func=_handler(target))


def _add_sitl(sub) -> None:
    p = sub.add_parser("sitl", help="start a SITL plant and an autopilot (or a team), ready for ground stations",
                       description="Start the plant process and the autopilot process and supervise both. "
                                   "By default the autopilot sends to udp 127.0.0.1:14550 and 127.0.0.1:14540+N "
                                   "and serves MAVLink on tcp 5760+10N. With --count or --team: one plant process "
                                   "steps every vehicle on one lockstep clock and a few autopilot host processes "
                                   "run the autopilots; vehicle i (0-based) is sysid i+1 at instance N+i "
                                   "(tcp 5760+10(N+i), udp 14540+N+i), and every vehicle sends to udp 14550.")
    p.add_argument("--vehicle", default="heli", help="heli, elevon, or a vehicle .toml path")
    p.add_argument("--law", default=None, help="heli: cascaded | lqg; elevon: designed | field")
    p.add_argument("--speedup", type=float, default=1.0, help="times real time; 0 = as fast as possible")
    p.add_argument("--instance", type=_INSTANCE, default=0, help="instance number N (port offsets), 0..1000")
    p.add_argument("--sysid", type=_SYSID, default=1, help="MAVLink system id 1..255 (one vehicle; a team uses 1..N)")
    p.add_argument("--count", type=int, default=1, metavar="N",
                   help="fly N vehicles of --vehicle, in a line east of home --spacing m apart")
    p.add_argument("--team", default=None, metavar="FILE",
                   help="team file (TOML): [[vehicle]] tables with type (heli/elevon/path), optional law, "
                        "start north_m/east_m from home or lat/lon, count (mixed teams)")
    p.add_argument("--spacing", type=float, default=5.0, metavar="M", help="--count line spacing (m)")
    p.add_argument("--hosts", type=int, default=None, metavar="H",
                   help="autopilot host processes for a team (default: one per core, at most N)")
    p.add_argument("--home", default=None, metavar="LAT,LON,ALT",
                   help="home position (default: CMAC, Canberra); a southern latitude as --home=-35.36,149.17,584")
    p.add_argument("--seed", type=int, default=1, help="seed for every noise source (a team: seed + index)")
    p.add_argument("--out", action="append", default=[], metavar="ADDR",
                   help="extra ground-station link (udpout:H:P, udpin:H:P, tcp:H:P, tcpin:H:P, serial:DEV:BAUD); "
                        "in a team every vehicle opens it")
    p.add_argument("--no-default-outs", action="store_true", help="do not send to 14550/14540")
    _add_world_options(p)
    p.add_argument("--params", default=None, metavar="FILE", help="parameter file to load at start")
    p.add_argument("--tlog-dir", default=None, metavar="DIR", help="write one .tlog per ground-station link here")
    p.add_argument("--signing-key", default=None, metavar="FILE", help="MAVLink 2 signing key for ground-station links")
    p.add_argument("--flight-log", default=None, metavar="DIR",
                   help="write each vehicle's full-rate flight log (.tlog, flushed every sim second) here")
    p.add_argument("--sim-pty", action="store_true",
                   help="run the simulator link over a pseudo-terminal at 921600 baud (as a board's serial HIL "
                        "link) instead of TCP; one vehicle only")
    p.add_argument("--cpu", default="auto", metavar="auto|none|N|P,A",
                   help="one vehicle: where the plant and the autopilot run. auto = a CPU each (the last two "
                        "allowed, offset by the instance), polling the simulator link before blocking; N = both "
                        "on CPU N; P,A = plant on P, autopilot on A; none = let the scheduler place them")
    p.add_argument("--verbose", "-v", action="store_true", help="echo both processes' logs")
    p.set_defaults(func=_handler("mavpilot.sitl_launcher:main"))


def _add_world_options(p) -> None:
    p.add_argument("--wind", default=None, metavar="SPEED,DIR", help="steady wind m/s from DIR degrees")
    p.add_argument("--gusts", type=float, default=None, metavar="M_S", help="random gusts up to this speed")
    p.add_argument("--turbulence", default=None, choices=["light", "moderate", "severe"], help="Dryden turbulence")
    p.add_argument("--gps-outage", default=None, metavar="T0:T1", help="no GPS fix from T0 to T1 s (sim time)")
    p.add_argument("--start", default=None, choices=["ground", "airborne"],
                   help="heli default: ground; wing: airborne (hand launch)")
    p.add_argument("--alt", type=float, default=None, help="airborne start altitude above home (m)")
    p.add_argument("--no-noise", action="store_true", help="perfect sensors")
    p.add_argument("--battery-start", type=float, default=None, metavar="FRAC",
                   help="battery state of charge at start, 0..1 (e.g. 0.22 to test the low-battery failsafe)")
    p.add_argument("--gps-glitch", action="append", default=[], metavar="T:N:E[:DUR]",
                   help="GPS position jump of N m north, E m east from T s for DUR s (default 30); repeatable")


def _add_autopilot(sub) -> None:
    p = sub.add_parser("autopilot", help="run the autopilot process (estimator, laws, modes, MAVLink)",
                       description="The autopilot: connects to a simulator or a flight board and serves ground stations.")
    p.add_argument("--vehicle", default="heli", help="heli, elevon, or a vehicle .toml path")
    p.add_argument("--law", default=None, help="heli: cascaded | lqg; elevon: designed | field")
    p.add_argument("--sim", default="tcp:127.0.0.1:4560", metavar="ADDR",
                   help="plant link: tcp:HOST:PORT (SITL) or serial:DEVICE:BAUD (a flight board over HIL)")
    p.add_argument("--out", action="append", default=[], metavar="ADDR",
                   help="ground-station link; repeat for several (udpout:H:P, udpin:H:P, tcp:H:P, tcpin:H:P, serial:DEV:BAUD)")
    p.add_argument("--serial", default=None, metavar="DEVICE", help="ground-station/telemetry radio on a serial device")
    p.add_argument("--baud", type=int, default=57600, help="baud rate for --serial")
    p.add_argument("--sysid", type=_SYSID, default=1, help="MAVLink system id, 1..255")
    p.add_argument("--home", default=None, metavar="LAT,LON,ALT",
                   help="home / estimator origin; a southern latitude as --home=-35.36,149.17,584")
    p.add_argument("--params", default=None, metavar="FILE", help="parameter file to load at start")
    p.add_argument("--tlog-dir", default=None, metavar="DIR", help="write one .tlog per ground-station link here")
    p.add_argument("--signing-key", default=None, metavar="FILE", help="MAVLink 2 signing key for ground-station links")
    p.add_argument("--flight-log", default=None, metavar="DIR",
                   help="write the full-rate flight log (sysid<N>.flight.tlog, flushed every sim second) here")
    p.add_argument("--spin-wait", type=int, default=0, metavar="N",
                   help="TCP simulator link: poll it up to N times (~1 us each) before a read blocks; for flat-out "
                        "lockstep with the plant on another CPU (mavpilot sitl sets it)")
    p.set_defaults(func=_handler("mavpilot.process:main"))


def _add_sysid(sub) -> None:
    p = sub.add_parser("sysid", help="system identification from flight logs",
                       description="Select excitation segments, fit ARX / frequency-response models, "
                                   "validate, and write a vehicle file.")
    # The sysid package declares its own subcommands; its module imports nothing heavy.
    from mavpilot.sysid.cli import add_subcommands

    add_subcommands(p, _handler)


def _add_campaign(sub) -> None:
    p = sub.add_parser("campaign", help="Monte-Carlo campaigns: many seeded flights, one results table",
                       description="Run a scenario many times with varied seeds, wind, noise, parameters "
                                   "and failures, locally (process pool) or on a Ray cluster.")
    from mavpilot.campaign.cli import add_arguments

    add_arguments(p)
    p.set_defaults(func=_handler("mavpilot.campaign.cli:main"))


def _add_formation(sub) -> None:
    p = sub.add_parser("formation", help="leader-follower formation flight over MAVLink guided targets",
                       description="Hold followers at offsets from a leader (line, wedge, column) with a "
                                   "minimum separation, using each vehicle's GUIDED position/velocity targets.")
    from mavpilot.formation.cli import add_arguments

    add_arguments(p)
    p.set_defaults(func=_handler("mavpilot.formation.cli:main"))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mavpilot", description="mavpilot: a MAVLink-speaking SITL autopilot for a miniature helicopter and an elevon flying wing.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_fly(sub)
    _add_design(sub)
    _add_sitl(sub)
    _add_autopilot(sub)
    _add_sysid(sub)
    _add_campaign(sub)
    _add_formation(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from mavpilot.models import VehicleFileError
    from mavpilot.params import ParamError

    try:
        return int(args.func(args) or 0)
    except (CliError, VehicleFileError, ParamError) as exc:
        print(f"mavpilot: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    # ``python -m mavpilot.cli`` (how the launcher starts its children): run the imported
    # module's main, so the CliError other modules raise is the class it catches.
    from mavpilot.cli import main as _main

    sys.exit(_main())
