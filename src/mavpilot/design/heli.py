"""``mavpilot design heli``: gains, poles and margins of both helicopter laws.

The laws are built from the vehicle file's defaults and their own design
results are read back (no design maths is repeated here). What this module
adds is the analysis: the linear interconnection of each law with the full
11-state plant plus heading and NED-position kinematics (hover, yaw 0),
discretised at the law rate, giving closed-loop poles, loop-at-each-input
margins (:func:`mavpilot.control.statespace.input_margins`) and position
step responses.
"""

from __future__ import annotations

import json
from pathlib import Path

import control
import numpy as np

from mavpilot.control import statespace as ss
from mavpilot.laws import heli_design as hd
from mavpilot.laws.heli_cascaded import CascadedLaw
from mavpilot.laws.heli_lqg import LqgLaw
from mavpilot.models import load_vehicle
from mavpilot.params import ParamStore


def _plant(vehicle, dt):
    """Discrete plant X = [11 states, psi, n, e, d] (hover, yaw 0) and state index."""
    A, B, si, _ = hd.model(vehicle)
    Aa = np.zeros((15, 15))
    Aa[:11, :11] = A
    Aa[11, si["r"]] = 1.0
    for k, n in enumerate(("u", "v", "w")):
        Aa[12 + k, si[n]] = 1.0
    Ba = np.vstack([B, np.zeros((4, 4))])
    Pd, Gd = ss.discretize(Aa, Ba, dt)
    return Pd, Gd, si


def _close(Pd, Gd, Ac, Bc, Cc, Dc, Ec, Rc, Rd, dt):
    """Closed loop of plant and controller ``u = Cc c + Dc X + Rd sp``,
    ``c+ = Ac c + Bc X + Ec u + Rc sp``; returns (closed ss sp->pos, controller ss)."""
    Ak, Bk = Ac + Ec @ Cc, Bc + Ec @ Dc
    n, m = Pd.shape[0], Ak.shape[0]
    Acl = np.block([[Pd + Gd @ Dc, Gd @ Cc], [Bk, Ak]])
    Bcl = np.vstack([Gd @ Rd, Rc + Ec @ Rd])
    Ccl = np.hstack([np.eye(n)[12:15], np.zeros((3, m))])
    return control.ss(Acl, Bcl, Ccl, 0, dt), control.ss(Ak, Bk, Cc, Dc, dt)


def cascaded_analysis(law: CascadedLaw):
    Pd, Gd, si = _plant(law.vehicle, law.dt_s)
    dt, o = law.dt_s, law.outer
    F, G = law.attitude.F, law.attitude.G
    kv, kvz = law.kv_xy, law.kv_z
    kp = law.yaw_gains[0]
    # yaw observer z (r_fb, plus the disturbance d when the DOB is on): pedal Cz (z + L r)
    Az, Bzm, Bzu, Ly, Cz = law.yaw.matrices()
    ny = Az.shape[0]
    # c = [I_n, I_e, I_d, z_yaw]; references from vref = Kp (sp - pos) + I
    Kp, Ki = np.diag([o.kp_xy, o.kp_xy, o.kp_z]), np.diag([o.ki_xy, o.ki_xy, o.ki_z])
    Vx = np.zeros((3, 15))  # vref = Vx X + Vc c + Vs sp
    Vx[:, 12:15] = -Kp
    Vc, Vs = np.hstack([np.eye(3), np.zeros((3, ny))]), Kp
    # attitude refs and collective from body-velocity error (yaw 0, level)
    E = np.zeros((3, 15))
    for k, n in enumerate(("u", "v", "w")):
        E[k, si[n]] = 1.0
    S = np.array([[0, kv, 0], [-kv, 0, 0], [0, 0, -kvz]])  # rows phi_ref, theta_ref, d_col
    Dc, Cc, Rd = np.zeros((4, 15)), np.zeros((4, 3 + ny)), np.zeros((4, 3))
    att = [si["phi"], si["theta"], si["p"], si["q"]]
    Dc[:2, att] = F
    ref_x, ref_c, ref_s = S @ (E - Vx), -S @ Vc, -S @ Vs
    Dc[:2] += G @ ref_x[:2]
    Cc[:2] += G @ ref_c[:2]
    Rd[:2] += G @ ref_s[:2]
    Dc[2], Cc[2], Rd[2] = ref_x[2], ref_c[2], ref_s[2]
    Dc[3, 11], Dc[3, si["r"]] = kp, law.yaw_gains[1] + Cz @ Ly
    Cc[3, 3:] = Cz
    Ac = np.eye(3 + ny)
    Ac[3:, 3:] = Az
    Bc = np.zeros((3 + ny, 15))
    Bc[:3, 12:15] = -dt * Ki
    Bc[3:, si["r"]] = Bzm
    Ec = np.zeros((3 + ny, 4))
    Ec[3:, 3] = Bzu
    Rc = np.vstack([dt * Ki, np.zeros((ny, 3))])
    return _close(Pd, Gd, Ac, Bc, Cc, Dc, Ec, Rc, Rd, dt)


def lqg_analysis(law: LqgLaw):
    Pd, Gd, si = _plant(law.vehicle, law.dt_s)
    dt, o, rt = law.dt_s, law.outer, law.main
    meas = np.zeros((len(rt.meas_names), 15))
    for j, n in enumerate(rt.meas_names):
        meas[j, si[n]] = 1.0
    Kp, Ki = np.diag([o.kp_xy, o.kp_xy, o.kp_z]), np.diag([o.ki_xy, o.ki_xy, o.ki_z])
    nz = rt.z.size
    # c = [z (observer), I (3)]; ref = [vref (3), r_ref]
    Rx = np.zeros((4, 15))
    Rx[:3, 12:15] = -Kp
    Rx[3, 11] = -law.yaw_kp
    Rcm = np.zeros((4, nz + 3))
    Rcm[:3, nz:] = np.eye(3)
    Rs = np.vstack([Kp, np.zeros((1, 3))])
    Dc = rt.Km @ meas + rt.G @ Rx
    Cc = np.hstack([rt.Fz, np.zeros((4, 3))]) + rt.G @ Rcm
    Rd = rt.G @ Rs
    Ac = np.block([[rt.Az, np.zeros((nz, 3))], [np.zeros((3, nz)), np.eye(3)]])
    Bc = np.vstack([rt.Bzm @ meas, np.hstack([np.zeros((3, 12)), -dt * Ki])])
    Ec = np.vstack([rt.Bzu, np.zeros((3, 4))])
    Rc = np.vstack([np.zeros((nz, 3)), dt * Ki])
    return _close(Pd, Gd, Ac, Bc, Cc, Dc, Ec, Rc, Rd, dt)


def _margins(law, closed_ctrl):
    Pd, Gd, _ = _plant(law.vehicle, law.dt_s)
    plant = control.ss(Pd, Gd, np.eye(15), 0, law.dt_s)
    names = ("d_lat", "d_lon", "d_col", "d_ped")
    return {n: m for n, m in zip(names, ss.input_margins(plant, closed_ctrl))}


def report(vehicle) -> dict:
    """Every number ``mavpilot design heli`` prints, as plain JSON-able data."""
    A, B, si, _ = hd.model(vehicle)
    ps = ParamStore()
    ps.declare(CascadedLaw.param_defs(vehicle))
    ps.declare(LqgLaw.param_defs(vehicle))
    cas, lqg = CascadedLaw(vehicle, ps), LqgLaw(vehicle, ps)
    c = vehicle.section("laws", "cascaded")
    seed_pair = [-4.7765 + 1.5482j, -4.7765 - 1.5482j]
    Ay, By = hd.yaw_subsystem(A, B, si, {"d_ped": 3})
    seed_k = np.array([[-0.4, -0.1, 0.0]])
    placed = hd.design_yaw(A, B, si, {"d_ped": 3}, seed_pair + [c["yaw_pole3"]])
    cl_c, k_c = cascaded_analysis(cas)
    cl_l, k_l = lqg_analysis(lqg)
    cx = lambda z: [[float(v.real), float(v.imag)] for v in np.atleast_1d(z)]  # noqa: E731
    return {
        "vehicle": vehicle.name,
        "open_loop_modes": ss.modes(np.linalg.eigvals(A)),
        "cascaded": {
            "rate_hz": cas.base_rate_hz,
            "reduced_model": {"A": cas.attitude.Ar.tolist(), "B": cas.attitude.Br.tolist(),
                              "states": ["phi", "theta", "p", "q"], "inputs": ["d_lat", "d_lon"]},
            "attitude_F": cas.attitude.F.tolist(), "attitude_G": cas.attitude.G.tolist(),
            "attitude_poles_reduced": ss.modes(cas.attitude.poles_z, cas.dt_s),
            "yaw": {"seed_gains": [-0.4, -0.1],
                    "seed_gains_poles": cx(np.linalg.eigvals(Ay + By @ seed_k)),
                    "placed_gains_psi_r_rfb": placed.tolist(),
                    "file_gains": list(cas.yaw_gains),
                    "file_gains_poles": cx(np.linalg.eigvals(Ay + By @ np.atleast_2d(cas.yaw_gains))),
                    "gyro_observer_L": cas.yaw.L[0],
                    "disturbance_observer": {
                        "addition": "pedal cancels d_hat/Nped; placed poles unchanged",
                        "pole_s": cas.params["HCAS_YAW_DOB"],
                        "observer_poles": cx(np.log(np.linalg.eigvals(cas.yaw.matrices()[0])
                                                    .astype(complex)) / cas.dt_s)}},
            "outer": {"kv_xy": cas.kv_xy, "kv_z": cas.kv_z, "kp_xy": cas.outer.kp_xy,
                      "kp_z": cas.outer.kp_z, "ki_xy": cas.outer.ki_xy, "ki_z": cas.outer.ki_z},
            "closed_loop_full_plant": ss.modes(np.linalg.eigvals(cl_c.A), cas.dt_s),
            "margins": _margins(cas, k_c),
        },
        "lqg": {
            "rate_hz": lqg.base_rate_hz,
            "F": lqg.main.design.F.tolist(), "G": lqg.main.design.G.tolist(),
            "observer_L": lqg.main.L.tolist(),
            "observer_poles": ss.modes(lqg.main.design.observer.poles, lqg.dt_s),
            "lqr_poles": ss.modes(lqg.main.design.poles_z, lqg.dt_s),
            "fallback_attitude_F": lqg.fb_attitude.F.tolist(),
            "fallback_attitude_G": lqg.fb_attitude.G.tolist(),
            "closed_loop_full_plant": ss.modes(np.linalg.eigvals(cl_l.A), lqg.dt_s),
            "margins": _margins(lqg, k_l),
        },
        "_systems": {"cascaded": cl_c, "lqg": cl_l},
    }


def _text(rep: dict) -> str:
    f = lambda m: f"{m['re']:9.3f} {m['im']:+9.3f}j  wn {m['wn_rad_s']:7.3f}  zeta {m['zeta']:6.3f}"  # noqa: E731
    L = [f"Helicopter design report: vehicle {rep['vehicle']}", "", "Open-loop modes:"]
    L += ["  " + f(m) for m in rep["open_loop_modes"]]
    for law in ("cascaded", "lqg"):
        r = rep[law]
        L += ["", f"== {law} law at {r['rate_hz']:g} Hz =="]
        if law == "cascaded":
            L += [f"  attitude F [phi theta p q] = {np.round(r['attitude_F'], 4).tolist()}",
                  f"  tracking G = {np.round(r['attitude_G'], 4).tolist()}",
                  f"  yaw: seed gains {r['yaw']['seed_gains']} give poles "
                  f"{np.round(r['yaw']['seed_gains_poles'], 3).tolist()}",
                  f"  yaw: placed [k_psi k_r k_fb] = {np.round(r['yaw']['placed_gains_psi_r_rfb'], 5).tolist()}, "
                  f"file gains give {np.round(r['yaw']['file_gains_poles'], 3).tolist()}",
                  f"  yaw (addition): disturbance observer pole {r['yaw']['disturbance_observer']['pole_s']} "
                  f"1/s; observer poles {np.round(r['yaw']['disturbance_observer']['observer_poles'], 3).tolist()}",
                  f"  outer: {r['outer']}"]
        else:
            L += [f"  LQR F (4x11) =\n{np.array2string(np.array(r['F']), precision=3)}",
                  f"  tracking G [u v w r] =\n{np.array2string(np.array(r['G']), precision=3)}",
                  f"  observer L [a_s b_s r_fb] x [measured] =\n{np.array2string(np.array(r['observer_L']), precision=4)}"]
        L += ["  closed-loop poles, full 11-state plant + kinematics (s-plane):"]
        L += ["    " + f(m) for m in r["closed_loop_full_plant"]]
        L += ["  margins, loop broken at each input:"]
        for n, m in r["margins"].items():
            L.append(f"    {n:6s} gain margin x{m['gm_low']:.3f} .. x{m['gm']:.3f}  "
                     f"pm {m['pm_deg']:6.2f} deg  sm {m['sm']:.3f}")
    return "\n".join(L)


def _plots(rep: dict, out: Path) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    files = []
    for law, sys in rep["_systems"].items():
        t = np.arange(0, 20.0, sys.dt)
        resp = control.step_response(sys, t)
        fig, ax = plt.subplots(3, 1, sharex=True, figsize=(7, 6))
        for i, n in enumerate("NED"):
            ax[i].plot(resp.time, resp.outputs[i, 0], label=f"{n} response")
            ax[i].set_ylabel(f"{n} (m)")
        ax[0].set_title(f"{law}: 1 m north position step, full linear plant")
        ax[-1].set_xlabel("time (s)")
        files.append(out / f"heli_{law}_step_north.png")
        fig.savefig(files[-1], dpi=100)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(6, 5))
        for key, mk in (("closed_loop_full_plant", "x"),):
            s = np.array([[m["re"], m["im"]] for m in rep[law][key]])
            ax.plot(s[:, 0], s[:, 1], mk, label="closed loop")
        s = np.array([[m["re"], m["im"]] for m in rep["open_loop_modes"]])
        ax.plot(s[:, 0], s[:, 1], "o", mfc="none", label="open loop")
        ax.axvline(0, color="k", lw=0.5)
        ax.set_xlabel("Re (1/s)")
        ax.set_ylabel("Im (rad/s)")
        ax.set_title(f"{law}: pole map")
        ax.legend()
        files.append(out / f"heli_{law}_poles.png")
        fig.savefig(files[-1], dpi=100)
        plt.close(fig)
    return files


def main(args) -> int:
    """Entry point of ``mavpilot design heli [--vehicle] [--json] [--plots DIR]``."""
    vehicle = load_vehicle(getattr(args, "vehicle", "heli") or "heli")
    if vehicle.kind != "helicopter":
        from mavpilot.cli import CliError
        raise CliError(f"vehicle {vehicle.name!r} is a {vehicle.kind}, not a helicopter")
    rep = report(vehicle)
    files = _plots(rep, Path(args.plots)) if getattr(args, "plots", None) else []
    systems = rep.pop("_systems")
    del systems
    if getattr(args, "json", False):
        rep["plots"] = [str(p) for p in files]
        print(json.dumps(rep))
    else:
        print(_text(rep))
        for p in files:
            print(f"wrote {p}")
    return 0
