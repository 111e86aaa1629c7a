"""``wheelnav evaluate``: every controller on the same seeded episodes, metrics with bootstrap CIs."""

from __future__ import annotations

import argparse
import json
import time

from train.ray_backend import add_backend_arguments, check_backend_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--controllers",
        default="manual,classical,blend",
        metavar="A,B",
        help="comma-separated controllers (manual, classical, autonomous, blend, "
        "blend-confidence, learned, learned-noshield, ...; learned@MODEL and "
        "learned-noshield@MODEL run that model file)",
    )
    parser.add_argument(
        "--scenarios",
        default="thesis",
        metavar="thesis|city|NAME|FILE",
        help="thesis (the four §3.8 scenarios), city, scenario names or files, comma-separated",
    )
    parser.add_argument(
        "--users",
        default="cooperative",
        metavar="cooperative|impaired|FILE",
        help="cooperative preset, impaired (held-out pool), preset names or a YAML list",
    )
    parser.add_argument("--episodes", type=int, default=10, metavar="N", help="episodes per scenario (default 10)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="episode i uses seed S+i (default 0)")
    parser.add_argument(
        "--workers", type=int, default=None, metavar="K", help="worker processes (default: os.cpu_count())"
    )
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--plots", metavar="DIR", help="write trajectory figures and a comparison chart to DIR")
    parser.add_argument(
        "--trace",
        type=int,
        default=1,
        metavar="N",
        help="with --plots: trajectory figures of the first N episodes of each (default 1)",
    )
    parser.add_argument(
        "--episodes-out",
        metavar="FILE",
        help="also write one JSON line per episode (seed, success, the events that ended it, ...)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="with --episodes-out: skip the episodes its checkpoint (FILE.partial) already holds",
    )
    add_backend_arguments(parser, "--workers processes", "--workers")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument(
        "--no-last-line",
        action="store_true",
        help="leave out the chair's safety supervisor and final limiter (wheelenv.last_line; on by default): "
        "the records say last_line false and compare names the controllers NAME-nolastline",
    )


def run(args: argparse.Namespace) -> int:
    from train.evaluation.evaluate import EvalSpec, evaluate, resolve_controllers, resolve_scenarios, resolve_users
    from train.evaluation.records import format_table, json_safe, write_episodes

    spec = EvalSpec(
        controllers=resolve_controllers(args.controllers),
        scenarios=resolve_scenarios(args.scenarios),
        users=resolve_users(args.users),
        episodes=args.episodes,
        seed=args.seed,
        workers=args.workers,
        trace_episodes=args.trace if args.plots else 0,
        last_line=not args.no_last_line,
    )
    check_backend_arguments(args)
    t0 = time.perf_counter()
    report, results = evaluate(
        spec,
        progress=not args.no_progress,
        backend=args.backend,
        ray_address=args.ray_address,
        checkpoint=args.episodes_out,
        resume=args.resume,
    )
    report["wall_time_s"] = round(time.perf_counter() - t0, 2)
    if args.episodes_out:
        write_episodes(results, args.episodes_out)
    if args.plots:
        from train.evaluation.plots import write_plots

        report["plots"] = [str(p) for p in write_plots(report, results, args.plots)]
    if args.json:
        print(json.dumps(json_safe(report), indent=1))
    else:
        print(format_table(report))
        print(f"\nwall time {report['wall_time_s']:.1f} s")
        if args.plots:
            print(f"figures: {len(report['plots'])} in {args.plots}")
    return 0
