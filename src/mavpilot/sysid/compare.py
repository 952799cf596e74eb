"""How far an identified vehicle file is from a reference one, in the issue's terms.

In SITL the reference is the plant's own file, so these are the recovery
errors the acceptance asks for; on a real vehicle they say how far the
identification moved from the base estimate.

* helicopter: the cascaded law's reduced [phi theta p q] model entries
  (roll and pitch: ``Ar[p,p]``, ``Br[p,lat]``, ``Ar[q,q]``, ``Br[q,lon]``) and
  the yaw model [r, r_fb] / d_ped (poles, DC gain);
* wing: for each 5 Hz model, every reference pole's distance to the nearest
  identified pole (continuous, relative to the pole's size) and the DC gain.

All errors are relative (0.1 = 10 %).
"""

from __future__ import annotations

import numpy as np

from mavpilot.sysid import wing_oe


def tf_tuple(vehicle, name: str) -> tuple[np.ndarray, np.ndarray, float]:
    """(num, den, dt_s) of ``[models.<name>]``."""
    tf = vehicle.tf(name)
    return np.asarray(tf.num, float), np.asarray(tf.den, float), tf.dt_s


def pole_errors(got, ref) -> tuple[np.ndarray, np.ndarray]:
    """(relative distance of each reference pole to the nearest fitted one, reference poles, rad/s)."""
    pg, pr = wing_oe.model_poles_s(got), wing_oe.model_poles_s(ref)
    return np.array([np.min(np.abs(pg - p)) / abs(p) for p in pr]), pr


def heli_yaw(A, B, si, ii) -> tuple[np.ndarray, float]:
    """(sorted poles, DC gain) of the yaw model [r, r_fb] / d_ped."""
    i = [si["r"], si["r_fb"]]
    Ay, By = A[np.ix_(i, i)], B[i, ii["d_ped"]]
    return np.sort_complex(np.linalg.eigvals(Ay)), float(-np.linalg.solve(Ay, By)[0])


def heli_errors(identified, reference) -> dict:
    """Relative errors of the reduced roll/pitch entries and the yaw poles and DC gain."""
    from mavpilot.laws import heli_design as hd
    from mavpilot.sysid import heli as sh

    A0, B0, si, ii = hd.model(reference)
    A1, B1, _, _ = hd.model(identified)
    Ar0, Br0 = sh.reduced_attitude(A0, B0, si, ii)
    Ar1, Br1 = sh.reduced_attitude(A1, B1, si, ii)
    pairs = {"Ar[p,p]": (Ar1[2, 2], Ar0[2, 2]), "Br[p,lat]": (Br1[2, 0], Br0[2, 0]),
             "Ar[q,q]": (Ar1[3, 3], Ar0[3, 3]), "Br[q,lon]": (Br1[3, 1], Br0[3, 1])}
    out = {k: float(abs(got - ref) / abs(ref)) for k, (got, ref) in pairs.items()}
    p1, g1 = heli_yaw(A1, B1, si, ii)
    p0, g0 = heli_yaw(A0, B0, si, ii)
    out["yaw_poles"] = (np.abs(p1 - p0) / np.abs(p0)).tolist()
    out["yaw_dc"] = float(abs(g1 - g0) / abs(g0))
    return out


def wing_errors(identified, reference, names=("q_dA", "p_dD")) -> dict:
    """Per model: reference poles (rad/s), their relative errors, and the DC gain's relative error."""
    out = {}
    for name in names:
        got, ref = tf_tuple(identified, name), tf_tuple(reference, name)
        err, poles = pole_errors(got, ref)
        dc0 = wing_oe.model_dc(ref)
        out[name] = {"poles_s": [str(complex(p)) for p in poles], "pole_errors": err.tolist(),
                     "dc_error": float(abs(wing_oe.model_dc(got) - dc0) / abs(dc0))}
    return out


def reference_errors(identified, reference, wing_models=None) -> dict:
    """:func:`heli_errors` or :func:`wing_errors` by the vehicle kind (``wing_models``: the
    wing models to compare, default :func:`wing_errors`' (7) and (8))."""
    if identified.kind != reference.kind:
        raise ValueError(f"cannot compare a {identified.kind} with a {reference.kind} reference")
    if identified.kind == "helicopter":
        return heli_errors(identified, reference)
    return wing_errors(identified, reference, *([tuple(wing_models)] if wing_models else []))
