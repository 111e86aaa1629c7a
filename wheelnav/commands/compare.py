"""``wheelnav compare``: controllers against a reference, paired by episode (sign test on the events)."""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("episodes", nargs="+", metavar="FILE",
                        help="JSON Lines files written by wheelnav evaluate --episodes-out")
    parser.add_argument("--reference", default="classical", metavar="CONTROLLER",
                        help="the controller the others are paired against (default classical)")
    parser.add_argument("--json", action="store_true", help="print the comparisons as JSON")


def run(args: argparse.Namespace) -> int:
    from train.paired import compare_all, load_episodes, markdown_table

    comparisons = compare_all(load_episodes(args.episodes), args.reference)
    if args.json:
        print(json.dumps([c.as_dict() for c in comparisons], indent=1))
    else:
        print(markdown_table(comparisons))
        print("\nevents: episodes with a fall or collision; gained / lost: episodes where only the "
              "controller / only the reference had it; p: two-sided exact sign test")
    return 0
