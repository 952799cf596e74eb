#!/usr/bin/env python3
"""Run the whole identification on one log: segments -> fit -> validate -> vehicle file.

Usage::

    python tools/sysid_pipeline.py FLIGHT.tlog --vehicle heli --out heli_id.toml [--plots DIR]
    python tools/sysid_pipeline.py wing.tlog --vehicle elevon --out wing_id.toml --validate-log other.tlog
    python tools/sysid_pipeline.py FLIGHT.tlog --vehicle heli --out heli_id.toml --reference heli
    python tools/sysid_pipeline.py yaw.tlog --vehicle elevon --out wing_id.toml --fit-yaw --reference elevon

The same steps as ``mavpilot sysid segments|fit|validate``; prints one JSON
report (segments, fitted parameters with Cramer-Rao bounds or ARX poles, the
validation fit % on held-out doublets; with ``--reference`` the relative errors
against that vehicle file, :mod:`mavpilot.sysid.compare`: in SITL, the plant's
own parameters). Exit code 2 on a user error.
"""

from __future__ import annotations

import argparse
import json
import sys


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("log")
    p.add_argument("--vehicle", default="heli", help="base vehicle name or .toml")
    p.add_argument("--out", required=True, help="identified vehicle file to write")
    p.add_argument("--validate-log", default=None, help="log with the held-out doublets (default: LOG)")
    p.add_argument("--plots", default=None, metavar="DIR")
    p.add_argument("--log-rate", type=float, default=None, help="default 50 Hz helicopter, 30 Hz wing")
    p.add_argument("--rate", type=float, default=5.0, help="ARX fit rate (wing)")
    p.add_argument("--use-doublets", action="store_true", help="wing: fit on doublets too")
    p.add_argument("--wing-method", choices=["pem", "oe", "arx"], default="pem",
                   help="wing: prediction error (AR noise model) or output error on Euler rates "
                        "(pem, oe) or ARX on gyro rates (arx)")
    p.add_argument("--fit-yaw", action="store_true",
                   help="wing pem/oe: also fit (9) from the yaw rate (a log whose yaw gyro follows it: a real "
                        "wing, or `mavpilot fly --scenario sysid_yaw`)")
    p.add_argument("--reference", default=None, metavar="VEHICLE",
                   help="print the identified models' relative errors against this vehicle file "
                        "(in SITL: the plant's, e.g. heli or elevon)")
    args = p.parse_args(argv)

    from mavpilot.models import VehicleFileError, load_vehicle
    from mavpilot.sysid import compare, pipeline, vehicle_out
    from mavpilot.sysid import wing_oe as wo
    from mavpilot.sysid.segments import find_segments

    try:
        base = load_vehicle(args.vehicle)
        data = pipeline.load(args.log, base, args.log_rate)
        report = {"segments": [s.as_dict() for s in find_segments(data)]}
        kinds = ("sweep", "doublet") if args.use_doublets and base.kind != "helicopter" else ("sweep",)
        outs = "euler" if args.wing_method in ("pem", "oe") else "rates"
        sets = pipeline.prepared(data, base, kinds=kinds, wing_outputs=outs)
        if base.kind == "helicopter":
            A, B, fit = pipeline.fit_heli(sets, base)
            new = vehicle_out.write_heli(base, A, B, args.out, {"log": args.log, "method": "freq"})
        elif args.wing_method in ("pem", "oe"):
            order = pipeline.WING_NOISE_ORDER if args.wing_method == "pem" else 0
            names = list(wo.DEFAULT_MODELS) + (["r_dD"] if args.fit_yaw else [])
            models, fit = pipeline.fit_wing_oe(sets, base, noise_order=order, names=names)
            new = vehicle_out.write_wing(base, models, args.out, {"log": args.log, "method": args.wing_method,
                                                                   "noise_order": order})
        else:
            _, models, fit = pipeline.fit_wing(sets, fit_rate_hz=args.rate)
            new = vehicle_out.write_wing(base, models, args.out, {"log": args.log, "method": "arx"})
        report["fit"] = fit
        vdata = pipeline.load(args.validate_log, new, args.log_rate) if args.validate_log else data
        report["validation"] = pipeline.validate(vdata, new, args.plots, wing_outputs=outs)
        report["out"] = args.out
        if args.reference:
            fitted = list(models) if base.kind != "helicopter" else None  # a model kept from the base is no result
            report["vs_reference"] = compare.reference_errors(new, load_vehicle(args.reference), fitted)
    except (VehicleFileError, ValueError) as exc:  # LogError, NoExcitationError, FitError are ValueErrors
        print(f"sysid_pipeline: error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(pipeline.finite(report), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
