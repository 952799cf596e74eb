"""SYSTEMID's injection stage: the signal after the law, clipping, stops, the open-loop option."""

from __future__ import annotations

import numpy as np
import pytest

from mavpilot.commander import status as st
from mavpilot.params import ParamStore
from mavpilot.sysid import excitation
from mavpilot.sysid.injection import ExcitationStage
from mavpilot.topics import ActuatorControls, ControlMode, VehicleState


def _status(mode: int, entry: int = 1, armed: bool = True, failsafes=frozenset()) -> st.CommanderStatus:
    return st.CommanderStatus(0, armed, mode, "X", ControlMode(0, armed, True, True, True, True),
                              st.NavMode.HOLD, st.LANDED_IN_AIR, frozenset(failsafes), True, (), entry)


def _stage(**sid):
    p = ParamStore(excitation.param_defs())
    for k, v in {"SID_TYPE": 1, "SID_AMP": 0.2, "SID_DBL_S": 1.0, "SID_LEAD_S": 0.5,
                 "SID_TAIL_S": 1.0, "SID_CHAN": 1, **sid}.items():
        p.set(k, v)
    return ExcitationStage(p, [-1.0] * 4, [1.0] * 4)


def _run(stage, mode, t0_s, t1_s, trim=0.0, entry=1, **kw):
    out = []
    for t_s in np.arange(t0_s, t1_s, 0.02):
        c = ActuatorControls(int(t_s * 1e6), np.full(4, trim), True)
        c2, inj = stage.update(int(round(t_s * 1e6)), _status(mode, entry, **kw), c, 25)
        out.append((t_s, c2.controls.copy(), inj))
    return out


def test_doublet_added_after_the_law_on_the_chosen_channel_then_done():
    s = _stage()
    rows = _run(s, 25, 10.0, 14.0, trim=0.1)
    assert s.messages[0] == (st.SEV_INFO, "SYSID start ch 1")
    u = np.array([r[1] for r in rows])
    t = np.array([r[0] for r in rows])
    assert np.allclose(u[:, [0, 2, 3]], 0.1)                   # other channels untouched
    assert u[(t > 10.6) & (t < 11.4), 1] == pytest.approx(0.3)  # +a after the 0.5 s lead
    assert u[(t > 11.6) & (t < 12.4), 1] == pytest.approx(-0.1)
    assert (st.SEV_INFO, "SYSID done") in s.messages           # 3.5 s signal ended
    assert rows[-1][2] is None and np.allclose(u[-1], 0.1)     # keeps holding, nothing added
    assert rows[5][2] == (1, 0.0)                              # lead-in logged as injection 0


def test_injection_is_clipped_and_stops_when_leaving_or_failsafe():
    s = _stage(SID_AMP=0.5)
    rows = _run(s, 25, 0.0, 1.2, trim=0.8)
    assert max(r[1][1] for r in rows) == pytest.approx(1.0)     # clipped to the actuator max
    _run(s, 5, 1.2, 1.3)
    assert s.messages[-1] == (st.SEV_WARNING, "SYSID stopped: left SYSTEMID") and not s.active
    s2 = _stage()
    _run(s2, 25, 0.0, 0.1)
    _run(s2, 25, 0.1, 0.2, failsafes={"gps"})
    assert "failsafe gps" in s2.messages[-1][1]
    # no restart in the same mode entry; a new entry restarts
    _run(s2, 25, 0.2, 0.3)
    assert not s2.active
    _run(s2, 25, 0.3, 0.4, entry=2)
    assert s2.active


def test_bad_channel_or_parameters_are_announced_not_raised():
    s = _stage(SID_CHAN=7)
    rows = _run(s, 25, 0.0, 0.1)
    assert rows[-1][2] is None and "SID_CHAN 7" in s.messages[0][1]
    s = _stage(SID_TYPE=0, SID_T_S=5.0, SID_F0_HZ=0.2)  # 2 long periods of 5 s do not fit in 5 s
    _run(s, 25, 0.0, 0.1)
    assert s.messages[0][1].startswith("SYSID: sweep_s")


def _state(roll_deg=0.0, pitch_deg=0.0, valid=True):
    return VehicleState(0, np.radians([roll_deg, pitch_deg, 0.0]), np.zeros(3), np.zeros(3), np.zeros(3),
                        attitude_valid=valid)


def _run_open(stage, t0_s, t1_s, law, state=None):
    """Like _run in SYSTEMID, with ``law(t_s)`` the law's output on every channel and a state."""
    out = []
    for t_s in np.arange(t0_s, t1_s, 0.02):
        c = ActuatorControls(int(t_s * 1e6), np.full(4, law(t_s)), True)
        c2, inj = stage.update(int(round(t_s * 1e6)), _status(25), c, 25,
                               state=state(t_s) if callable(state) else state)
        out.append((t_s, c2.controls.copy(), inj))
    return out


def test_open_loop_holds_the_lead_in_mean_plus_the_signal_then_asks_for_a_law_reset():
    s = _stage(SID_OPEN=1, SID_OPEN_MSK=1, SID_LEAD_S=1.0)
    law = lambda t: 0.1 + 0.05 * np.sin(2 * np.pi * 5 * t) if t < 1.0 else 0.5 + t  # noqa: E731
    rows = _run_open(s, 0.0, 6.0, law, _state(3.0, -2.0))
    t, u = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
    assert s.messages[0] == (st.SEV_INFO, "SYSID start ch 1 open loop")
    lead = t < 1.0
    assert np.allclose(u[lead, 1], [law(x) for x in t[lead]])  # closed loop during the lead-in
    hold = (t > 1.1) & (t < 2.0)
    assert u[hold, 0] == pytest.approx(0.1, abs=1e-3)            # SID_OPEN_MSK channel 0 at the trim
    assert u[hold, 1] == pytest.approx(0.1 + 0.2, abs=1e-3)      # trim + doublet, the law's 1.5+ ignored
    assert np.allclose(u[hold, 2], [law(x) for x in t[hold]])   # other channels stay closed loop
    assert (st.SEV_INFO, "SYSID done") in s.messages
    done = [i for i, r in enumerate(rows) if r[2] is None and t[i] > 1.0][0]
    assert u[done, 1] == pytest.approx(0.1, abs=1e-3)            # the last tick sends the trim, no jump
    assert s.pop_law_reset() and not s.pop_law_reset()


def test_open_loop_stops_outside_the_attitude_bound_and_without_a_state():
    s = _stage(SID_OPEN=1, SID_OPEN_DEG=10.0, SID_LEAD_S=0.5)
    rows = _run_open(s, 0.0, 2.0, lambda t: 0.0, lambda t: _state(roll_deg=8.0 * t))
    assert s.messages[-1] == (st.SEV_WARNING, "SYSID stopped: open loop roll 10.1 deg > SID_OPEN_DEG 10")
    stop = [r[0] for r in rows if r[2] is None][0]
    assert stop == pytest.approx(1.26, abs=0.03) and s.pop_law_reset()
    s = _stage(SID_OPEN=1, SID_LEAD_S=0.5)
    _run_open(s, 0.0, 1.0, lambda t: 0.0, lambda t: _state(pitch_deg=-3.0, valid=t < 0.7))
    assert s.messages[-1] == (st.SEV_WARNING, "SYSID stopped: open loop attitude not valid")
    s = _stage(SID_OPEN=1)
    rows = _run(s, 25, 0.0, 0.2)                                 # no state: refused, nothing injected
    assert s.messages == [(st.SEV_WARNING, "SYSID: SID_OPEN needs the attitude (no state given)")]
    assert all(r[2] is None for r in rows) and not s.pop_law_reset()
    s = _stage()                                                 # closed loop: no reset asked
    _run(s, 25, 0.0, 4.0)
    assert (st.SEV_INFO, "SYSID done") in s.messages and not s.pop_law_reset()


def test_sum_and_difference_mix_inject_on_two_channels_with_signs_each_clipped():
    s = _stage(SID_MIX=1, SID_CHAN=0, SID_CHAN2=1)
    rows = _run(s, 25, 0.0, 3.5, trim=0.1)
    t, u = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
    assert s.messages[0] == (st.SEV_INFO, "SYSID start ch 0+1")
    plus = (t > 0.6) & (t < 1.4)
    assert np.allclose(u[plus, 0], 0.3) and np.allclose(u[plus, 1], 0.3)   # same sign: pitch dA
    assert np.allclose(u[:, [2, 3]], 0.1)
    assert rows[40][2] == (0, pytest.approx(0.2))                         # logged as (SID_CHAN, s)
    s = _stage(SID_MIX=2, SID_CHAN=0, SID_CHAN2=1, SID_AMP=0.5)
    rows = _run(s, 25, 0.0, 4.0, trim=0.8)
    t, u = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
    assert s.messages[0] == (st.SEV_INFO, "SYSID start ch 0-1")
    plus, minus = (t > 0.6) & (t < 1.4), (t > 1.6) & (t < 2.4)
    assert np.allclose(u[plus, 0], 1.0) and np.allclose(u[plus, 1], 0.3)    # +s clipped, -s not
    assert np.allclose(u[minus, 0], 0.3) and np.allclose(u[minus, 1], 1.0)
    assert (st.SEV_INFO, "SYSID done") in s.messages


def test_mix_parameter_errors_are_announced_and_open_loop_holds_both_channels():
    for sid, text in (({"SID_MIX": 1, "SID_CHAN2": 1}, "SID_CHAN2 != SID_CHAN"),
                      ({"SID_MIX": 2, "SID_CHAN2": 9}, "SID_CHAN2 9 > last channel 3"),
                      ({"SID_MIX": 2, "SID_CHAN": 4}, "SID_CHAN 4 > last channel 3")):
        s = _stage(**sid)
        rows = _run(s, 25, 0.0, 0.1)
        assert text in s.messages[0][1] and all(r[2] is None for r in rows), s.messages
    assert excitation.mix_from_params(ParamStore(excitation.param_defs()), 4) == ((0, 1.0),)  # default
    with pytest.raises(ValueError, match="SID_MIX = 3"):
        excitation.mix_from_params({"SID_CHAN": 0, "SID_CHAN2": 1, "SID_MIX": 3}, 4)
    s = _stage(SID_MIX=2, SID_CHAN=1, SID_CHAN2=3, SID_OPEN=1, SID_LEAD_S=1.0)
    rows = _run_open(s, 0.0, 2.0, lambda t: 0.1 if t < 1.0 else 0.9, _state())
    u = np.array([r[1] for r in rows])
    assert s.messages[0] == (st.SEV_INFO, "SYSID start ch 1-3 open loop")
    assert u[60, 1] == pytest.approx(0.3) and u[60, 3] == pytest.approx(-0.1)  # trim +- s, law ignored
    assert u[60, 0] == pytest.approx(0.9)                                   # not in the mix: closed loop
