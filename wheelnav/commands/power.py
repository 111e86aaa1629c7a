"""``wheelnav power``: the odds of passing the safety test (half the reference's events per km), from its records."""

from __future__ import annotations

import argparse
import json


def _floats(text: str) -> tuple[float, ...]:
    return tuple(float(x) for x in text.split(",") if x.strip())


def _ints(text: str) -> tuple[int, ...]:
    return tuple(int(x) for x in text.split(",") if x.strip())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "episodes_files", nargs="+", metavar="FILE", help="JSON Lines files written by wheelnav evaluate --episodes-out"
    )
    parser.add_argument(
        "--reference",
        default="classical",
        metavar="CONTROLLER",
        help="the controller whose records model both runs (default classical)",
    )
    parser.add_argument(
        "--ratios",
        type=_floats,
        default=(0.5, 0.4, 0.3, 0.2, 0.1, 0.0),
        help="candidate events / reference events, comma-separated (default 0.5,...,0)",
    )
    parser.add_argument(
        "--episodes",
        type=_ints,
        default=(200, 400, 800),
        help="episodes per controller, comma-separated (default 200,400,800)",
    )
    parser.add_argument("--trials", type=int, default=200, help="simulated evaluations per cell (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the resampling (default 0)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def run(args: argparse.Namespace) -> int:
    from classic.errors import ConfigError
    from train.evaluation.paired import load_episodes
    from train.evaluation.power import PowerConf, event_rows, format_table, pass_probability

    records = [r for r in load_episodes(args.episodes_files) if r["controller"] == args.reference]
    if not records:
        raise ConfigError(f"no episodes of controller {args.reference!r} in {', '.join(args.episodes_files)}")
    conf = PowerConf(ratios=args.ratios, episodes=args.episodes, trials=args.trials, seed=args.seed)
    result = pass_probability(event_rows(records), conf)
    print(json.dumps(result, indent=1) if args.json else format_table(result))
    return 0
