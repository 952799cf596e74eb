"""``mavpilot formation``: arguments and entry point (imports the controller only when run).

Run-time changes: ``--change T:SHAPE[:SPACING[:FRAME]]`` at vehicle time T
(seconds after the first message), or lines on stdin while it runs:
``shape column``, ``spacing 6``, ``frame ned``, ``quit``.
"""

from __future__ import annotations

import json
import select
import sys


def add_arguments(parser) -> None:
    parser.add_argument("--connect", default="udpin:0.0.0.0:14550", metavar="ADDR",
                        help="MAVLink address(es), comma separated (default udpin:0.0.0.0:14550, "
                             "where every `mavpilot sitl` instance sends)")
    parser.add_argument("--leader", type=int, default=1, help="leader system id (never commanded)")
    parser.add_argument("--followers", required=True, metavar="IDS", help="follower system ids, priority order: 2,3,4,5")
    parser.add_argument("--shape", default="wedge", choices=["line", "wedge", "column"], help="formation shape")
    parser.add_argument("--offsets", default=None, metavar="X,Y[,Z];...",
                        help="custom slot offsets in metres, one per follower (overrides --shape); "
                             "write --offsets=-5,3;... when the first starts with a minus")
    parser.add_argument("--spacing", type=float, default=None, help="spacing between ranks, m (default 8)")
    parser.add_argument("--frame", default="heading", choices=["heading", "ned"],
                        help="offsets in the leader's heading frame or fixed NED")
    parser.add_argument("--min-sep", type=float, default=None, help="minimum separation, m (default 4)")
    parser.add_argument("--rate", type=float, default=None, help="setpoint rate, Hz of vehicle time (default 10)")
    parser.add_argument("--takeoff-alt", type=float, default=None, help="follower takeoff altitude, m (default 10)")
    parser.add_argument("--no-takeoff", action="store_true", help="do not change mode, arm or take off followers")
    parser.add_argument("--close-up", action="store_true", help="move followers up into a lost follower's slot")
    parser.add_argument("--start-leader", action="store_true",
                        help="send MISSION_START to the leader once every follower is in formation")
    parser.add_argument("--change", action="append", default=[], metavar="T:SHAPE[:SPACING[:FRAME]]",
                        help="change the formation at vehicle time T s (repeatable)")
    parser.add_argument("--duration", type=float, default=None, help="stop after S seconds of vehicle time")
    parser.add_argument("--wall-timeout", type=float, default=3600.0, help="wall-clock backstop, s")
    parser.add_argument("--json", action="store_true", help="print the metrics as one JSON object")


def _parse_ids(text: str) -> list[int]:
    from mavpilot.cli import CliError

    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise CliError(f"--followers must be comma-separated system ids, got {text!r}") from None


def _parse_offsets(text: str | None):
    if text is None:
        return None
    from mavpilot.cli import CliError

    try:
        return [[float(v) for v in row.split(",")] for row in text.split(";") if row.strip()]
    except ValueError:
        raise CliError(f"--offsets must be 'x,y[,z];x,y[,z]...' in metres, got {text!r}") from None


def _parse_changes(items: list[str]) -> list[tuple[float, dict]]:
    from mavpilot.cli import CliError

    out = []
    for item in items:
        parts = item.split(":")
        try:
            change = {"shape": parts[1] or None}
            if len(parts) > 2 and parts[2]:
                change["spacing_m"] = float(parts[2])
            if len(parts) > 3 and parts[3]:
                change["frame"] = parts[3]
            out.append((float(parts[0]), change))
        except (ValueError, IndexError):
            raise CliError(f"--change must be T:SHAPE[:SPACING[:FRAME]], got {item!r}") from None
    return sorted(out, key=lambda c: c[0])


def _stdin_command(ctl) -> bool:
    """Apply one stdin line if there is one; False on 'quit' or end of input."""
    try:
        ready, _, _ = select.select([sys.stdin], [], [], 0)
    except (ValueError, OSError):
        return True
    if not ready:
        return True
    line = sys.stdin.readline()
    if not line:
        return True  # stdin closed (e.g. /dev/null): keep running
    words = line.split()
    if not words:
        return True
    if words[0] == "quit":
        return False
    try:
        key, value = words[0], words[1]
        if key == "shape":
            ctl.set_formation(shape=value)
        elif key == "spacing":
            ctl.set_formation(spacing_m=float(value))
        elif key == "frame":
            ctl.set_formation(frame=value)
        else:
            print(f"formation: unknown command {line.strip()!r} (shape|spacing|frame|quit)", file=sys.stderr)
    except (IndexError, ValueError) as exc:
        print(f"formation: bad command {line.strip()!r}: {exc}", file=sys.stderr)
    return True


def main(args) -> int:
    from mavpilot.cli import CliError
    from mavpilot.formation.controller import FormationController
    from mavpilot.formation.metrics import format_table
    from mavpilot.formation.shapes import FormationError, default_params
    from mavpilot.params import ParamError

    params = default_params()
    try:
        for name, value in (("FORM_RATE_HZ", args.rate), ("FORM_TKOFF_ALT", args.takeoff_alt)):
            if value is not None:
                params.set(name, value)
        if args.close_up:
            params.set("FORM_CLOSE_UP", 1.0)
        changes = _parse_changes(args.change)
        log = (lambda line: print(line, file=sys.stderr, flush=True))
        ctl = FormationController(args.connect, args.leader, _parse_ids(args.followers), shape=args.shape,
                                  offsets=_parse_offsets(args.offsets), frame=args.frame,
                                  spacing_m=args.spacing, min_sep_m=args.min_sep, params=params,
                                  takeoff=not args.no_takeoff, log=log)
    except (FormationError, ParamError, OSError) as exc:
        raise CliError(str(exc)) from None
    state = {"t0": None, "started": False, "go": True}

    def until(c) -> bool:
        if state["t0"] is None and c.now_s == c.now_s:
            state["t0"] = c.now_s
        t = c.now_s - state["t0"] if state["t0"] is not None else 0.0
        while changes and t >= changes[0][0]:
            try:
                c.set_formation(**changes.pop(0)[1])
            except FormationError as exc:
                print(f"formation: {exc}", file=sys.stderr)
        if args.start_leader and not state["started"] and len(c.in_formation()) == len(c.core.followers):
            state["started"] = True
            c.start_leader_mission()
        state["go"] = _stdin_command(c)
        return not state["go"]

    try:
        summary = ctl.run(duration_s=args.duration, wall_timeout_s=args.wall_timeout, until=until)
    except KeyboardInterrupt:
        summary = ctl.summary()
    finally:
        ctl.close()
    if args.json:
        print(json.dumps(summary))
    else:
        print(format_table(summary))
    return 0
