"""Wing (7), (8) from Euler rates by output error (:mod:`mavpilot.sysid.output_error`).

Why Euler rates and not the gyro's q, p: the SITL plant (and the P15035
identification) realises theta = theta_q * (7) dA and phi = phi_p * (8) dD,
so the sensed angle rates are the derivatives of those chains; (7)/(8)'s own
"q", "p" are internal to the chain. The rate-to-angle maps
``k z / (z - z_m)`` of the vehicle file are known (the paper's), so their
pole ``s_m = ln(z_m) / T`` is fixed in the continuous chain, the rest is
fitted, and the 5 Hz (7)/(8) follow by ZOH discretisation of the chain and
division by the map (the map's pole cancels exactly).

Inputs dA = (dL + dR)/2 and dD = dL - dR in degrees, outputs theta_dot,
phi_dot, psi_dot in deg/s (Euler rates from the logged gyro and the
estimator's attitude, :func:`add_euler_rates`). The raw gyro, not the
estimator's bias-corrected rates: the bias estimate integrates the attitude
error, so it wanders with the manoeuvre and bends the low-frequency response
((8)'s DC gain +11..+18 % with them, within 1 % with the gyro; docs/sysid.md);
a constant gyro bias is absorbed by the per-record offset.
"""

from __future__ import annotations

import numpy as np

from mavpilot.sysid import output_error as oe

EULER_OUT = ("theta_dot", "phi_dot", "psi_dot")
# model name -> (output column in EULER_OUT, input column (dA 0, dD 1), rate-to-angle map)
OE_MODELS = {"q_dA": (0, 0, "theta_q"), "p_dD": (1, 1, "phi_p"), "r_dD": (2, 1, "psi_r")}
#: Fitted unless asked otherwise: (9) only when the log's yaw gyro follows it (a real wing, or
#: the SITL plant's yaw_model "identified"); the default plant's yaw is turn kinematics.
DEFAULT_MODELS = ("q_dA", "p_dD")


def add_euler_rates(data):
    """Add ``theta_dot phi_dot psi_dot`` (rad/s) to ``data.outputs`` from the body rates and phi, theta;
    returns data.

    The body rates are the raw gyro (``gyro_p gyro_q gyro_r``, the flight log's HIGHRES_IMU)
    when the log has it, else the estimator's ``p q r``; a truth read (``use_truth``) uses truth's.
    """
    o = data.outputs
    gyro = [o.get(k) for k in ("gyro_p", "gyro_q", "gyro_r")]
    use_gyro = not data.meta.get("truth") and all(g is not None and np.all(np.isfinite(g)) for g in gyro)
    p, q, r = gyro if use_gyro else (o["p"], o["q"], o["r"])
    data.meta["euler_rates_from"] = "gyro" if use_gyro else ("truth" if data.meta.get("truth") else "estimator")
    ph_d, th_d, ps_d = oe.euler_rates(p, q, r, o["phi"], o["theta"])
    o["theta_dot"], o["phi_dot"], o["psi_dot"] = th_d, ph_d, ps_d
    return data


def angle_map(vehicle, name: str) -> tuple[float, float, float]:
    """(gain k, pole z_m, dt_s) of ``[models.<name>] = k z / (z - z_m)``; ValueError otherwise."""
    tf = vehicle.tf(name)
    num = np.trim_zeros(np.asarray(tf.num, float), "f")
    den = np.asarray(tf.den, float)
    if tf.dt_s is None or len(den) != 2 or len(num) != 2 or abs(num[1]) > 1e-12 * abs(num[0]):
        raise ValueError(f"{vehicle.path}: [models.{name}] must be k z / (z - a) at a fixed dt")
    zm = -den[1] / den[0]
    if not 0.0 < zm < 1.0:
        raise ValueError(f"{vehicle.path}: [models.{name}] pole {zm} must be in (0, 1)")
    return float(num[0] / den[0]), float(zm), float(tf.dt_s)


def to_discrete(fit: oe.OeFit, k_map: float, z_map: float, dt_s: float):
    """(num, den, dropped) of the rate model (7)/(8) at ``dt_s`` from a fitted continuous angle chain.

    The ZOH chain is ``(b0 z^3 + b1 z^2 + b2 z + b3) / ((z - z_m) D(z))``; divided by
    ``k z / (z - z_m)`` it is ``(b0 z^2 + b1 z + b2 + b3/z) / (k D(z))``. ``b3`` is zero
    for the paper's structure (a z factor in the chain's numerator); the fitted one is
    small and is folded into ``b2`` (``b3/z ~ b3`` at low frequency), which keeps the DC
    gain exact: dropping it moved (8)'s DC gain, which rests on a near-cancelling
    pole/zero pair, by up to 16 %. ``dropped`` is its size relative to ``sum |b|``.
    """
    numz, denz = fit.discrete(dt_s)
    denz = denz / denz[0]
    numz = numz / denz[0]
    d3, rem = np.polydiv(denz, [1.0, -z_map])
    if np.max(np.abs(rem)) > 1e-6:
        raise ValueError(f"the fitted chain has no pole at the map's z = {z_map} (remainder {rem})")
    b = np.concatenate([np.zeros(4 - len(numz)), numz]) if len(numz) < 4 else numz[-4:]
    dropped = float(abs(b[3]) / max(np.sum(np.abs(b)), 1e-300))
    return np.array([b[0], b[1], b[2] + b[3]]) / k_map, d3, dropped


def fit_models(sets, vehicle, fixed_poles=None, start_poles=None, names=None,
               noise_order: int = 0, fixed_zeros=None) -> tuple[dict, dict]:
    """(models, report) of (7) ``q_dA``, (8) ``p_dD`` (and (9) ``r_dD``) from prepared Euler-rate segments.

    Parameters
    ----------
    sets : list of SegmentData
        From ``pipeline.prepared(..., wing_outputs="euler")`` (u: dA, dD deg; y: EULER_OUT deg/s).
    vehicle : VehicleConfig
        The base wing file (rate-to-angle maps; also the start when ``start_poles`` is None
        is a generic one, not the base model).
    fixed_poles : dict, optional
        Model name -> continuous poles (rad/s) held fixed besides the map's, e.g.
        ``{"p_dD": [-0.4606]}`` for (8)'s real pole.
    start_poles : dict, optional
        Model name -> starting free poles (rad/s).
    fixed_zeros : dict, optional
        Model name -> continuous zeros (rad/s) of the angle chain held fixed, e.g.
        ``{"p_dD": [-0.5024]}`` for (8)'s slow zero (see :func:`chain_zeros_s`).
    names : sequence of str, optional
        Models to fit (default :data:`DEFAULT_MODELS`; ``"r_dD"`` adds (9) from psi_dot).
    noise_order : int
        AR noise-model order of :func:`mavpilot.sysid.output_error.fit_rate_oe`
        (0: output error; the pipeline's wing default is 4, a prediction-error fit).

    Returns
    -------
    models : dict name -> (num, den, dt_s) in z, for :func:`mavpilot.sysid.vehicle_out.write_wing`.
    report : dict name -> poles (z and s), DC gain of the rate model, Cramer-Rao bounds, sigma.
    """
    fixed_poles, start_poles = dict(fixed_poles or {}), dict(start_poles or {})
    fixed_zeros = dict(fixed_zeros or {})
    names = list(DEFAULT_MODELS) if names is None else list(names)
    unknown = (set(fixed_poles) | set(start_poles) | set(fixed_zeros) | set(names)) - set(OE_MODELS)
    if unknown:
        raise ValueError(f"unknown wing model(s) {sorted(unknown)}; known {sorted(OE_MODELS)}")
    rate = sets[0].rate_hz
    models, report = {}, {}
    for name in names:
        col, inp, map_name = OE_MODELS[name]
        k_map, z_map, T = angle_map(vehicle, map_name)
        s_map = np.log(z_map) / T
        extra = list(fixed_poles.get(name, []))
        n_free = 3 - len(extra)
        recs = [(s.u[:, inp], s.y[:, col]) for s in sets if np.std(s.u[:, inp]) > 1e-6]
        if not recs:
            continue
        zeros = list(fixed_zeros.get(name, []))
        fit = oe.fit_rate_oe(recs, rate, n_free, [s_map] + extra, start_poles_s=start_poles.get(name),
                             noise_order=noise_order, fixed_zeros_s=zeros)
        num, den, dropped = to_discrete(fit, k_map, z_map, T)
        map_dc = k_map / (1.0 - z_map)
        poles_s = np.concatenate([fit.poles_s, np.asarray(extra, complex)])
        models[name] = (num, den, T)
        report[name] = {"num": num.tolist(), "den": den.tolist(), "dt_s": T,
                        "poles": [str(np.round(p, 4)) for p in np.exp(poles_s * T)],
                        "poles_s": [str(np.round(p, 4)) for p in poles_s],
                        "fixed_poles_s": [_root_for_report(p) for p in extra],
                        "fixed_zeros_s": [_root_for_report(z) for z in zeros],
                        "dc_gain": fit.dc_gain / map_dc, "cr_dc_percent": fit.cr_dc_percent,
                        "cr_poles_percent": fit.cr_poles_percent.tolist(), "sigma": fit.sigma,
                        "dropped_b3": dropped, "records": len(recs), "method": "pem" if noise_order else "oe",
                        "noise_ar": fit.noise_ar.tolist()}
    return models, report


def _root_for_report(x):
    """A fixed pole or zero for the report: a float if real, else its rounded complex as text."""
    return float(np.real(x)) if abs(np.imag(x)) < 1e-12 else str(np.round(complex(x), 4))


def model_poles_s(num_den_dt) -> np.ndarray:
    """Continuous poles ``ln(z)/T`` of a 5 Hz (num, den, dt) model (for comparisons)."""
    _, den, T = num_den_dt
    return np.log(np.roots(den).astype(complex)) / T


def model_zeros_s(num_den_dt) -> np.ndarray:
    """Continuous zeros ``ln(z)/T`` of a 5 Hz (num, den, dt) model (its zeros at z = 0 left out)."""
    num, _, T = num_den_dt
    z = np.roots(np.trim_zeros(np.asarray(num, float), "f"))
    return np.log(z[z != 0].astype(complex)) / T


def model_dc(num_den_dt) -> float:
    num, den, _ = num_den_dt
    return float(np.polyval(num, 1.0) / np.polyval(den, 1.0))


def chain_s(vehicle, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) in s of the continuous angle chain ``map * model`` (vehicle file, 5 Hz), ZOH d2c."""
    import control

    from mavpilot.control.transfer import d2c_zoh

    map_name = OE_MODELS[name][2]
    c = d2c_zoh(control.series(vehicle.tf(map_name).as_control(), vehicle.tf(name).as_control()))
    return np.asarray(c.num[0][0], float), np.asarray(c.den[0][0], float)


def chain_zeros_s(vehicle, name: str) -> np.ndarray:
    """Continuous zeros (rad/s) of the angle chain of ``name``, slowest first."""
    z = np.roots(np.trim_zeros(chain_s(vehicle, name)[0], "f"))
    return z[np.argsort(np.abs(z))]


def rate_response_z(vehicle, name: str, u: np.ndarray, rate_hz: float) -> np.ndarray:
    """Euler rate (deg/s) of ``map * model`` (vehicle file, 5 Hz) driven by ``u`` at ``rate_hz``, from rest.

    The chain is taken to continuous time by the ZOH d2c and sampled the way
    :mod:`mavpilot.sysid.output_error` models the measurement, so validation
    compares like with like.
    """
    return oe.rate_response(*chain_s(vehicle, name), u, rate_hz)

