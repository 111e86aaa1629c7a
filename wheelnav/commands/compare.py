"""``wheelnav compare``: controllers against a reference, paired by episode (sign test on the events);
``--summary`` adds each controller's figures over the records read (several runs merged)."""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "episodes", nargs="+", metavar="FILE", help="JSON Lines files written by wheelnav evaluate --episodes-out"
    )
    parser.add_argument(
        "--reference",
        default="classical",
        metavar="CONTROLLER",
        help="the controller the others are paired against (default classical)",
    )
    parser.add_argument(
        "--summary",
        action="store_true",
        help="also each controller's figures over all its records, with 95 %% bootstrap "
        "intervals (the evaluation's table for runs split by seed)",
    )
    parser.add_argument("--json", action="store_true", help="print the comparisons as JSON")


def run(args: argparse.Namespace) -> int:
    from train.evaluation.evaluate import json_safe
    from train.evaluation.paired import (
        compare_all,
        load_episodes,
        markdown_table,
        summarise_records,
        summary_table,
    )

    records = load_episodes(args.episodes)
    comparisons = compare_all(records, args.reference)
    summary = summarise_records(records) if args.summary else None
    if args.json:
        pairs = [c.as_dict() for c in comparisons]
        print(json.dumps(pairs if summary is None else json_safe({"summary": summary, "comparisons": pairs}), indent=1))
    else:
        if summary is not None:
            print(summary_table(summary) + "\n")
        print(markdown_table(comparisons))
        print(
            "\nevents: episodes with a fall or collision; gained / lost: episodes where only the "
            "controller / only the reference had it; spells more / fewer: episodes where the controller "
            "took over the stick in more / fewer intervention spells; p: two-sided exact sign test"
        )
    return 0
