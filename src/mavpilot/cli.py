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
    p.add_argument("--scenario", default="hover", help="hover, gust-recovery, circle, gps-loss, waypoints, turbulence")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    p.add_argument("--seed", type=int, default=1, help="seed for every noise source")
    p.add_argument("--json", action="store_true", help="print metrics as one JSON object")
    p.add_argument("--plots", metavar="DIR", default=None, help="write PNG time histories to DIR")
    p.add_argument("--no-noise", action="store_true", help="perfect sensors, no wind (for debugging a law)")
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mavpilot", description="mavpilot: a MAVLink-speaking SITL autopilot for a miniature helicopter and an elevon flying wing.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_fly(sub)
    _add_design(sub)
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
    sys.exit(main())
