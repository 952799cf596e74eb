"""``mavpilot design elevon``: the P15035 paper's derived models, loops and modes.

From the identified models (7)-(9), the rate-to-angle maps, (19), (30) and the
designed controllers (16), (21), (23), (28), (31) in the vehicle file, derive
every transfer function the paper prints in Section V, the closed altitude
loop, and the longitudinal and lateral modes. Conversions are zero-order
hold (:mod:`mavpilot.control.transfer`). What each equation is:

====== ==========================================================================
eq10   theta/dA, 5 Hz: (7) x theta/q
eq11   (10) in continuous time (ZOH d2c)
eq15   (10) resampled to 30 Hz (ZOH): the inner pitch plant
eq17   closed inner pitch loop theta/theta_d, 30 Hz, C_theta (16)
eq18   (17) resampled to 5 Hz: what the airspeed loop sees
eq20   v/theta_d, 5 Hz: (18) x (19), the open airspeed plant
eq22   phi/dD, 30 Hz: (12) = (8) x phi/p resampled (``eq22_reduced``: the
       printed third-order form, nearest pole/zero pair cancelled)
eq24   closed roll loop phi/phi_d, 30 Hz, C_phi (23) on (22)
eq25   (24) resampled to 5 Hz
eq26   psi/phi = (13)/(12), common factors cancelled
eq27   h/phi_d, 5 Hz: (25) x (26), the open heading plant
eq29   closed heading loop h/h_d, 5 Hz, C_h (28) on (27), Table II sign
====== ==========================================================================

plus ``airspeed_closed`` (C_v (21) on (20), Fig. 7), ``airspeed_closed_field``
(Table II field C_theta and C_v on the same models), ``altitude_closed`` and
``altitude_closed_field`` (C_a (31), k_a = 40 and the field 8.55, on (30)),
and ``modes``. ``PRINTED`` holds the paper's printed factored forms, shown
beside each result; docs/elevon-design.md discusses the differences.
"""

from __future__ import annotations

import argparse
import json
import sys

import control
import numpy as np

from mavpilot.control.transfer import (cancel_pairs, cascade, close_unity, d2c_zoh, modes,
                                       num_den, resample_zoh, zpk)
from mavpilot.models import VehicleConfig, load_vehicle

_T30 = 1.0 / 30.0

#: The paper's printed results: gain, numerator and denominator factors, dt (None: s).
PRINTED: dict[str, tuple[float, list, list, float | None]] = {
    "eq10": (-0.0164, [[1, 0], [1, 0], [1, 0.110]], [[1, -0.912], [1, -0.990], [1, 0.227, 0.376]], 0.2),
    "eq11": (-0.034963, [[1, 7.15], [1, 11.88, 99.24]], [[1, 0.463], [1, 0.0538], [1, 4.887, 83.12]], None),
    "eq15": (-0.001434, [[1, -0.7867], [1, -1.581, 0.67167]],
             [[1, -0.9847], [1, -0.9982], [1, -1.765, 0.8498]], _T30),
    "eq17": (0.0013225, [[1, -0.7867], [1, -1.581, 0.6716]], [[1, -1], [1, -0.983], [1, -1.766, 0.8504]], _T30),
    "eq18": (0.015128, [[1, 0.1257], [1, -0.0175, 0.001701]], [[1, -1], [1, -0.9022], [1, 0.2256, 0.3782]], 0.2),
    "eq20": (-0.0013615, [[1, 0], [1, 0.1257], [1, -0.0175, 0.001701]],
             [[1, -1], [1, -0.92], [1, -0.9022], [1, 0.2256, 0.3782]], 0.2),
    "eq22": (0.018139, [[1, -1.417, 0.5131]], [[1, -1], [1, -1.694, 0.7243]], _T30),
    "eq24": (0.01179, [[1, -1.417, 0.5131]], [[1, -0.9541], [1, -1.728, 0.7528]], _T30),
    "eq25": (0.11272, [[1, 0.02879], [1, -0.02136]], [[1, -0.7522], [1, -0.7188, 0.1789]], 0.2),
    "eq26": (-0.31751, [[1, -1.25]], [[1, -0.9044]], 0.2),
    "eq27": (-0.035791, [[1, -1.25], [1, 0.02879], [1, -0.02136]],
             [[1, -0.9044], [1, -0.7522], [1, -0.7188, 0.1789]], 0.2),
    "eq29": (-0.0213, [[1, 0], [1, -1.25]], [[1, -0.2632], [1, -1.096, 0.3882]], 0.2),
}

#: Printed modes: (wn rad/s, zeta) or time constant.
PRINTED_MODES = {"short_period": (9.12, 0.268), "dutch_roll": (5.68, 0.85),
                 "phugoid_tau_s": (18.58, 2.16), "spiral_tau_s": 1 / 0.0095,
                 "roll_subsidence_tau_s": 1 / 0.4633}


def _roots(factors: list) -> np.ndarray:
    out = [np.roots(np.asarray(f, float)) for f in factors]
    return np.concatenate(out) if out else np.zeros(0)


def derive(vehicle: VehicleConfig) -> dict[str, control.TransferFunction]:
    """Every derived transfer function, by JSON key (python-control objects)."""
    tf = lambda name: vehicle.tf(name).as_control()  # noqa: E731
    ctl = lambda loop, gs="designed": vehicle.controller(loop, gs).as_control()  # noqa: E731
    out: dict[str, control.TransferFunction] = {}
    out["eq10"] = cascade(tf("q_dA"), tf("theta_q"))
    out["eq11"] = d2c_zoh(out["eq10"])
    out["eq15"] = resample_zoh(out["eq10"], _T30)
    out["eq17"] = close_unity(cascade(ctl("pitch"), out["eq15"]))
    out["eq18"] = resample_zoh(out["eq17"], 0.2)
    out["eq20"] = cascade(out["eq18"], tf("v_theta"))
    g12 = cascade(tf("p_dD"), tf("phi_p"))
    g13 = cascade(tf("r_dD"), tf("psi_r"))
    out["eq22"] = resample_zoh(g12, _T30)
    out["eq22_reduced"] = cancel_pairs(out["eq22"], 5e-3)
    out["eq24"] = close_unity(cascade(ctl("roll"), out["eq22"]))
    out["eq25"] = resample_zoh(out["eq24"], 0.2)
    out["eq26"] = cancel_pairs(g13 / g12, 1e-3)
    out["eq27"] = cascade(out["eq25"], out["eq26"])
    out["eq29"] = close_unity(cascade(ctl("heading"), out["eq27"]))
    out["airspeed_closed"] = close_unity(cascade(ctl("airspeed"), out["eq20"]))
    # Table II field set on the same models: field C_theta inner loop, field C_v outer.
    inner_f = resample_zoh(close_unity(cascade(ctl("pitch", "field"), out["eq15"])), 0.2)
    out["airspeed_closed_field"] = close_unity(cascade(ctl("airspeed", "field"), inner_f, tf("v_theta")))
    out["altitude_closed"] = close_unity(cascade(ctl("altitude"), tf("alt_throttle")))
    out["altitude_closed_field"] = close_unity(cascade(ctl("altitude", "field"), tf("alt_throttle")))
    out["_eq12"] = g12
    return out


def _cplx(values) -> list[list[float]]:
    return [[float(np.real(v)), float(np.imag(v))] for v in values]


def summary(sys) -> dict:
    """JSON-able ``gain, zeros, poles, num, den, dt`` (+ DC gain, stability) of one system."""
    z = zpk(sys)
    num, den = num_den(sys)
    dt = z.dt_s
    stable = bool(np.all(np.abs(z.poles) < 1.0)) if dt else bool(np.all(np.real(z.poles) < 0))
    try:
        dc = float(np.real(control.dcgain(sys)))
    except (ValueError, ZeroDivisionError):
        dc = float("inf")
    return {"gain": z.gain, "zeros": _cplx(z.zeros), "poles": _cplx(z.poles),
            "num": num.tolist(), "den": den.tolist(), "dt": dt,
            "dc_gain": dc if np.isfinite(dc) else None, "stable": stable}


def _printed_summary(key: str) -> dict:
    gain, num, den, dt = PRINTED[key]
    return {"gain": gain, "zeros": _cplx(_roots(num)), "poles": _cplx(_roots(den)), "dt": dt}


def mode_table(derived: dict) -> dict:
    """Longitudinal modes from (11), lateral from (12) in continuous time."""
    lon = modes(derived["eq11"])
    lat = modes(d2c_zoh(derived["_eq12"]))
    real_lon = sorted((m for m in lon if m["kind"] == "real"), key=lambda m: m["wn_rad_s"])
    cx_lon = [m for m in lon if m["kind"] == "complex"]
    real_lat = sorted((m for m in lat if m["kind"] == "real"), key=lambda m: m["wn_rad_s"])
    cx_lat = [m for m in lat if m["kind"] == "complex"]
    if len(cx_lon) != 1 or len(real_lon) != 2 or len(cx_lat) != 1 or len(real_lat) != 2:
        raise ValueError("identified models do not have the paper's mode structure "
                         "(one complex pair and two real poles each)")

    def clean(m: dict) -> dict:
        return {"wn_rad_s": m["wn_rad_s"], "zeta": m["zeta"], "tau_s": m["tau_s"],
                "poles": _cplx(m["poles"])}

    p1, p2 = (abs(m["poles"][0].real) for m in real_lon)
    wn_ph = float(np.sqrt(p1 * p2))
    return {
        "short_period": clean(cx_lon[0]),
        "phugoid": {"wn_rad_s": wn_ph, "zeta": float((p1 + p2) / (2 * wn_ph)),
                    "tau_s": [1 / p1, 1 / p2], "overdamped": True,
                    "poles": _cplx([-p1, -p2])},
        "dutch_roll": clean(cx_lat[0]),
        "spiral": clean(real_lat[0]),
        "roll_subsidence": clean(real_lat[1]),
        "printed": PRINTED_MODES,
    }


def report(vehicle: VehicleConfig) -> dict:
    """The whole design as one JSON-able dict (keys eq10 ... and modes)."""
    derived = derive(vehicle)
    out: dict = {}
    for key, tf_sys in derived.items():
        if key.startswith("_"):
            continue
        entry = summary(tf_sys)
        if key in PRINTED:
            entry["printed"] = _printed_summary(key)
        out[key] = entry
    out["modes"] = mode_table(derived)
    return out


def _fmt_roots(roots: list[list[float]]) -> str:
    return ", ".join(f"{r:.5g}{i:+.4g}j" if abs(i) > 1e-9 else f"{r:.5g}" for r, i in roots) or "-"


def _print_text(rep: dict, file=sys.stdout) -> None:
    for key, e in rep.items():
        if key == "modes":
            continue
        dom = "s" if e["dt"] is None else f"z, {1 / e['dt']:.0f} Hz"
        print(f"{key} ({dom}){'' if e['stable'] else '  UNSTABLE'}", file=file)
        print(f"  gain {e['gain']:.6g}  zeros {_fmt_roots(e['zeros'])}", file=file)
        print(f"  poles {_fmt_roots(e['poles'])}", file=file)
        if "printed" in e:
            p = e["printed"]
            print(f"  printed: gain {p['gain']:.6g}  zeros {_fmt_roots(p['zeros'])}  "
                  f"poles {_fmt_roots(p['poles'])}", file=file)
    m = rep["modes"]
    print("modes", file=file)
    for name in ("short_period", "dutch_roll"):
        print(f"  {name}: wn {m[name]['wn_rad_s']:.4g} rad/s, zeta {m[name]['zeta']:.4g}", file=file)
    print(f"  phugoid (overdamped): tau {m['phugoid']['tau_s'][0]:.4g} s, {m['phugoid']['tau_s'][1]:.4g} s",
          file=file)
    for name in ("spiral", "roll_subsidence"):
        print(f"  {name}: tau {m[name]['tau_s']:.4g} s", file=file)


def main(args: argparse.Namespace) -> int:
    """Entry point of ``mavpilot design elevon [--vehicle V] [--json] [--plots DIR]``."""
    vehicle = load_vehicle(getattr(args, "vehicle", None) or "elevon")
    if vehicle.kind != "fixed_wing":
        from mavpilot.cli import CliError

        raise CliError(f"design elevon needs a fixed-wing vehicle file, {vehicle.path} is a {vehicle.kind}")
    rep = report(vehicle)
    if getattr(args, "plots", None):
        from mavpilot.design.elevon_plots import write_plots

        written = write_plots(vehicle, derive(vehicle), args.plots)
        if not args.json:
            print(f"wrote {len(written)} figures to {args.plots}")
    if args.json:
        json.dump(rep, sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        _print_text(rep)
    return 0
