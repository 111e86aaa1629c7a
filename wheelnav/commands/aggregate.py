"""``wheelnav aggregate``: a recipe's training seeds as one figure: per seed and task (scenario) the paired
ratio of falls + collisions per km against the reference, the interquartile mean over seeds with its
stratified bootstrap interval, the probability of improvement over another recipe, and the median seed."""

from __future__ import annotations

import argparse
import fnmatch
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "episodes", nargs="+", metavar="FILE", help="JSON Lines files written by wheelnav evaluate --episodes-out"
    )
    parser.add_argument("--reference", default="classical", metavar="CONTROLLER", help="default classical")
    parser.add_argument(
        "--runs",
        default="learned@*",
        metavar="GLOB",
        help="controllers that are the recipe's training seeds (default learned@*: one model file each)",
    )
    parser.add_argument(
        "--versus", default=None, metavar="GLOB", help="another recipe's seeds: the probability of improvement over it"
    )
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap resamples (default 2000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the bootstrap (default 0)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def ratio_scores(records: list[dict], reference: str, runs: list[str], tasks: list[str]) -> dict[str, list[float]]:
    """Each run's paired ratio against ``reference`` on each task (scenario); ConfigError when one has none."""
    from classic.errors import ConfigError
    from train.evaluation.paired_ratio import paired_ratio

    out: dict[str, list[float]] = {}
    for run in runs:
        row = []
        for task in tasks:
            recs = [r for r in records if r["scenario"] == task and r["controller"] in (reference, run)]
            ratio = paired_ratio(recs, reference, run).ratio
            if ratio is None:
                raise ConfigError(f"{run} on {task}: the reference has no fall or collision, no ratio")
            row.append(ratio)
        out[run] = row
    return out


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from classic.errors import ConfigError
    from train.evaluation.aggregate import (
        iqm,
        median_run,
        probability_of_improvement,
        probability_of_improvement_ci,
        stratified_bootstrap_ci,
    )
    from train.evaluation.paired import load_episodes

    records = load_episodes(args.episodes)
    names = list(dict.fromkeys(r["controller"] for r in records))
    runs = [n for n in names if fnmatch.fnmatchcase(n, args.runs) and n != args.reference]
    if not runs:
        raise ConfigError(f"no controller matches --runs {args.runs!r} (have: {', '.join(names)})")
    tasks = sorted({r["scenario"] for r in records})
    scores = ratio_scores(records, args.reference, runs, tasks)
    matrix = np.array([scores[r] for r in runs])
    rng = np.random.default_rng(args.seed)
    result: dict = {
        "reference": args.reference,
        "tasks": tasks,
        "ratio_by_run": scores,
        "iqm": iqm(matrix),
        "iqm_ci": stratified_bootstrap_ci(matrix, iqm, rng, args.reps),
        "median_run": median_run({r: float(np.mean(v)) for r, v in scores.items()}),
    }
    if args.versus:
        other = [n for n in names if fnmatch.fnmatchcase(n, args.versus) and n != args.reference and n not in runs]
        if not other:
            raise ConfigError(f"no controller matches --versus {args.versus!r}")
        theirs = np.array(list(ratio_scores(records, args.reference, other, tasks).values()))
        # a lower ratio is better: improvement is P(ours < theirs)
        result["probability_of_improvement"] = probability_of_improvement(-matrix, -theirs)
        result["probability_of_improvement_ci"] = probability_of_improvement_ci(-matrix, -theirs, rng, args.reps)
        result["versus"] = other
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    print("| run | " + " | ".join(f"ratio on {t}" for t in tasks) + " |")
    print("|---" * (len(tasks) + 1) + "|")
    for r in runs:
        print(f"| {r} | " + " | ".join(f"{v:.2f}" for v in scores[r]) + " |")
    lo, hi = result["iqm_ci"]
    print(f"\nIQM of the ratio over {len(runs)} runs x {len(tasks)} tasks: {result['iqm']:.2f} [{lo:.2f}, {hi:.2f}]")
    if args.versus:
        plo, phi = result["probability_of_improvement_ci"]
        p = result["probability_of_improvement"]
        print(f"probability of improvement over {len(result['versus'])} runs: {p:.2f} [{plo:.2f}, {phi:.2f}]")
    print(f"median run (mean ratio over tasks; ship this one): {result['median_run']}")
    return 0
