"""Helicopter identification: per-axis structured models fitted in frequency (seed 4.3.1).

The seed identifies angular-rate dynamics first, with the rotor flapping in
the structure, and fixes what cannot be identified. Within a 0.2-2 Hz sweep
the roll response is dominated by the coupled body/flapping mode (about
24 rad/s on the reference model), so a bare second-order attitude model fits
poorly; the rate/flapping pairs below do fit, and the cascaded law's reduced
model is then *derived* from the updated 11-state matrices exactly as
:mod:`mavpilot.laws.heli_design` derives it (residualising a_s, b_s).

Axis models (entries of the 11-state A, B; ``fixed`` = taken from the base
vehicle file, because a single-output fit cannot separate them):

========  ================  =========================================  ==========================
axis      states / input    identified                                 fixed from the base file
========  ================  =========================================  ==========================
roll      p, b_s / d_lat    A[p,p], A[p,b_s], B[p,d_lat], B[b_s,d_lat]  A[b_s,b_s] (1/tau), A[b_s,p]
pitch     q, a_s / d_lon    A[q,q], A[q,a_s], B[q,d_lon], B[a_s,d_lon]  A[a_s,a_s] (1/tau), A[a_s,q]
yaw       r, r_fb / d_ped   A[r,r], A[r,r_fb], B[r,d_ped], A[r_fb,r_fb] A[r_fb,r] (gyro-state scale)
heave     w / d_col         A[w,w], B[w,d_col]                         -
========  ================  =========================================  ==========================

The flapping time constant is fixed because with b_s unmeasured only four
combinations of the five roll entries reach the p response (likewise the
gyro state's scale in yaw). Every other A/B entry (translational
derivatives, cross couplings) is kept from the base file.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavpilot.sysid import freqresp as fr

#: axis -> (excited input, measured output, states, identified entries, fixed entries)
AXES = {
    "roll": ("d_lat", "p", ("p", "b_s"),
             {"Lp": ("A", "p", "p"), "Lb": ("A", "p", "b_s"), "Llat": ("B", "p", "d_lat"),
              "Blat": ("B", "b_s", "d_lat")},
             {"tinv": ("A", "b_s", "b_s"), "cbp": ("A", "b_s", "p")}),
    "pitch": ("d_lon", "q", ("q", "a_s"),
              {"Mq": ("A", "q", "q"), "Ma": ("A", "q", "a_s"), "Mlon": ("B", "q", "d_lon"),
               "Alon": ("B", "a_s", "d_lon")},
              {"tinv": ("A", "a_s", "a_s"), "caq": ("A", "a_s", "q")}),
    "yaw": ("d_ped", "r", ("r", "r_fb"),
            {"Nr": ("A", "r", "r"), "Nrfb": ("A", "r", "r_fb"), "Nped": ("B", "r", "d_ped"),
             "Krfb": ("A", "r_fb", "r_fb")},
            {"Kr": ("A", "r_fb", "r")}),  # Krfb fixed too by default, see DEFAULT_FIXED
    "heave": ("d_col", "w", ("w",), {"Zw": ("A", "w", "w"), "Zcol": ("B", "w", "d_col")}, {}),
}
INPUT_AXIS = {v[0]: k for k, v in AXES.items()}
#: entries held at the base value unless the caller frees them: the gyro
#: filter pole (about 21 rad/s on the reference model) lies above a 2 Hz
#: sweep and its Cramer-Rao bound exceeds 100 % when it is left free.
DEFAULT_FIXED = ("yaw.Krfb",)


def _entry(A, B, si, ii, spec):
    mat, row, col = spec
    return float(A[si[row], si[col]] if mat == "A" else B[si[row], ii[col]])


def axis_values(axis: str, A, B, si, ii) -> tuple[dict, dict]:
    """(identified, fixed) parameter values of ``axis`` read from A, B."""
    _, _, _, ident, fixed = AXES[axis]
    return ({k: _entry(A, B, si, ii, s) for k, s in ident.items()},
            {k: _entry(A, B, si, ii, s) for k, s in fixed.items()})


def axis_model(axis: str):
    """Frequency-response model callable of ``axis`` (output / input)."""
    if axis == "roll" or axis == "pitch":
        k_r, k_f, k_u, k_fu = ("Lp", "Lb", "Llat", "Blat") if axis == "roll" else ("Mq", "Ma", "Mlon", "Alon")
        k_c = "cbp" if axis == "roll" else "caq"

        def build(p):
            return ([[p[k_r], p[k_f]], [p[k_c], p["tinv"]]], [[p[k_u]], [p[k_fu]]], [[1.0, 0.0]], [[0.0]])
    elif axis == "yaw":
        def build(p):
            return ([[p["Nr"], p["Nrfb"]], [p["Kr"], p["Krfb"]]], [[p["Nped"]], [0.0]], [[1.0, 0.0]], [[0.0]])
    elif axis == "heave":
        def build(p):
            return ([[p["Zw"]]], [[p["Zcol"]]], [[1.0]], [[0.0]])
    else:
        raise ValueError(f"unknown axis {axis!r}: {sorted(AXES)}")
    return fr.ss_response(build)


@dataclass
class AxisFit:
    axis: str
    fit: fr.FrfFit
    frf: fr.Frf
    mask: np.ndarray
    base: dict

    def as_dict(self) -> dict:
        d = self.fit.as_dict()
        d.update(axis=self.axis, base=self.base,
                 cr_percent={k: self.fit.cr_percent(k) for k in self.fit.free})
        return d


def fit_axis(axis: str, u, y, rate_hz: float, A, B, si, ii, f_lo_hz: float = 0.2,
             f_hi_hz: float = 2.0, min_coherence: float = 0.6, window_s: float = 20.0,
             fixed: dict | None = None) -> AxisFit:
    """Fit ``axis`` to input ``u`` and output ``y`` (1-D, trim removed), starting from A, B."""
    ident, fix = axis_values(axis, A, B, si, ii)
    frf = fr.estimate_frf(u, y, rate_hz, window_s=window_s)
    mask = frf.band(f_lo_hz, f_hi_hz, min_coherence)
    fixed_all = dict(fix)
    fixed_all.update(fixed or {})
    p0 = dict(ident)
    p0.update(fix)
    base_model, tau = axis_model(axis), 0.5 / rate_hz  # actuator ZOH delay, see fit_full

    def model(p, s):
        return base_model(p, s) * np.exp(-tau * s)

    res = fr.fit_frf(model, p0, frf, mask, fixed=fixed_all)
    return AxisFit(axis, res, frf, mask, ident)


def apply(fits, A, B, si, ii) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Copies of A, B with the identified entries of ``fits`` written in; the list of entries changed."""
    A2, B2 = np.array(A, float), np.array(B, float)
    changed = []
    for f in fits:
        _, _, _, ident, fixed = AXES[f.axis]
        for k, (mat, row, col) in {**ident, **fixed}.items():
            if k not in f.fit.free:
                continue
            if mat == "A":
                A2[si[row], si[col]] = f.fit.params[k]
            else:
                B2[si[row], ii[col]] = f.fit.params[k]
            changed.append(f"{mat}[{row},{col}]")
    return A2, B2, changed


def reduced_attitude(A, B, si, ii) -> tuple[np.ndarray, np.ndarray]:
    """The cascaded law's reduced [phi, theta, p, q] model (same call as heli_design)."""
    from mavpilot.control import statespace as ss

    slow = [si["phi"], si["theta"], si["p"], si["q"]]
    return ss.residualize(A, B[:, [ii["d_lat"], ii["d_lon"]]], slow, [si["a_s"], si["b_s"]])


#: pairs (output state, input) fitted by :func:`fit_full`, one per axis
PAIRS = {"roll": ("p", "d_lat"), "pitch": ("q", "d_lon"), "yaw": ("r", "d_ped"), "heave": ("w", "d_col")}


@dataclass
class FullFit:
    """Result of :func:`fit_full`: the frequency fit and the updated matrices."""

    fit: fr.FrfFit
    frf: fr.MimoFrf
    A: np.ndarray
    B: np.ndarray
    changed: list[str]
    base: dict
    axes: list[str]

    def as_dict(self) -> dict:
        d = self.fit.as_dict()
        d.update(axes=self.axes, base=self.base, changed=self.changed,
                 cr_percent={k: self.fit.cr_percent(k) for k in self.fit.free})
        return d


def _key(axis, name):
    return f"{axis}.{name}"


def fit_full(datasets, rate_hz: float, A, B, si, ii, axes=("roll", "pitch", "yaw", "heave"),
             f_lo_hz: float = 0.2, f_hi_hz: float = 2.0, min_coherence: float = 0.6,
             window_s: float = 20.0, fixed: dict | None = None, cross: bool = True,
             method: str = "fft", hold_delay_s: float | None = None) -> FullFit:
    """Fit the identified entries of ``axes`` in the full 11-state model to MIMO frequency responses.

    ``datasets`` are ``(u, y)`` pairs with ``u`` = all four inputs (INPUTS
    order of :mod:`mavpilot.laws.heli_design`) and ``y`` = the measured
    ``p, q, r, w`` (trim removed); together they must excite every input
    (one sweep per channel). Each axis's pair in :data:`PAIRS` is fitted
    with the full model structure (couplings and translational terms kept
    from the base file), so the structure is exact and only the table's
    entries move. ``fixed`` maps ``"axis.Name"`` to a value to hold
    (default: :data:`DEFAULT_FIXED` at their base values). With ``cross``
    the roll/pitch cross responses p/d_lon and q/d_lat are fitted too.
    ``hold_delay_s`` (default half a sample, ``0.5 / rate_hz``) is the known
    delay of the actuator's zero-order hold, ``exp(-s T/2)``; without it the
    fit bends the parameters to absorb the 7 deg of phase it costs at 2 Hz.
    """
    from mavpilot.laws.heli_design import INPUTS

    outs = ("p", "q", "r", "w")
    frf = fr.estimate_frf_mimo(datasets, rate_hz, window_s=window_s, method=method)
    specs, p0 = {}, {}
    for ax in axes:
        for k, spec in AXES[ax][3].items():
            specs[_key(ax, k)] = spec
            p0[_key(ax, k)] = _entry(A, B, si, ii, spec)
    A0, B0 = np.array(A, float), np.array(B, float)
    idx = [(specs[k][0], si[specs[k][1]], si[specs[k][2]] if specs[k][0] == "A" else ii[specs[k][2]])
           for k in p0]
    C = np.zeros((len(axes), A0.shape[0]))
    pairs = [PAIRS[ax] for ax in axes]
    if cross and "roll" in axes and "pitch" in axes:
        pairs += [("p", "d_lon"), ("q", "d_lat")]
    C = np.zeros((len(pairs), A0.shape[0]))
    cols = []
    for r, (o, i) in enumerate(pairs):
        C[r, si[o]] = 1.0
        cols.append((outs.index(o), INPUTS.index(i), ii[i]))
    if fixed is None:
        fixed = {k: p0[k] for k in DEFAULT_FIXED if k in p0}

    def matrices(params):
        A2, B2 = A0.copy(), B0.copy()
        for (mat, r, c), k in zip(idx, p0):
            (A2 if mat == "A" else B2)[r, c] = params[k]
        return A2, B2

    eye = np.eye(A0.shape[0])
    tau = 0.5 / rate_hz if hold_delay_s is None else float(hold_delay_s)

    def model(params, s):
        A2, B2 = matrices(params)
        X = np.linalg.solve(s[:, None, None] * eye - A2, B2)  # (n_freq, n, m), batched
        H = np.stack([X[:, :, jb] @ C[r] for r, (_, _, jb) in enumerate(cols)], axis=1)
        return H * np.exp(-tau * s)[:, None]

    frfs = [frf.pair(o, i) for o, i, _ in cols]
    masks = [f.band(f_lo_hz, f_hi_hz, min_coherence) for f in frfs]
    res = fr.fit_frf(model, p0, frfs, masks, fixed=fixed)
    A2, B2 = matrices(res.params)
    changed = [f"{specs[k][0]}[{specs[k][1]},{specs[k][2]}]" for k in res.free]
    return FullFit(res, frf, A2, B2, changed, p0, list(axes))
