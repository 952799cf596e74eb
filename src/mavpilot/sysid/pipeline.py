"""The sysid steps as functions of (log, vehicle): segments -> fit -> validate -> write.

Helicopter (``kind = "helicopter"``): inputs d_lat d_lon d_col d_ped
(normalised), outputs p q r (rad/s) and w (m/s); frequency-domain fit of
the 11-state model's entries (:mod:`mavpilot.sysid.heli`).
Wing (``kind = "fixed_wing"``): elevons -> dA = (dL + dR)/2, dD = dL - dR in
degrees (``[mixing].elevon_max_deg``), outputs q p r in deg/s, as the P15035
models are identified; MIMO ARX at the fit rate (default 5 Hz, na 3, nb 2, nk 1).

Wing outputs ``"euler"``: theta_dot phi_dot psi_dot from the logged body
rates and attitude, for the output-error fit of (7), (8)
(:mod:`mavpilot.sysid.wing_oe`, :func:`fit_wing_oe`; the default method of
``mavpilot sysid fit`` for a wing, log read at the 30 Hz tick rate).
Wing outputs ``"rates"``: gyro q p r, as on the real wing (the ARX path).
"""

from __future__ import annotations

import math

import numpy as np

from mavpilot.sysid import arx as arx_mod
from mavpilot.sysid import compare
from mavpilot.sysid import segments as sg
from mavpilot.sysid import validate as va
from mavpilot.sysid import wing_oe as wo
from mavpilot.sysid.logread import read_log

HELI_OUT = ("p", "q", "r", "w")
WING_OUT = ("q", "p", "r")
WING_MODELS = (("q_dA", 0, 0), ("p_dD", 1, 1), ("r_dD", 2, 1))  # (name, output, input)
# AR order of the wing fit's noise model at the 30 Hz ticks: 4 whitens the estimator's
# rate error on seeds 1-3 (8 fits the noise no better and moves seed 3's (7) 10 % off)
WING_NOISE_ORDER = 4
#: Cramer-Rao bound (%) above which a real pole counts as not identified (:func:`fit_wing_oe`)
WING_CR_MAX_PERCENT = 10.0
#: A real zero this close (relative) to a real pole makes the pair a near-cancellation
WING_CANCEL_REL = 0.25


def default_log_rate(vehicle) -> float:
    """Resampling rate of the log (Hz): 50 for the helicopter; the wing's inner-loop rate (30 Hz
    ticks: the output-error fit wants the ticks' own grid and the inputs held between them)."""
    if vehicle.kind == "helicopter":
        return 50.0
    return float(vehicle.get("controllers", "pitch", "rate_hz", default=30.0))


def load(log, vehicle, rate_hz: float | None = 50.0, use_truth: bool = False):
    rate_hz = default_log_rate(vehicle) if rate_hz is None else rate_hz
    lo, hi = vehicle.actuator_limits()
    return read_log(log, rate_hz, vehicle.section("actuators")["names"], lo, hi, use_truth=use_truth)


def wing_transform(vehicle):
    emax = float(vehicle.section("mixing")["elevon_max_deg"])

    def tf(u):
        dl, dr = u[:, 0] * emax, u[:, 1] * emax
        return np.column_stack([(dl + dr) / 2.0, dl - dr]), ["dA_deg", "dD_deg"]

    return tf


def wing_axis(u_deg: np.ndarray) -> str:
    """Which wing input a segment excites: ``"dA"``, ``"dD"`` or ``"both"`` (one elevon).

    ``u_deg`` (N, 2) is dA, dD. One elevon gives std(dD) = 2 std(dA); a ``SID_MIX``
    sum or difference makes one of them dominate (the other is the loops' response).
    """
    sa, sd = np.std(u_deg[:, 0]), 0.5 * np.std(u_deg[:, 1])
    return "dA" if sa > 2.0 * sd else "dD" if sd > 2.0 * sa else "both"


def prepared(data, vehicle, kinds=("sweep",), pre_s: float = 2.0, cutoff_hz: float = 10.0,
             wing_outputs: str = "rates"):
    """Preprocessed segments of ``kinds`` (list of SegmentData) for the vehicle's channels.

    ``wing_outputs``: ``"rates"`` (q p r) or ``"euler"`` (Euler rates), degrees (module docstring).
    """
    if wing_outputs not in ("rates", "euler"):
        raise ValueError(f"wing_outputs must be 'rates' or 'euler', got {wing_outputs!r}")
    segs = []
    for s in sg.find_segments(data):
        # one record per excitation: a mixed input (both elevons) shows on two channels at once
        if s.kind in kinds and not any(min(s.i1, o.i1) - max(s.i0, o.i0) > 0.5 * (s.i1 - s.i0) for o in segs):
            segs.append(s)
    if not segs:
        raise sg.NoExcitationError(f"{data.path}: no {' or '.join(kinds)} segment found")
    if vehicle.kind == "helicopter":
        return [sg.prepare(data, s, range(4), HELI_OUT, pre_s, cutoff_hz) for s in segs]
    out = []
    outs = {"rates": WING_OUT, "euler": wo.EULER_OUT}[wing_outputs]
    if wing_outputs == "euler" and "theta_dot" not in data.outputs:
        wo.add_euler_rates(data)
    for s in segs:
        d = sg.prepare(data, s, [0, 1], outs, pre_s, cutoff_hz, input_transform=wing_transform(vehicle))
        d.y = np.degrees(d.y)
        out.append(d)
    return out


def fit_heli(sets, vehicle, f_lo_hz=0.2, f_hi_hz=2.0, axes=None):
    from mavpilot.laws import heli_design as hd
    from mavpilot.sysid import heli as sh

    A, B, si, ii = hd.model(vehicle)
    swept = {s.segment.channel_name for s in sets}
    if axes is None:
        axes = [ax for ax in ("roll", "pitch", "yaw", "heave") if sh.AXES[ax][0] in swept]
    if not axes:
        raise sg.NoExcitationError(f"no sweep on a helicopter channel (found {sorted(swept)})")
    rate = sets[0].rate_hz
    data = [(s.u, s.y) for s in sets]
    if swept >= set(hd.INPUTS):
        res = sh.fit_full(data, rate, A, B, si, ii, axes=tuple(axes), f_lo_hz=f_lo_hz, f_hi_hz=f_hi_hz)
        return res.A, res.B, res.as_dict()
    # not every input excited: one SISO fit per swept axis on its own segment
    fits, report = [], {}
    for s in sets:
        ax = sh.INPUT_AXIS.get(s.segment.channel_name)
        if ax not in axes:
            continue
        k_in, k_out = hd.INPUTS.index(sh.AXES[ax][0]), HELI_OUT.index(sh.AXES[ax][1])
        f = sh.fit_axis(ax, s.u[:, k_in], s.y[:, k_out], rate, A, B, si, ii, f_lo_hz, f_hi_hz)
        fits.append(f)
        report[ax] = f.as_dict()
    A2, B2, changed = sh.apply(fits, A, B, si, ii)
    return A2, B2, {"axes": report, "changed": changed}


def fit_wing(sets, na=3, nb=2, nk=1, fit_rate_hz=5.0, resample="pick"):
    """MIMO ARX of (7)-(9) on ``sets`` (``"rates"`` outputs)."""
    data = [arx_mod.resample(s.u, s.y, s.rate_hz, fit_rate_hz, resample) for s in sets]
    m = arx_mod.fit_arx(data, na, nb, nk, 1.0 / fit_rate_hz, sets[0].input_names, list(WING_OUT))
    models, report = {}, {}
    for name, i, j in WING_MODELS:
        num, den = m.num_den(i, j)
        models[name] = (num, den, m.dt_s)
        report[name] = {"num": num.tolist(), "den": den.tolist(),
                        "poles": [str(np.round(p, 4)) for p in m.poles(i)], "dc_gain": m.dc_gain(i, j),
                        "sigma": float(m.sigma[i])}
    return m, models, report


def fit_wing_oe(sets, vehicle, cr_max_percent: float | None = WING_CR_MAX_PERCENT, fixed_poles=None,
                noise_order: int = WING_NOISE_ORDER, names=None):
    """(7) ``q_dA``, (8) ``p_dD`` by prediction error on Euler-rate sets (``wing_outputs="euler"``).

    ``noise_order`` (default :data:`WING_NOISE_ORDER`, 4): AR order of the noise
    model whitening the residual; 0 is plain output error, which the closed
    loop biases (the estimator's rate and attitude errors are coloured and fed
    back into dA, dD; docs/sysid.md).

    A real pole whose Cramer-Rao bound exceeds ``cr_max_percent`` (default
    :data:`WING_CR_MAX_PERCENT`; None: off) or that has a fitted real zero within
    :data:`WING_CANCEL_REL` of it is taken as not identified by the data:
    it nearly cancels a zero (P15035 (8)'s 0.912 against 0.9044), so the data fix only
    the pair's residue, i.e. the DC gain. The base file's chain zero nearest to it is
    then fixed and the rest refitted, which leaves the pole to the DC gain
    (``report[name]["fixed_zeros_s"]``, ``"refit_reason"``, the free fit in ``"free_fit"``).
    ``fixed_poles`` (name -> continuous poles) fixes poles up front. ``names``: the
    models to fit (default :data:`mavpilot.sysid.wing_oe.DEFAULT_MODELS`, (7) and (8));
    add ``"r_dD"`` for (9) from psi_dot when the log's yaw gyro follows it (a real wing,
    or the SITL plant's ``yaw_model="identified"``; the default plant's yaw is turn
    kinematics, which (9) does not describe: docs/sysid.md). A model not fitted keeps
    the base file's.
    Returns (models, report) as :func:`mavpilot.sysid.wing_oe.fit_models`.
    """
    fixed = dict(fixed_poles or {})
    names = list(wo.DEFAULT_MODELS if names is None else names)
    yaw = "r_dD" in names and "r_dD" not in fixed
    models, report = wo.fit_models(sets, vehicle, fixed_poles=fixed, noise_order=noise_order,
                                   names=[n for n in names if not (yaw and n == "r_dD")])
    refit = {}
    for name, rep in report.items():
        if name in fixed or cr_max_percent is None:
            continue
        why = _unidentified_real_pole(models[name], rep, cr_max_percent)
        z = _base_cancelling_zero(vehicle, name, why[0]) if why is not None else None
        if z is not None:
            refit[name] = ([z], f"{why[1]}: the base file's zero {z:.4g} rad/s fixed")
        elif why is not None:
            rep["not_identified"] = f"{why[1]} (the base file has no zero near it to fix)"
    if refit:
        m2, r2 = wo.fit_models(sets, vehicle, fixed_poles=fixed, fixed_zeros={k: v[0] for k, v in refit.items()},
                               names=list(refit), noise_order=noise_order)
        for name, (_, why) in refit.items():
            r2[name]["refit_reason"] = why
            r2[name]["free_fit"] = {k: report[name][k] for k in ("poles", "poles_s", "dc_gain", "cr_poles_percent")}
            models[name], report[name] = m2[name], r2[name]
    if yaw:
        _fit_yaw(sets, vehicle, models, report, noise_order)
    return models, report


def _fit_yaw(sets, vehicle, models: dict, report: dict, noise_order: int) -> None:
    """(9) ``r_dD`` into ``models``/``report``, the lateral pair fixed at (8)'s when (8) was fitted.

    Roll and yaw share the lateral modes (the paper's (8) and (9) carry the same
    quadratic): the pair is excited far better in roll (its Cramer-Rao bound 2 % vs 5 %
    in yaw, where seeds 4 and 5 put it 16-17 % off), so the yaw fit takes it from there
    and fits its own real pole, numerator and DC gain.
    """
    fixed = {}
    if "p_dD" in models:
        poles = wo.model_poles_s(models["p_dD"])
        pair = poles[np.abs(poles.imag) > 1e-9]
        if pair.size == 2:
            fixed["r_dD"] = list(pair)
    m, r = wo.fit_models(sets, vehicle, fixed_poles=fixed, noise_order=noise_order, names=["r_dD"])
    if "r_dD" in m:
        if fixed:
            r["r_dD"]["fixed_reason"] = "lateral pair from (8) p_dD"
        models["r_dD"], report["r_dD"] = m["r_dD"], r["r_dD"]


def _real(roots: np.ndarray) -> np.ndarray:
    """The real members of ``roots`` (complex array), as floats."""
    return roots[np.abs(roots.imag) < 1e-9].real


def _base_cancelling_zero(vehicle, name: str, pole_s: float) -> float | None:
    """The base file's real chain zero nearest ``pole_s`` if it nearly cancels one of the base's
    real poles (within :data:`WING_CANCEL_REL`), else None: only such a zero is worth fixing."""
    real_z = _real(wo.chain_zeros_s(vehicle, name))
    real_p = _real(wo.model_poles_s(compare.tf_tuple(vehicle, name)))
    if not (real_z.size and real_p.size):
        return None
    z = float(real_z[np.argmin(np.abs(real_z - pole_s))])
    return z if np.min(np.abs(real_p - z) / np.abs(real_p)) < WING_CANCEL_REL else None


def _unidentified_real_pole(model, rep: dict, cr_max_percent: float):
    """(pole rad/s, reason) of the fit's first real pole the data do not place, or None.

    Not placed: its Cramer-Rao bound is above ``cr_max_percent``, or a real zero of the
    fitted model lies within :data:`WING_CANCEL_REL` of it (a near-cancelling pair, whose
    Cramer-Rao bound understates the error: measured 8 % for a pole 29 % off).
    """
    real_z = _real(wo.model_zeros_s(model))
    for p, cr in zip((complex(p) for p in rep["poles_s"]), rep["cr_poles_percent"]):
        if abs(p.imag) > 1e-9:
            continue
        if cr > cr_max_percent:
            return p.real, f"real pole {p.real:.4g} rad/s has a Cramer-Rao bound of {cr:.0f} % (> {cr_max_percent:g} %)"
        near = np.abs(real_z - p.real) / abs(p.real) if real_z.size and p.real != 0 else np.array([np.inf])
        if np.min(near) < WING_CANCEL_REL:
            return p.real, (f"real pole {p.real:.4g} rad/s nearly cancels the zero "
                            f"{real_z[np.argmin(near)]:.4g} rad/s")
    return None


def heli_sim(vehicle, d):
    """Simulated p q r w of the vehicle's model on segment ``d``.

    Run per axis block (roll/pitch with flapping, yaw with the gyro state,
    heave), each driven by the inputs and by the *measured* p q r w of the
    other blocks through the model's coupling terms: the blocks are stable to
    run free, unlike the whole hover model with its unstable phugoid-like
    oscillation; the translational u, v are not in the segment and dropped.
    """
    from mavpilot.laws import heli_design as hd

    A, B, si, ii = hd.model(vehicle)
    dt = 1.0 / d.rate_hz
    out = np.zeros_like(d.y)
    blocks = ((("phi", "theta", "p", "q", "a_s", "b_s"), ("p", "q")), (("r", "r_fb"), ("r",)), (("w",), ("w",)))
    for states, outs in blocks:
        idx = [si[n] for n in states]
        ext = [k for k, n in enumerate(HELI_OUT) if n not in states]
        C = np.zeros((len(outs), len(idx)))
        for r, o in enumerate(outs):
            C[r, states.index(o)] = 1.0
        Bx = np.hstack([B[idx], A[np.ix_(idx, [si[HELI_OUT[k]] for k in ext])]])
        y = va.simulate_ss(A[np.ix_(idx, idx)], Bx, C, np.hstack([d.u, d.y[:, ext]]), dt)
        for r, o in enumerate(outs):
            out[:, HELI_OUT.index(o)] = y[:, r]
    return out


def wing_sim(vehicle, d, fit_rate_hz: float):
    """Free-run and one-step-ahead q p r of the vehicle's (7)-(9) at their rate, on segment ``d``."""
    tf0 = vehicle.tf("q_dA")
    u, y = arx_mod.resample(d.u, d.y, d.rate_hz, 1.0 / tf0.dt_s)
    ysim, yone = np.zeros_like(y), np.zeros_like(y)
    for name, i, j in WING_MODELS:
        tf = vehicle.tf(name)
        ysim[:, i] = va.simulate_tf(tf.num, tf.den, u[:, j])
        num = np.concatenate([np.zeros(len(tf.den) - len(tf.num)), tf.num]) / tf.den[0]
        den = tf.den / tf.den[0]
        n = len(den)
        for k in range(y.shape[0]):  # one step: past measured outputs, past and present inputs
            acc = sum(num[l] * u[k - l, j] for l in range(n) if k - l >= 0)
            acc -= sum(den[l] * y[k - l, i] for l in range(1, n) if k - l >= 0)
            yone[k, i] = acc
    return u, y, ysim, yone, tf0.dt_s


def validate(data, vehicle, plots_dir=None, wing_outputs: str = "rates") -> list[dict]:
    """Fit % and one-step error of ``vehicle`` on every doublet in ``data``."""
    sets = prepared(data, vehicle, kinds=("doublet",), wing_outputs=wing_outputs)
    results = []
    for k, d in enumerate(sets):
        if vehicle.kind == "helicopter":
            ysim = heli_sim(vehicle, d)
            y, u, t, yone = d.y, d.u, d.t_s, None
            names = list(HELI_OUT)
        elif wing_outputs == "euler":
            u, t, yone = d.u, d.t_s, None
            names = [wo.EULER_OUT[c] for c, _, _ in wo.OE_MODELS.values()]
            y = np.column_stack([d.y[:, c] for c, _, _ in wo.OE_MODELS.values()])
            ysim = np.column_stack([wo.rate_response_z(vehicle, n, d.u[:, j], d.rate_hz)
                                    for n, (_, j, _) in wo.OE_MODELS.items()])
        else:
            u, y, ysim, yone, dt = wing_sim(vehicle, d, 5.0)
            t = d.t_s[0] + dt * np.arange(y.shape[0])
            names = list(WING_OUT)
        rep = {"segment": d.segment.as_dict(), "outputs": va.report(names, y, ysim, yone)}
        # the output the excited channel drives (others respond weakly; their fit % means little)
        primary = {"d_lat": "p", "d_lon": "q", "d_ped": "r", "d_col": "w"}.get(d.segment.channel_name)
        if vehicle.kind != "helicopter":
            rep["input_axis"] = wing_axis(d.u)
            primary = "p" if rep["input_axis"] == "dD" else "q"
        if wing_outputs == "euler" and primary == "q":
            primary = "theta_dot"
        if primary in rep["outputs"]:
            rep["primary_output"] = primary
        if plots_dir is not None:
            p = va.plot(f"{plots_dir}/validate_{k}_{d.segment.channel_name}.png", t, u, y, ysim,
                        d.input_names, names, f"doublet on {d.segment.channel_name}: measured (solid) "
                        f"vs {vehicle.name} (dashed)")
            rep["plot"] = str(p)
        results.append(rep)
    return results


def finite(x):
    """JSON-safe copy (NaN/inf -> None, numpy -> python)."""
    if isinstance(x, dict):
        return {str(k): finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return finite(x.tolist())
    return x
