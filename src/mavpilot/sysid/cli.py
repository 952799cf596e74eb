"""Subcommands of ``mavpilot sysid`` (argparse only here: numpy/scipy load in the handlers).

``segments LOG``, ``fit LOG --vehicle BASE --out NEW.toml``,
``validate LOG --vehicle NEW.toml``; each handler is
``mavpilot.sysid.cli:<name>_main(args) -> int``.
"""

from __future__ import annotations

import json


def add_subcommands(parser, handler) -> None:
    sub = parser.add_subparsers(dest="sysid_command", metavar="{segments,fit,validate}")
    parser.set_defaults(func=lambda args: parser.print_help() or 2)

    def common(p, vehicle_default):
        p.add_argument("log", help=".tlog file (ground-station telemetry or the flight log)")
        p.add_argument("--vehicle", default=vehicle_default, help="vehicle name or .toml path")
        p.add_argument("--log-rate", type=float, default=None,
                       help="resampling rate of the log (Hz; default 50 helicopter, the 30 Hz ticks wing)")
        p.add_argument("--truth", action="store_true", help="use SIM_STATE truth instead of the estimator")
        p.add_argument("--json", action="store_true", help="print one JSON object")

    p = sub.add_parser("segments", help="list the sweep and doublet segments of a log",
                       description="Detect the sweep and doublet segments on each actuator channel.")
    common(p, "heli")
    p.set_defaults(func=handler("mavpilot.sysid.cli:segments_main"))

    p = sub.add_parser("fit", help="identify a model from the sweeps and write a vehicle file",
                       description="Fit the base vehicle's model to the log's sweeps: helicopter: "
                                   "frequency-domain fit of the 11-state model entries; wing: MIMO ARX "
                                   "(7)-(9) by prediction error on Euler rates (pem: output error with an AR noise "
                                   "model; oe: without; (7) and (8), and (9) with --fit-yaw) "
                                   "or MIMO ARX on gyro rates (arx, the paper's method). Writes a vehicle "
                                   "file that fly/sitl/design accept.")
    common(p, "heli")
    p.add_argument("--out", required=True, metavar="NEW.toml", help="vehicle file to write")
    p.add_argument("--method", choices=["pem", "oe", "arx", "freq"], default=None,
                   help="pem (wing default), oe (pem without the noise model), arx (wing, gyro q p r = "
                        "(7)-(9) as on the MP2028) or freq (helicopter)")
    p.add_argument("--noise-order", type=int, default=None,
                   help="pem: AR order of the noise model (default 4 at the 30 Hz ticks)")
    p.add_argument("--cr-max", type=float, default=None,
                   help="pem/oe: a real pole with a larger Cramer-Rao bound (%%), or that nearly cancels a zero, "
                        "is left to the DC gain: the base file's nearest zero is fixed (default 10)")
    p.add_argument("--fit-yaw", action="store_true",
                   help="pem/oe: also fit (9) r_dD from the yaw rate, when the log's yaw gyro follows it (a real "
                        "wing, or SITL scenario sysid_yaw); the default SITL plant's yaw is turn kinematics")
    p.add_argument("--na", type=int, default=3, help="ARX denominator order")
    p.add_argument("--nb", type=int, default=2, help="ARX numerator length")
    p.add_argument("--nk", type=int, default=1, help="ARX input delay (samples)")
    p.add_argument("--rate", type=float, default=5.0, help="ARX fit rate (Hz)")
    p.add_argument("--band", default="0.2,2.0", metavar="F0,F1", help="frequency-fit band (Hz)")
    p.add_argument("--use-doublets", action="store_true",
                   help="fit on the doublets too (ARX: adds low-frequency content; then validate on another log)")
    p.set_defaults(func=handler("mavpilot.sysid.cli:fit_main"))

    p = sub.add_parser("validate", help="simulate a vehicle's model on the log's doublets",
                       description="Fit percentage and one-step-ahead error on the doublet segments.")
    common(p, "heli")
    p.add_argument("--plots", metavar="DIR", default=None, help="write measured-vs-simulated PNGs here")
    p.add_argument("--wing-outputs", choices=["euler", "rates"], default="euler",
                   help="wing: compare Euler rates (the pem/oe models' outputs) or gyro q p r (arx)")
    p.set_defaults(func=handler("mavpilot.sysid.cli:validate_main"))


def _err(exc):
    from mavpilot.cli import CliError

    return CliError(str(exc))


def _load(args):
    from mavpilot.models import load_vehicle
    from mavpilot.sysid import pipeline
    from mavpilot.sysid.logread import LogError

    vehicle = load_vehicle(args.vehicle)
    try:
        return vehicle, pipeline.load(args.log, vehicle, args.log_rate, args.truth)
    except LogError as exc:
        raise _err(exc) from None


def _print(args, obj, text_lines):
    from mavpilot.sysid.pipeline import finite

    if args.json:
        print(json.dumps(finite(obj), indent=1))
    else:
        print("\n".join(text_lines))


def segments_main(args) -> int:
    from mavpilot.sysid.segments import NoExcitationError, find_segments

    vehicle, data = _load(args)
    try:
        segs = find_segments(data)
    except NoExcitationError as exc:
        raise _err(exc) from None
    rows = [s.as_dict() for s in segs]
    lines = [f"{r['kind']:8s} {r['name']:14s} {r['t0_s']:8.2f} .. {r['t1_s']:8.2f} s  "
             f"amp {r['amplitude']:.3g}  ({r['source']})" for r in rows]
    _print(args, {"log": args.log, "segments": rows}, lines)
    return 0


def fit_main(args) -> int:
    from mavpilot.sysid import pipeline, vehicle_out
    from mavpilot.sysid import wing_oe as wo
    from mavpilot.sysid.arx import ArxError
    from mavpilot.sysid.freqresp import FitError
    from mavpilot.sysid.segments import NoExcitationError

    vehicle, data = _load(args)
    method = args.method or ("freq" if vehicle.kind == "helicopter" else "pem")
    try:
        f0, f1 = (float(x) for x in args.band.split(","))
    except ValueError:
        raise _err(f"--band {args.band!r}: expected F0,F1 in Hz") from None
    try:
        kinds = ("sweep", "doublet") if args.use_doublets and vehicle.kind != "helicopter" else ("sweep",)
        outs = "euler" if method in ("pem", "oe") else "rates"
        sets = pipeline.prepared(data, vehicle, kinds=kinds, wing_outputs=outs)
        info = {"log": str(args.log), "method": method, "segments": len(sets)}
        if vehicle.kind == "helicopter":
            if method != "freq":
                raise _err("helicopter identification uses --method freq (the 11-state model's entries)")
            A, B, report = pipeline.fit_heli(sets, vehicle, f0, f1)
            info["changed"] = report.get("changed", [])
            vehicle_out.write_heli(vehicle, A, B, args.out, info)
        elif method in ("pem", "oe"):
            order = 0 if method == "oe" else (pipeline.WING_NOISE_ORDER if args.noise_order is None
                                              else args.noise_order)
            cr_max = pipeline.WING_CR_MAX_PERCENT if args.cr_max is None else args.cr_max
            names = list(wo.DEFAULT_MODELS) + (["r_dD"] if args.fit_yaw else [])
            models, report = pipeline.fit_wing_oe(sets, vehicle, cr_max_percent=cr_max, noise_order=order,
                                                  names=names)
            info.update(rate_hz=sets[0].rate_hz, noise_order=order,
                        fixed=[k for k, v in report.items() if v["fixed_poles_s"] or v["fixed_zeros_s"]])
            vehicle_out.write_wing(vehicle, models, args.out, info)
        else:
            if method != "arx":
                raise _err("wing identification uses --method pem, oe or arx (the P15035 (7)-(9) structure)")
            _, models, report = pipeline.fit_wing(sets, args.na, args.nb, args.nk, args.rate)
            info.update(na=args.na, nb=args.nb, nk=args.nk, rate_hz=args.rate)
            vehicle_out.write_wing(vehicle, models, args.out, info)
    except (NoExcitationError, FitError, ArxError, ValueError) as exc:
        raise _err(exc) from None
    lines = [f"wrote {args.out} ({method}, {len(sets)} sweep segments)"]
    if vehicle.kind == "helicopter":
        cr = report.get("cr_percent", {})
        lines += [f"  {k:12s} {report['params'][k]:12.5g}  (base {report['base'][k]:.5g}, CR {cr[k]:.1f} %)"
                  for k in report.get("free", [])]
    else:
        lines += [f"  {k}: poles {v['poles']} dc {v['dc_gain']:.4g}"
                  + (f" (fixed poles {v['fixed_poles_s']} rad/s)" if v.get("fixed_poles_s") else "")
                  + (f" (fixed zeros {v['fixed_zeros_s']} rad/s)" if v.get("fixed_zeros_s") else "")
                  for k, v in report.items()]
    _print(args, {"out": args.out, "method": method, "report": report}, lines)
    return 0


def validate_main(args) -> int:
    from mavpilot.sysid import pipeline
    from mavpilot.sysid.segments import NoExcitationError

    vehicle, data = _load(args)
    try:
        wo = args.wing_outputs if vehicle.kind != "helicopter" else "rates"
        res = pipeline.validate(data, vehicle, args.plots, wing_outputs=wo)
    except (NoExcitationError, ValueError) as exc:
        raise _err(exc) from None
    lines = []
    for r in res:
        s = r["segment"]
        fits = ", ".join(f"{k} {v['fit_percent']:.1f} %" for k, v in r["outputs"].items())
        lines.append(f"doublet on {s['name']} at {s['t0_s']:.1f} s: {fits}")
    _print(args, {"vehicle": str(vehicle.path), "validation": res}, lines)
    return 0
