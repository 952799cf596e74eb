"""Find the sweep and doublet segments in a log, and preprocess them (seed 4.1.3).

Detection works on each actuator channel's own signal, so it needs no
injection record (a ground-station tlog has none); when the log carries
SID_INJ / SID_CHAN (the flight log), the logged injection is used instead,
which is exact. On the actuator signal:

1. ``dev = x - median(x)`` and an envelope ``env`` = moving max of
   ``|dev|`` over ``env_s`` (6 s: longer than half a long period down to 0.1 Hz);
2. the quiet level is the 2nd percentile of a 1 s moving RMS of ``dev``;
   a channel is *active* where ``env > max(0.3 max(env), k_noise * quiet)``;
3. each active run (gaps under 1 s merged) is classified:
   * **doublet**: at most ``2 / 3`` of a second of mixed-sign samples: two
     plateaus of opposite sign and similar size (ratio 0.6..1.6), each
     longer than 0.15 s, with at most 3 zero crossings;
   * **sweep**: at least 6 zero crossings, lasting at least 8 s, and a
     zero-crossing rate in the last third at least twice that in the first
     third (the characteristic rising frequency).

Preprocessing of a segment: trim = mean of the ``pre_s`` window before it
(the seed's "remove trim values"); then the same first-order low-pass
(``scipy.signal.butter(1, cutoff_hz)``: -3 dB at 10 Hz, bilinear with
pre-warping) on inputs and outputs, run forward only so inputs and outputs
get the *same* phase lag and no relative delay (seed: "identical filters
... compulsory").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, signal


class NoExcitationError(ValueError):
    """No sweep or doublet was found in a log."""


@dataclass(frozen=True)
class Segment:
    """One excitation segment. ``i0:i1`` indexes the FlightData arrays."""

    channel: int
    channel_name: str
    kind: str  # "sweep" | "doublet"
    t0_s: float
    t1_s: float
    i0: int
    i1: int
    amplitude: float
    source: str  # "injection" | "actuator"

    def as_dict(self) -> dict:
        return {"channel": self.channel, "name": self.channel_name, "kind": self.kind,
                "t0_s": round(self.t0_s, 3), "t1_s": round(self.t1_s, 3),
                "duration_s": round(self.t1_s - self.t0_s, 3),
                "amplitude": float(f"{self.amplitude:.4g}"), "source": self.source}


def _runs(mask: np.ndarray, merge: int, min_len: int) -> list[tuple[int, int]]:
    idx = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    runs = list(zip(idx[::2], idx[1::2]))
    merged: list[list[int]] = []
    for a, b in runs:
        if merged and a - merged[-1][1] <= merge:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    return [(a, b) for a, b in merged if b - a >= min_len]


def _zero_crossings(x: np.ndarray, hyst: float) -> np.ndarray:
    """Indices where x crosses zero with hysteresis ``hyst``."""
    state, out = 0, []
    for i, v in enumerate(x):
        s = 1 if v > hyst else (-1 if v < -hyst else 0)
        if s and s != state:
            if state:
                out.append(i)
            state = s
    return np.asarray(out, int)


def classify(x: np.ndarray, rate_hz: float) -> tuple[str | None, float]:
    """('sweep' | 'doublet' | None, amplitude) of a trimmed active run ``x``."""
    amp = float(np.max(np.abs(x)))
    if amp <= 0:
        return None, 0.0
    zc = _zero_crossings(x, 0.3 * amp)
    dur = x.size / rate_hz
    if zc.size <= 3:
        strong = np.abs(x) > 0.5 * amp
        pos, neg = np.flatnonzero(strong & (x > 0)), np.flatnonzero(strong & (x < 0))
        if pos.size and neg.size and min(pos.size, neg.size) / rate_hz > 0.15:
            ratio = float(np.mean(x[pos]) / -np.mean(x[neg]))
            if 0.6 < ratio < 1.6:
                return "doublet", amp
        return None, amp
    if zc.size >= 6 and dur >= 8.0:
        n = x.size
        first = np.sum(zc < n / 3) / (n / 3)
        last = np.sum(zc >= 2 * n / 3) / (n / 3)
        if first > 0 and last >= 2.0 * first:
            return "sweep", amp
    return None, amp


def _from_injection(data, tail_s: float) -> list[Segment]:
    segs = []
    fs = data.rate_hz
    inj = np.nan_to_num(data.injection)
    for ch in np.unique(data.injection_chan[data.injection_chan >= 0]).astype(int):
        active = (np.abs(inj) > 1e-9) & (data.injection_chan == ch)
        for a, b in _runs(active, merge=int(fs), min_len=max(2, int(0.2 * fs))):
            kind, amp = classify(inj[a:b], fs)
            if kind is None:
                continue
            if kind == "doublet":  # keep the free response after the doublet
                b = min(inj.size, b + int(tail_s * fs))
            segs.append(_segment(data, int(ch), kind, a, b, amp, "injection"))
    return segs


def _segment(data, ch, kind, a, b, amp, source) -> Segment:
    name = data.input_names[ch] if ch < len(data.input_names) else f"ch{ch}"
    return Segment(ch, name, kind, float(data.t_s[a]), float(data.t_s[b - 1]), int(a), int(b), amp, source)


def find_segments(data, channels=None, use_injection: bool = True, env_s: float = 6.0,
                  k_noise: float = 8.0, tail_s: float = 5.0) -> list[Segment]:
    """All sweep and doublet segments, sorted by start time.

    Parameters
    ----------
    data : FlightData
    channels : list of int, optional
        Channels to search (default all).
    use_injection : bool
        Use the logged SID_INJ/SID_CHAN when present.
    env_s, k_noise : float
        Envelope window (s) and noise multiple for "active" (module docstring).
    tail_s : float
        Free response kept after a doublet (s), for validation.

    Raises
    ------
    NoExcitationError
        Nothing was found; the message names the channels and criteria.
    """
    if use_injection and np.any(np.isfinite(data.injection)):
        segs = _from_injection(data, tail_s)
        if segs:
            return sorted(segs, key=lambda s: s.t0_s)
    fs = data.rate_hz
    chans = range(data.inputs.shape[1]) if channels is None else channels
    segs: list[Segment] = []
    w_env = max(3, int(env_s * fs))
    for ch in chans:
        x = data.inputs[:, ch]
        dev = x - np.median(x)
        env = ndimage.maximum_filter1d(np.abs(dev), w_env, mode="nearest")
        rms = np.sqrt(np.maximum(ndimage.uniform_filter1d(dev * dev, max(3, int(fs)), mode="nearest"), 0.0))
        quiet = float(np.percentile(rms, 2))
        thr = max(0.3 * float(env.max()), k_noise * quiet, 1e-6)
        for a, b in _runs(env > thr, merge=int(fs), min_len=int(fs)):
            strong = np.flatnonzero(np.abs(dev[a:b]) > thr)
            if strong.size == 0:
                continue
            a2, b2 = a + strong[0], a + strong[-1] + 1
            pre = dev[max(0, a2 - int(2 * fs)):a2]
            local = dev[a2:b2] - (np.mean(pre) if pre.size else 0.0)
            kind, amp = classify(local, fs)
            if kind is None:
                continue
            if kind == "doublet":
                b2 = min(x.size, b2 + int(tail_s * fs))
            segs.append(_segment(data, ch, kind, a2, b2, amp, "actuator"))
    if not segs:
        names = [data.input_names[c] for c in chans]
        raise NoExcitationError(
            f"no sweep or doublet found in {data.path or 'the log'}: searched channels {names} "
            f"({'SID_INJ records and ' if use_injection else ''}actuator signals; sweep = >= 6 zero "
            f"crossings over >= 8 s with a rising crossing rate, doublet = two opposite plateaus)")
    return sorted(segs, key=lambda s: s.t0_s)


@dataclass
class SegmentData:
    """A preprocessed segment: trim removed, low-passed; ``u`` (N, m), ``y`` (N, p)."""

    t_s: np.ndarray
    u: np.ndarray
    y: np.ndarray
    input_names: list[str]
    output_names: list[str]
    rate_hz: float
    segment: Segment
    trim_u: np.ndarray
    trim_y: np.ndarray


def lowpass(x: np.ndarray, rate_hz: float, cutoff_hz: float = 10.0, zi_value=None) -> np.ndarray:
    """First-order low-pass along axis 0, -3 dB at ``cutoff_hz``; state starts at the first sample."""
    if not 0 < cutoff_hz < 0.5 * rate_hz:
        return np.array(x, float, copy=True)  # nothing to remove below Nyquist
    b, a = signal.butter(1, cutoff_hz, fs=rate_hz)
    zi = signal.lfilter_zi(b, a)
    x = np.asarray(x, float)
    x0 = x[0] if zi_value is None else zi_value
    zi_full = zi.reshape(-1, *([1] * (x.ndim - 1))) * x0
    y, _ = signal.lfilter(b, a, x, axis=0, zi=zi_full)
    return y


def prepare(data, seg: Segment, inputs, outputs, pre_s: float = 2.0, cutoff_hz: float = 10.0,
            input_transform=None, post_s: float = 3.0, guard_s: float = 1.0) -> SegmentData:
    """Cut ``seg`` with ``inputs`` (channel indices) and ``outputs`` (names), trim removed, filtered.

    ``pre_s`` before the segment (the trim window) and, for sweeps, ``post_s``
    after it are kept, so the record starts and ends near rest (what the
    full-record spectra of :func:`mavpilot.sysid.freqresp.estimate_frf_mimo` want).
    The trim window ends ``guard_s`` before the detected start, because the
    detector only sees a sweep once it exceeds its threshold.

    ``input_transform(u) -> (u2, names)`` maps the raw channels to identification
    inputs first (e.g. elevons -> dA, dD in degrees).
    """
    n_pre = int(round(pre_s * data.rate_hz))
    n_guard = int(round(guard_s * data.rate_hz)) if seg.source == "actuator" else 0
    a = max(0, seg.i0 - n_pre - n_guard)
    b = min(data.t_s.size, seg.i1 + (int(round(post_s * data.rate_hz)) if seg.kind == "sweep" else 0))
    u_all = data.inputs[a:b][:, list(inputs)]
    names = [data.input_names[i] for i in inputs]
    if input_transform is not None:
        u_all, names = input_transform(u_all)
    y_all = data.output_matrix(outputs)[a:b]
    if not np.all(np.isfinite(y_all)):
        bad = [n for k, n in enumerate(outputs) if not np.all(np.isfinite(y_all[:, k]))]
        raise ValueError(f"segment {seg.kind} at {seg.t0_s:.1f} s: outputs {bad} are missing in the log")
    k0 = max(0, seg.i0 - n_guard - a)
    win = slice(0, k0) if k0 > 0 else slice(0, 1)
    tu, ty = u_all[win].mean(axis=0), y_all[win].mean(axis=0)
    u = lowpass(u_all - tu, data.rate_hz, cutoff_hz)
    y = lowpass(y_all - ty, data.rate_hz, cutoff_hz)
    return SegmentData(data.t_s[a:b], u, y, names, list(outputs), data.rate_hz, seg, tu, ty)
