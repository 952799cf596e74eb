#!/usr/bin/env python3
"""Benchmark multi-vehicle SITL: how many helicopters run at >= 1x real time.

For each team size N of ``--sizes``, start ``mavpilot sitl --count N``
flat out (``--speedup 0``, lockstep, one plant process, one autopilot host
per core by default) with a ground station listening on the one shared UDP
port and decoding everything, and measure simulated seconds per wall
second on the plant's clock (every vehicle's ``time_boot_ms`` is the
plant's lockstep clock) over ``--seconds`` of wall time, after the team
is up. Median of ``--runs`` runs per size. Prints the table and the
largest N whose median is >= 1x.

    python tools/bench_team.py [--sizes 10,20,30,40,50,60] [--runs 3] [--seconds 10]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from mavpilot.sitl_harness import start_team  # noqa: E402


def speed_run(n: int, seconds: float, log_dir: Path, hosts: int | None, startup_s: float = 300.0) -> tuple[float, int]:
    """(sim s per wall s, vehicles heard) for one team of ``n`` helicopters."""
    s = start_team(log_dir, count=n, speedup=0, hosts=hosts)
    try:
        m = mavutil.mavlink_connection(s.url(), source_system=246, source_component=190)
        heard: set[int] = set()
        deadline = time.monotonic() + startup_s
        while len(heard) < n:  # the team is up when every sysid was heard
            if time.monotonic() > deadline or s.proc.poll() is not None:
                raise RuntimeError(f"only {len(heard)}/{n} vehicles heard:\n{s.log()[-3000:]}")
            msg = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if msg is not None:
                heard.add(msg.get_srcSystem())
        first = last = None
        wall0 = time.monotonic()
        while time.monotonic() - wall0 < seconds:
            msg = m.recv_match(blocking=True, timeout=0.5)
            if msg is None or not hasattr(msg, "time_boot_ms"):
                continue
            now = (msg.time_boot_ms, time.monotonic())
            if first is None:
                first = now
            last = now
        m.close()
        if first is None or last[1] <= first[1]:
            raise RuntimeError(f"no clock readings:\n{s.log()[-3000:]}")
        return (last[0] - first[0]) / 1000.0 / (last[1] - first[1]), len(heard)
    finally:
        s.stop()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="10,20,30,40,50,60", help="team sizes to try, comma separated")
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--seconds", type=float, default=10.0, help="wall seconds measured per run")
    p.add_argument("--hosts", type=int, default=None, help="autopilot host processes (default: one per core)")
    args = p.parse_args(argv)
    log_dir = Path(tempfile.mkdtemp(prefix="bench_team_"))
    print(f"helicopter teams flat out (lockstep), ground station on the shared UDP port; "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    print("      N   median x real time   runs")
    best = 0
    for n in (int(x) for x in args.sizes.split(",")):
        ratios = [speed_run(n, args.seconds, log_dir, args.hosts)[0] for _ in range(args.runs)]
        med = statistics.median(ratios)
        print(f"  {n:5d}   {med:8.2f}x            " + ", ".join(f"{r:.2f}" for r in ratios), flush=True)
        if med >= 1.0:
            best = max(best, n)
    print(f"\nhelicopters at >= 1x real time: {best} (largest size tried with median >= 1x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
