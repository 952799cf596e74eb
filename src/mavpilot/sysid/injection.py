"""SYSTEMID's on-board injection stage: the ``SID_*`` excitation added after the law.

The signals themselves and the ``SID_*`` parameters are in
:mod:`mavpilot.sysid.excitation`; :class:`ExcitationStage` runs them in the
autopilot's tick (see :class:`mavpilot.autopilot.Autopilot`).
"""

from __future__ import annotations

import numpy as np

from mavpilot.commander.status import SEV_INFO, SEV_WARNING, CommanderStatus
from mavpilot.params import ParamStore
from mavpilot.sysid import excitation
from mavpilot.topics import ActuatorControls, VehicleState


class ExcitationStage:
    """SYSTEMID's injection: the ``SID_*`` signal on one actuator (or a mix of two), after the law.

    The signal (:func:`mavpilot.sysid.excitation.from_params`) starts at
    the tick the mode is entered (t = 0 of the signal; its lead-in is the
    rest before it), and is read from the parameters at that moment, so a
    script sets ``SID_*`` and then changes mode. Leaving the mode, a
    failsafe, or disarming stops it. When the signal ends the mode keeps
    holding with nothing added. Announced as STATUSTEXT ``SYSID start ch N``
    (``ch N+M`` / ``ch N-M`` for a mix), ``SYSID done`` (or ``SYSID stopped: why``).

    ``SID_MIX`` (ArduCopter's ``SID_AXIS`` in spirit) picks what is excited:
    0 ``SID_CHAN`` alone, 1 the sum (+s on ``SID_CHAN`` and ``SID_CHAN2``),
    2 the difference (+s, -s); on the elevon wing 1 is a pure pitch (dA)
    and 2 a pure roll (dD) input. Each channel is clipped to its limits; the
    logged injection is (``SID_CHAN``, s).

    ``SID_OPEN 1`` opens the loop on the injected channel (and the
    ``SID_OPEN_MSK`` channels) after the first lead-in: they send their trim
    (the mean of the law's output over the lead-in, flown closed loop) plus
    the signal, so the loop neither cancels the signal's low frequencies
    nor feeds sensor noise into the input. It needs the attitude (``state``)
    and stops the run when |roll| or |pitch| exceeds ``SID_OPEN_DEG`` or the
    attitude turns invalid. The law keeps running meanwhile and its
    integrators and holds see the open-loop errors, so when an open-loop run
    ends the stage sends the trim for that tick and :meth:`pop_law_reset`
    says once that the law must be reset (re-capturing its holds) before its
    next update.

    Parameters
    ----------
    params : ParamStore
        Holds the ``SID_*`` parameters.
    lo, hi : array
        Actuator limits (vehicle-file order), for the clip.
    """

    def __init__(self, params: ParamStore, lo, hi) -> None:
        self.params = params
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self.signal = None
        self.channel = -1
        self.mix: tuple[tuple[int, float], ...] = ()  # (channel, sign) the signal is added to
        self._t0_us = 0
        self._entry: int | None = None  # mode entry that started (or refused) the run
        self._open: np.ndarray | None = None  # channels held at trim (SID_OPEN), else None
        self._lead_s = 0.0
        self._trim_sum, self._trim_n = np.zeros(self.lo.size), 0
        self._bound_deg = 0.0
        self._law_reset = False
        self.messages: list[tuple[int, str]] = []

    @property
    def active(self) -> bool:
        return self.signal is not None

    def pop_messages(self) -> list[tuple[int, str]]:
        """(MAV_SEVERITY, text) announcements since the last call (the commander's habit)."""
        out, self.messages = self.messages, []
        return out

    def pop_law_reset(self) -> bool:
        """True once after an open-loop run ended: reset the law before its next update."""
        due, self._law_reset = self._law_reset, False
        return due

    def update(self, t_us: int, status: CommanderStatus, controls: ActuatorControls, sysid_mode: int,
               state: VehicleState | None = None) -> tuple[ActuatorControls, tuple[int, float] | None]:
        """(controls with the injection, (channel, value) or None) for this tick.

        ``state`` (the estimator's, for the ``SID_OPEN`` attitude bound) may be
        None when no open-loop run is asked for.
        """
        in_mode = status.custom_mode == sysid_mode and status.armed and not status.failsafes
        if not in_mode:
            if self.active:
                why = ("left SYSTEMID" if status.custom_mode != sysid_mode
                       else "disarmed" if not status.armed else "failsafe " + ",".join(sorted(status.failsafes)))
                self._stop(SEV_WARNING, f"SYSID stopped: {why}")
            if status.custom_mode != sysid_mode:
                self._entry = None
            return controls, None
        if self._entry != status.mode_entry_count and not self.active:
            self._entry = status.mode_entry_count
            self._start(t_us, state)
        if not self.active:
            return controls, None
        t_s = (t_us - self._t0_us) * 1e-6
        c = np.array(controls.controls, dtype=float)
        if t_s >= self.signal.duration_s:
            self._stop(SEV_INFO, "SYSID done")
            return self._trim_controls(controls, c), None
        if self._open is not None:
            if t_s < self._lead_s or not self._trim_n:  # closed loop: average the law's output as the trim
                self._trim_sum += c
                self._trim_n += 1
            else:
                why = self._open_bound(state)
                if why:
                    self._stop(SEV_WARNING, f"SYSID stopped: open loop {why}")
                    return self._trim_controls(controls, c), None
                c = self._trim_controls(controls, c).controls
        v = float(self.signal.value(t_s))
        for ch, sign in self.mix:
            c[ch] = min(max(c[ch] + sign * v, self.lo[ch]), self.hi[ch])
        return ActuatorControls(controls.timestamp_us, c, controls.armed), (self.channel, v)

    def _trim_controls(self, controls: ActuatorControls, c: np.ndarray) -> ActuatorControls:
        """``controls`` with the open-loop channels at their trim (unchanged when closed loop)."""
        if self._open is None or not self._trim_n:
            return controls
        c = np.array(c, dtype=float)
        c[self._open] = (self._trim_sum / self._trim_n)[self._open]
        return ActuatorControls(controls.timestamp_us, c, controls.armed)

    def _open_bound(self, state: VehicleState | None) -> str:
        """Why the open loop must stop now ('' while the attitude is inside SID_OPEN_DEG)."""
        if state is None or not state.attitude_valid:
            return "attitude not valid"
        roll, pitch = np.degrees(np.asarray(state.euler_rad, float)[:2])
        for name, a in (("roll", roll), ("pitch", pitch)):
            if not abs(a) <= self._bound_deg:  # NaN stops too
                return f"{name} {a:.1f} deg > SID_OPEN_DEG {self._bound_deg:g}"
        return ""

    def _start(self, t_us: int, state: VehicleState | None = None) -> None:
        try:
            mix = excitation.mix_from_params(self.params, self.lo.size)
            signal = excitation.from_params(self.params)
        except ValueError as exc:
            self.messages.append((SEV_WARNING, f"SYSID: {exc}"))
            return
        self._open = None
        if self.params["SID_OPEN"] >= 0.5:
            if state is None:
                self.messages.append((SEV_WARNING, "SYSID: SID_OPEN needs the attitude (no state given)"))
                return
            mask = int(round(self.params["SID_OPEN_MSK"]))
            for ch, _ in mix:
                mask |= 1 << ch
            self._open = np.array([bool(mask >> k & 1) for k in range(self.lo.size)])
            self._lead_s = float(getattr(signal.parts[0] if hasattr(signal, "parts") else signal, "lead_s", 0.0))
            self._trim_sum, self._trim_n = np.zeros(self.lo.size), 0
            self._bound_deg = float(self.params["SID_OPEN_DEG"])
        self.signal, self.mix, self.channel, self._t0_us = signal, mix, mix[0][0], int(t_us)
        chans = str(mix[0][0]) + "".join(("+" if sign > 0 else "-") + str(ch) for ch, sign in mix[1:])
        self.messages.append((SEV_INFO, f"SYSID start ch {chans}" + (" open loop" if self._open is not None else "")))

    def _stop(self, severity: int, text: str) -> None:
        self.signal = None
        self._law_reset = self._law_reset or self._open is not None
        self.messages.append((severity, text))
