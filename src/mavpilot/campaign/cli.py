"""``mavpilot campaign SPEC``: Monte-Carlo campaigns from a TOML spec.

Kept free of numpy/Ray imports at module level so ``mavpilot --help`` stays
fast; :func:`main` imports the runner.
"""

from __future__ import annotations


def add_arguments(parser) -> None:
    """Declare the ``campaign`` subcommand's options on ``parser``."""
    parser.add_argument("spec", help="campaign spec (.toml); see docs/campaigns.md")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="output directory (default: campaigns/<spec name>)")
    parser.add_argument("--ray", default=None, metavar="ADDRESS",
                        help="run on Ray: 'local' (private instance), 'auto' (join or start), "
                             "or a cluster address (HOST:6379, ray://HOST:10001); default: a process pool")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help="pool processes, or CPUs of a Ray instance started here (default: all cores)")
    parser.add_argument("--runs", type=int, default=None, metavar="N", help="override the spec's runs per law")
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="override the spec's duration_s")
    parser.add_argument("--records", action="store_true", help="keep each flight record as runs/<id>/record.npz")
    parser.add_argument("--resume", action="store_true", help="keep finished runs of the same plan in --out")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--quiet", "-q", action="store_true", help="no per-run progress lines")


def main(args) -> int:
    """Run the campaign; exit 0 when every run finished, 1 if any run failed, 130 if interrupted."""
    import dataclasses
    import json
    import sys

    from mavpilot.campaign.results import format_summary, jsonable
    from mavpilot.campaign.runner import run_campaign
    from mavpilot.campaign.spec import SpecError, load_spec
    from mavpilot.cli import CliError

    try:
        spec = load_spec(args.spec)
        changes = {}
        if args.runs is not None:
            if args.runs < 1:
                raise SpecError(f"--runs must be >= 1, got {args.runs}")
            changes["runs"] = args.runs
        if args.duration is not None:
            if not args.duration > 0:
                raise SpecError(f"--duration must be > 0, got {args.duration}")
            changes["duration_s"] = args.duration
        if args.records:
            changes["save_records"] = True
        spec = dataclasses.replace(spec, **changes)
        if args.workers is not None and args.workers < 1:
            raise SpecError(f"--workers must be >= 1, got {args.workers}")
    except SpecError as exc:
        raise CliError(str(exc)) from None

    def progress(n_done: int, n_total: int, res: dict) -> None:
        if args.quiet:
            return
        m = res.get("metrics", {})
        extra = f"hover rms {m['hover_err_h_rms_m']:.3f} m" if "hover_err_h_rms_m" in m else res.get("error", "")
        print(f"[{n_done:4d}/{n_total}] {res['run_id']:16s} {res['status']:6s} {res['failsafe_outcome']:18s} "
              f"{res['wall_time_s']:6.1f} s  {extra}", file=sys.stderr, flush=True)

    out_dir = args.out or f"campaigns/{spec.name}"
    try:
        outcome = run_campaign(spec, out_dir, ray_address=args.ray, workers=args.workers,
                               resume=args.resume, plots=not args.no_plots, progress=progress)
    except SpecError as exc:
        raise CliError(str(exc)) from None
    if args.json:
        print(json.dumps(jsonable(outcome.summary), indent=1))
    else:
        s = outcome.summary
        print(f"campaign {spec.name}: {s['n_finished']}/{s['n_planned']} runs in {s['wall_time_s']:.1f} s "
              f"({s['runs_per_min']:.1f} runs/min, {s['executor']})")
        print(format_summary(s))
        for key, path in outcome.files.items():
            print(f"wrote {path}")
    if outcome.interrupted:
        print("interrupted: finished rows kept (rerun with --resume to complete)", file=sys.stderr)
        return 130
    return 1 if outcome.n_failed else 0
