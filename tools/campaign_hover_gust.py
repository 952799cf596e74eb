#!/usr/bin/env python3
"""Acceptance campaign: hover under gusts, cascaded vs LQG helicopter law, on Ray.

Runs examples/campaigns/hover_gust_200.toml (100 paired runs per law = 200
flights) on a local Ray instance (or ``--ray ADDRESS``, or ``--pool``),
writes the table, summary and plots, and prints the summary::

    python tools/campaign_hover_gust.py --out /tmp/hover_gust
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from mavpilot.campaign.results import format_summary
from mavpilot.campaign.runner import run_campaign
from mavpilot.campaign.spec import load_spec

SPEC = Path(__file__).resolve().parents[1] / "examples" / "campaigns" / "hover_gust_200.toml"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="campaigns/hover-gust-200", help="output directory")
    ap.add_argument("--ray", default="auto", metavar="ADDRESS", help="Ray address (default: auto)")
    ap.add_argument("--pool", action="store_true", help="use the local process pool instead of Ray")
    ap.add_argument("--workers", type=int, default=None, help="processes / CPUs (default: all cores)")
    ap.add_argument("--runs", type=int, default=None, help="runs per law (default: the spec's 100)")
    args = ap.parse_args(argv)

    spec = load_spec(SPEC)
    if args.runs:
        spec = dataclasses.replace(spec, runs=args.runs)

    def progress(n: int, total: int, res: dict) -> None:
        if n % 20 == 0 or n == total:
            print(f"  {n}/{total} runs done", file=sys.stderr, flush=True)

    out = run_campaign(spec, args.out, ray_address=None if args.pool else args.ray,
                       workers=args.workers, progress=progress)
    s = out.summary
    print(f"{spec.name}: {s['n_finished']}/{s['n_planned']} runs on {s['executor']} in "
          f"{s['wall_time_s']:.0f} s ({s['runs_per_min']:.1f} runs/min)")
    print(format_summary(s))
    for key in ("csv", "summary", "law_comparison"):
        print(f"wrote {out.files[key]}")
    return 130 if out.interrupted else (1 if out.n_failed else 0)


if __name__ == "__main__":
    sys.exit(main())
