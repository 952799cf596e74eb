#!/usr/bin/env python3
"""Fly SYSTEMID sweeps from a pymavlink script, one channel after another.

Start SITL (``mavpilot sitl --vehicle heli``), take off and hold (e.g.
``pymavlink_flight.py takeoff``), then::

    python tools/examples/sysid_flight.py --channels 0 1 2 3 --amp 0.1 0.1 0.05 0.08
    python tools/examples/sysid_flight.py --vehicle wing --channels 0 1 --amp 0.1 --f0 0.1 --sweep-s 90
    python tools/examples/sysid_flight.py --vehicle wing --channels 0 0 --mix 1 2 --amp 0.1 --f0 0.1

(the last: a pure pitch sweep, both elevons together, then a pure roll sweep,
opposite signs: ``SID_MIX`` 1 and 2 with ``SID_CHAN2`` = ``--chan2``, default 1).

For each channel: set the ``SID_*`` parameters (PARAM_SET), switch to
SYSTEMID (helicopter 25, wing 9: pymavlink's plane mode map does not list 9,
so the mode is set by number), wait for the vehicle's ``SYSID done``
STATUSTEXT, switch back to the hold mode (LOITER 5 / FBWB 6) and rest.
``--open 1`` flies the signal open loop (``SID_OPEN``, docs/sysid.md): keep
the amplitude small, the vehicle is not stabilised on those channels.
Any other mode change (from a ground station, or a failsafe) stops the
excitation; the script then stops too. Identify afterwards from the
autopilot's flight log with ``mavpilot sysid`` or tools/sysid_pipeline.py.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

MODES = {"heli": (25, 5), "wing": (9, 6)}  # (SYSTEMID, hold mode)


def set_param(m, name: str, value: float) -> None:
    m.mav.param_set_send(m.target_system, m.target_component, name.encode(), float(value),
                         mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    msg = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
    if msg is None or msg.param_id != name or abs(msg.param_value - value) > 1e-4 * max(1.0, abs(value)):
        raise RuntimeError(f"PARAM_SET {name} = {value} not confirmed ({msg})")


def set_mode(m, number: int) -> None:
    m.set_mode(number)
    hb = m.recv_match(type="HEARTBEAT", condition=f"HEARTBEAT.custom_mode == {number}", blocking=True, timeout=10)
    if hb is None:
        raise RuntimeError(f"vehicle did not enter mode {number}")


def run_channel(m, sysid: int, hold: int, ch: int, amp: float, sid: dict, timeout_s: float) -> None:
    for name, value in {**sid, "SID_CHAN": ch, "SID_AMP": amp}.items():
        set_param(m, name, value)
    set_mode(m, sysid)
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        msg = m.recv_match(type=["STATUSTEXT", "HEARTBEAT"], blocking=True, timeout=1)
        if msg is None:
            continue
        if msg.get_type() == "STATUSTEXT":
            print(msg.text)
            if msg.text.startswith("SYSID done"):
                break
            if msg.text.startswith("SYSID stopped") or msg.text.startswith("SYSID:"):
                raise RuntimeError(msg.text)
        elif msg.custom_mode != sysid and msg.get_srcSystem() == m.target_system:
            raise RuntimeError(f"left SYSTEMID (mode {msg.custom_mode})")
    else:
        raise RuntimeError(f"no 'SYSID done' within {timeout_s:.0f} s")
    set_mode(m, hold)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default="udpin:0.0.0.0:14550", help="pymavlink address")
    p.add_argument("--vehicle", choices=sorted(MODES), default="heli")
    p.add_argument("--channels", type=int, nargs="+", default=[0, 1, 2, 3])
    p.add_argument("--amp", type=float, nargs="+", default=[0.05], help="one, or one per channel")
    p.add_argument("--mix", type=int, nargs="+", default=[0], choices=(0, 1, 2),
                   help="SID_MIX, one or one per channel: 0 the channel alone, 1 sum, 2 difference with --chan2")
    p.add_argument("--chan2", type=int, default=1, help="SID_CHAN2: the mix's second channel")
    p.add_argument("--type", type=int, default=2, help="SID_TYPE: 0 sweep, 1 doublet, 2 both")
    p.add_argument("--f0", type=float, default=0.2)
    p.add_argument("--f1", type=float, default=2.0)
    p.add_argument("--sweep-s", type=float, default=60.0)
    p.add_argument("--lead-s", type=float, default=5.0)
    p.add_argument("--open", type=int, default=0, choices=(0, 1),
                   help="SID_OPEN: 1 flies the signal open loop after the lead-in (trim + signal)")
    p.add_argument("--open-mask", type=int, default=0,
                   help="SID_OPEN_MSK: further channels held at trim (bitmask; wing both elevons: 3)")
    p.add_argument("--open-deg", type=float, default=20.0, help="SID_OPEN_DEG: open-loop roll/pitch bound")
    p.add_argument("--rest-s", type=float, default=5.0, help="wall seconds in the hold mode between channels")
    p.add_argument("--timeout", type=float, default=600.0, help="wall seconds per channel")
    args = p.parse_args(argv)
    amps = args.amp * len(args.channels) if len(args.amp) == 1 else args.amp
    if len(amps) != len(args.channels):
        p.error("--amp takes one value or one per channel")
    mixes = args.mix * len(args.channels) if len(args.mix) == 1 else args.mix
    if len(mixes) != len(args.channels):
        p.error("--mix takes one value or one per channel")
    sid = {"SID_TYPE": args.type, "SID_F0_HZ": args.f0, "SID_F1_HZ": args.f1, "SID_T_S": args.sweep_s,
           "SID_LEAD_S": args.lead_s, "SID_OPEN": args.open, "SID_OPEN_MSK": args.open_mask,
           "SID_OPEN_DEG": args.open_deg, "SID_CHAN2": args.chan2}
    m = mavutil.mavlink_connection(args.connect, source_system=255)
    m.wait_heartbeat(timeout=30)
    sysid, hold = MODES[args.vehicle]
    try:
        for ch, amp, mix in zip(args.channels, amps, mixes):
            run_channel(m, sysid, hold, ch, amp, {**sid, "SID_MIX": mix}, args.timeout)
            time.sleep(args.rest_s)
    except RuntimeError as exc:
        print(f"sysid_flight: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
