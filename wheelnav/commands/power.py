"""``wheelnav power``: the odds of passing the safety test, from a reference's episode records: the
paired ratio test (default) or the older disjoint-interval test (``--test disjoint``)."""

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
    parser.add_argument(
        "--test",
        choices=("paired", "disjoint"),
        default="paired",
        help="paired: ratio per km <= 0.5 with the upper end of its interval over seeds < 1 (default); "
        "disjoint: issue 6's test (<= 0.5 x and the two 95 %% intervals disjoint)",
    )
    parser.add_argument(
        "--churn",
        type=float,
        default=0.3,
        help="paired test: share of the candidate's events on episodes where the reference has none "
        "(0: it only avoids the reference's events; default 0.3, run 8 against the stack)",
    )
    parser.add_argument(
        "--power", type=float, default=0.8, help="paired test: the pass probability 'episodes needed' asks for"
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
    if args.test == "disjoint":
        result = pass_probability(event_rows(records), conf)
        print(json.dumps(result, indent=1) if args.json else format_table(result))
        return 0
    from train.evaluation.power_paired import episodes_needed, format_paired_table, paired_pass_probability

    result = paired_pass_probability(event_rows(records), conf, churn=args.churn)
    result["episodes_needed"] = {
        float(r): {
            "pass": episodes_needed(result, r, args.power),
            "upper_below_1": episodes_needed(result, r, args.power, key="upper_below_1_probability"),
        }
        for r in conf.ratios
    }
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    print(format_paired_table(result))
    print(f"\nepisodes needed for P >= {args.power:g} (of the grid; '-' none of it): ratio: full test / upper end < 1")
    for r, need in result["episodes_needed"].items():
        print(f"  {r:g}: {need['pass'] or '-'} / {need['upper_below_1'] or '-'}")
    return 0
