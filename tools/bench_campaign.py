#!/usr/bin/env python3
"""Campaign throughput: runs per minute on the local process pool and on a local Ray instance.

Each repetition flies the same small campaign (hover under gusts, both
helicopter laws, ``--runs`` per law, ``--duration`` simulated seconds);
the median of ``--reps`` repetitions is printed. Ray is started once
before timing (its start-up cost is printed separately)::

    python tools/bench_campaign.py --runs 10 --duration 30 --reps 3
"""

from __future__ import annotations

import argparse
import logging
import os
import statistics
import sys
import tempfile
import time

from mavpilot.campaign.runner import run_campaign
from mavpilot.campaign.spec import parse_spec


def bench_spec(runs: int, duration_s: float):
    return parse_spec({"name": "bench", "vehicle": "heli", "laws": ["cascaded", "lqg"], "scenario": "hover",
                       "runs": runs, "base_seed": 1, "duration_s": duration_s, "measure_from_s": 5.0,
                       "vary": {"gusts_max_m_s": {"uniform": [0.0, 1.5]}}})


def timed(spec, reps: int, **kw) -> list[float]:
    """Runs per minute of each repetition."""
    rates = []
    for _ in range(reps):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            out = run_campaign(spec, d, plots=False, **kw)
            dt = time.perf_counter() - t0
        if out.n_failed:
            raise SystemExit(f"{out.n_failed} runs failed: {out.rows[0].get('error')}")
        rates.append(60.0 * len(out.rows) / dt)
    return rates


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20, help="runs per law per repetition")
    ap.add_argument("--duration", type=float, default=30.0, help="simulated seconds per run")
    ap.add_argument("--reps", type=int, default=3, help="repetitions (median reported)")
    ap.add_argument("--workers", type=int, default=os.cpu_count(), help="pool processes / Ray CPUs")
    ap.add_argument("--no-ray", action="store_true", help="benchmark the pool only")
    args = ap.parse_args(argv)
    spec = bench_spec(args.runs, args.duration)
    n = 2 * args.runs
    print(f"{n} runs of {args.duration:g} s simulated per repetition, {args.workers} workers, "
          f"median of {args.reps}")

    pool = timed(spec, args.reps, workers=args.workers)
    print(f"process pool: {statistics.median(pool):7.1f} runs/min  (reps {', '.join(f'{r:.1f}' for r in pool)})")
    if not args.no_ray:
        import ray

        t0 = time.perf_counter()
        ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False,
                 logging_level=logging.WARNING)
        print(f"ray start-up: {time.perf_counter() - t0:.1f} s (not in the rates)")
        try:
            on_ray = timed(spec, args.reps, ray_address="auto")
        finally:
            ray.shutdown()
        print(f"ray local:    {statistics.median(on_ray):7.1f} runs/min  "
              f"(reps {', '.join(f'{r:.1f}' for r in on_ray)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
