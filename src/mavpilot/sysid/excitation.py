"""Identification inputs: the seed's frequency sweep and symmetric doublet.

Both are pure functions of the time since the injection started (simulation
time, seconds), so the value does not depend on how often they are called,
and a repeated or skipped tick changes nothing. Outside ``[0, duration_s)``
the value is 0. A mode (SYSTEMID) adds ``value(t)`` to one actuator channel
around its trim (or, ``SID_MIX``, to two channels with the same or opposite
signs: an elevon wing's pitch or roll axis); :func:`from_params` builds the signal from the ``SID_*``
parameters that :func:`param_defs` declares.

Sweep (seed 4.1.1, equation (4.1)); the seed's formula lost its symbols in
extraction, so the form used here is the one of its reference [56]
(Tischler & Remple's frequency sweep), written down explicitly::

    u(t) = a(t) sin(theta(t)),  theta(t) = 2 pi int_0^t f(t') dt'

* ``0 <= t < lead_s``: zero (the other loops settle on the trim);
* two long periods at ``f0`` (1/f0 = 5 s each at 0.2 Hz) to excite the
  0.2-0.5 Hz range (requirement 3 of the seed);
* then a smooth rise over the remaining ``T_r`` seconds::

      f(tau) = f0 + (f1 - f0) K(tau),  K = C2 (exp(C1 tau / T_r) - 1)

  with ``C1 = 4`` and ``C2 = 1 / (exp(C1) - 1)`` (so K(T_r) = 1 exactly;
  Tischler's 0.0187). The phase is integrated in closed form, so it is
  continuous at the joins;
* amplitude ``a(t) = a (1 - taper * tau / T_r)`` during the rise (the seed
  allows adjusting it by 10-20 %), and a raised-cosine fade over the last
  ``fade_s`` so the signal ends at zero without a step.

Doublet (seed Fig. 4.2): ``+a`` for ``width_s``, ``-a`` for ``width_s``,
then zero for ``tail_s`` (the free response the validation looks at).

``hold_s`` > 0 samples the signal and holds it (zero-order hold) on a grid
of that period: an identification at a low rate (the P15035 ARX at 5 Hz)
then sees inputs that really are piecewise constant at its sample time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mavpilot.params import ParamDef

SWEEP, DOUBLET, SWEEP_DOUBLET = 0, 1, 2
MIX_SINGLE, MIX_SUM, MIX_DIFF = 0, 1, 2
_C1 = 4.0
_C2 = 1.0 / (math.exp(_C1) - 1.0)


def _check(name: str, value: float, positive: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or (positive and v <= 0) or v < 0:
        raise ValueError(f"{name} = {value!r} must be {'positive' if positive else 'non-negative'} and finite")
    return v


def _hold(t_s: float, hold_s: float) -> float:
    return math.floor(t_s / hold_s + 1e-9) * hold_s if hold_s > 0 else t_s


@dataclass(frozen=True)
class Sweep:
    """Seed 4.1.1 frequency sweep (see module docstring).

    Parameters
    ----------
    amplitude : float
        ``a``, in the channel's normalised units.
    f0_hz, f1_hz : float
        Start (long-period) and final frequencies, Hz; 0 < f0 < f1.
    sweep_s : float
        Length of the long periods plus the rise (s); must exceed ``2 / f0_hz``.
    lead_s : float
        Zero lead-in before the sweep (s).
    taper : float
        Relative amplitude reduction over the rise, 0..0.5 (seed: 0.1-0.2).
    fade_s : float
        Raised-cosine fade-out at the end (s).
    n_long : int
        Number of long periods at ``f0`` (seed: 2).
    hold_s : float
        Zero-order-hold period of the output (0 = continuous).
    """

    amplitude: float
    f0_hz: float = 0.2
    f1_hz: float = 2.0
    sweep_s: float = 60.0
    lead_s: float = 2.0
    taper: float = 0.0
    fade_s: float = 0.5
    n_long: int = 2
    hold_s: float = 0.0

    def __post_init__(self) -> None:
        _check("amplitude", abs(self.amplitude))
        _check("f0_hz", self.f0_hz, positive=True)
        if not self.f1_hz > self.f0_hz:
            raise ValueError(f"f1_hz = {self.f1_hz} must exceed f0_hz = {self.f0_hz}")
        if not self.sweep_s > self.n_long / self.f0_hz + 1.0:
            raise ValueError(f"sweep_s = {self.sweep_s} s leaves no time to rise after "
                             f"{self.n_long} long periods of {1 / self.f0_hz:g} s")
        if not 0.0 <= self.taper <= 0.5:
            raise ValueError(f"taper = {self.taper} outside [0, 0.5]")
        for n in ("lead_s", "fade_s", "hold_s"):
            _check(n, getattr(self, n))

    @property
    def duration_s(self) -> float:
        return self.lead_s + self.sweep_s

    @property
    def long_s(self) -> float:
        """Length of the long-period part (s after ``lead_s``)."""
        return self.n_long / self.f0_hz

    def frequency_hz(self, t_s: float) -> float:
        """Instantaneous frequency at ``t_s`` (0 outside the sweep)."""
        tau = t_s - self.lead_s
        if tau < 0 or tau >= self.sweep_s:
            return 0.0
        if tau < self.long_s:
            return self.f0_hz
        tr = self.sweep_s - self.long_s
        return self.f0_hz + (self.f1_hz - self.f0_hz) * _C2 * (math.exp(_C1 * (tau - self.long_s) / tr) - 1.0)

    def value(self, t_s: float) -> float:
        """Injected value at ``t_s`` seconds after the injection started."""
        t = _hold(t_s, self.hold_s)
        tau = t - self.lead_s
        if tau < 0 or tau >= self.sweep_s:
            return 0.0
        a = self.amplitude
        if tau < self.long_s:
            phase = 2.0 * math.pi * self.f0_hz * tau
        else:
            tr = self.sweep_s - self.long_s
            x = tau - self.long_s
            k_int = _C2 * (tr / _C1 * (math.exp(_C1 * x / tr) - 1.0) - x)
            phase = 2.0 * math.pi * (self.f0_hz * tau + (self.f1_hz - self.f0_hz) * k_int)
            a *= 1.0 - self.taper * x / tr
        left = self.sweep_s - tau
        if left < self.fade_s:
            a *= 0.5 - 0.5 * math.cos(math.pi * left / self.fade_s)
        return a * math.sin(phase)


@dataclass(frozen=True)
class Doublet:
    """Symmetric doublet: ``+a`` for ``width_s``, ``-a`` for ``width_s``, then 0.

    ``lead_s`` of zero comes first and ``tail_s`` of zero last (both counted
    in ``duration_s``); ``hold_s`` as for :class:`Sweep`.
    """

    amplitude: float
    width_s: float = 1.0
    lead_s: float = 2.0
    tail_s: float = 8.0
    hold_s: float = 0.0

    def __post_init__(self) -> None:
        _check("amplitude", abs(self.amplitude))
        _check("width_s", self.width_s, positive=True)
        for n in ("lead_s", "tail_s", "hold_s"):
            _check(n, getattr(self, n))

    @property
    def duration_s(self) -> float:
        return self.lead_s + 2.0 * self.width_s + self.tail_s

    def value(self, t_s: float) -> float:
        tau = _hold(t_s, self.hold_s) - self.lead_s
        if tau < 0 or tau >= 2.0 * self.width_s:
            return 0.0
        return self.amplitude if tau < self.width_s else -self.amplitude


@dataclass(frozen=True)
class Sequence:
    """Signals one after the other (e.g. a sweep, then a validation doublet)."""

    parts: tuple

    @property
    def duration_s(self) -> float:
        return sum(p.duration_s for p in self.parts)

    def value(self, t_s: float) -> float:
        for p in self.parts:
            if t_s < p.duration_s:
                return p.value(t_s)
            t_s -= p.duration_s
        return 0.0


def param_defs() -> list[ParamDef]:
    """The ``SID_*`` parameters of the system-identification mode."""
    return [
        ParamDef("SID_CHAN", 0, 0, 31, "", "actuator channel index to excite (vehicle file order)"),
        ParamDef("SID_MIX", MIX_SINGLE, 0, 2, "",
                 "what is excited: 0 SID_CHAN alone; 1 sum, +s on SID_CHAN and on SID_CHAN2; "
                 "2 difference, +s on SID_CHAN and -s on SID_CHAN2 (elevon wing, CHAN 0 CHAN2 1: "
                 "1 = pitch dA = s, 2 = roll dD = 2 s; helicopter: 0)"),
        ParamDef("SID_CHAN2", 1, 0, 31, "", "second actuator channel of SID_MIX 1 or 2"),
        ParamDef("SID_TYPE", SWEEP, 0, 2, "", "0 sweep, 1 doublet, 2 sweep then doublet"),
        ParamDef("SID_AMP", 0.05, 0.0, 1.0, "", "amplitude, normalised actuator units"),
        ParamDef("SID_F0_HZ", 0.2, 0.01, 10.0, "Hz", "sweep start frequency (long periods)"),
        ParamDef("SID_F1_HZ", 2.0, 0.05, 25.0, "Hz", "sweep final frequency"),
        ParamDef("SID_T_S", 60.0, 5.0, 600.0, "s", "sweep duration (long periods + rise)"),
        ParamDef("SID_LEAD_S", 2.0, 0.0, 60.0, "s", "zero lead-in before the signal"),
        ParamDef("SID_TAPER", 0.0, 0.0, 0.5, "", "relative amplitude taper over the rise"),
        ParamDef("SID_DBL_S", 1.0, 0.05, 20.0, "s", "doublet pulse width"),
        ParamDef("SID_TAIL_S", 8.0, 0.0, 60.0, "s", "zero tail after a doublet"),
        ParamDef("SID_HOLD_S", 0.0, 0.0, 1.0, "s", "zero-order-hold period of the signal (0 off)"),
        ParamDef("SID_OPEN", 0, 0, 1, "", "1: open loop after the lead-in (trim + signal, not law + signal)"),
        ParamDef("SID_OPEN_MSK", 0, 0, 65535, "", "bitmask of further channels held at trim when SID_OPEN"),
        ParamDef("SID_OPEN_DEG", 20.0, 1.0, 60.0, "deg", "open loop stops when |roll| or |pitch| exceeds this"),
    ]


def from_params(params) -> Sweep | Doublet | Sequence:
    """The signal described by the ``SID_*`` parameters (a mapping or ParamStore)."""
    kind = int(round(params["SID_TYPE"]))
    sweep = Sweep(params["SID_AMP"], params["SID_F0_HZ"], params["SID_F1_HZ"], params["SID_T_S"],
                  params["SID_LEAD_S"], params["SID_TAPER"], hold_s=params["SID_HOLD_S"])
    dbl = Doublet(params["SID_AMP"], params["SID_DBL_S"], params["SID_LEAD_S"], params["SID_TAIL_S"],
                  params["SID_HOLD_S"])
    if kind == SWEEP:
        return sweep
    if kind == DOUBLET:
        return dbl
    if kind == SWEEP_DOUBLET:
        return Sequence((sweep, dbl))
    raise ValueError(f"SID_TYPE = {params['SID_TYPE']} is not 0 (sweep), 1 (doublet) or 2 (both)")


def mix_from_params(params, n_channels: int) -> tuple[tuple[int, float], ...]:
    """((channel, sign), ...) the signal is added to, from ``SID_CHAN``, ``SID_MIX``, ``SID_CHAN2``.

    Raises ValueError naming the parameter when a channel is past ``n_channels - 1``,
    ``SID_MIX`` is not 0/1/2, or the two channels of a mix are the same.
    """
    ch = int(round(params["SID_CHAN"]))
    if not 0 <= ch < n_channels:
        raise ValueError(f"SID_CHAN {ch} > last channel {n_channels - 1}")
    mix = int(round(params["SID_MIX"]))
    if mix == MIX_SINGLE:
        return ((ch, 1.0),)
    if mix not in (MIX_SUM, MIX_DIFF):
        raise ValueError(f"SID_MIX = {params['SID_MIX']} is not 0 (single), 1 (sum) or 2 (difference)")
    ch2 = int(round(params["SID_CHAN2"]))
    if not 0 <= ch2 < n_channels:
        raise ValueError(f"SID_CHAN2 {ch2} > last channel {n_channels - 1}")
    if ch2 == ch:
        raise ValueError(f"SID_MIX {mix} needs SID_CHAN2 != SID_CHAN (both {ch})")
    return ((ch, 1.0), (ch2, 1.0 if mix == MIX_SUM else -1.0))
