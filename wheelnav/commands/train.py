"""``wheelnav train``: residual PPO on SharedControl-v0 (train/train.py), model and provenance in --out;
``--seeds 0,1,2,3,4`` trains the recipe once per seed, one after another, into ``--out/seed-S`` (one
failure-start set, collected once, shared by all), for ``wheelnav aggregate`` to judge as one recipe."""

from __future__ import annotations

import argparse
import json
from datetime import datetime
from pathlib import Path

from train.ray_backend import add_backend_arguments, check_backend_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config", default=None, metavar="FILE.yaml", help="training config (default train/configs/residual_ppo.yaml)"
    )
    parser.add_argument("--total-steps", type=int, default=None, metavar="N", help="env steps (overrides)")
    parser.add_argument("--n-envs", type=int, default=None, metavar="K", help="envs (env 0 here, others in workers)")
    parser.add_argument("--seed", type=int, default=None, metavar="S", help="training seed")
    parser.add_argument(
        "--seeds",
        type=_seed_list,
        default=None,
        metavar="S,S,...",
        help="train once per seed into --out/seed-S (sequentially; --resume continues each that has a checkpoint)",
    )
    parser.add_argument("--out", default=None, metavar="DIR", help="run directory (default runs/residual-DATE)")
    parser.add_argument("--resume", action="store_true", help="continue from the latest checkpoint in --out")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-validation", action="store_true", help="skip the held-out validation rounds")
    parser.add_argument(
        "--starts-only",
        action="store_true",
        help="collect (or check) the recipe's failure-start set into --out and stop; stopped, it goes on from there",
    )
    add_backend_arguments(parser, "env 0 here, the others in SubprocVecEnv workers", "--n-envs")


def _seed_list(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds: comma-separated integers, got {text!r}") from None
    if not seeds or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"--seeds: distinct integers, got {text!r}")
    return seeds


def run_seeds(
    conf, seeds: tuple[int, ...], out: Path, resume: bool, vec: str = "subproc", ray_address: str | None = None
) -> list[dict]:
    """The recipe ``conf`` trained once per seed into ``out/seed-S`` (``vec``, ``ray_address``: as
    :func:`train.train.train`); a failure-start set without a path is collected once into ``out``. Each
    seed's summary, in order."""
    import dataclasses

    from train.train import latest_checkpoint, train

    conf = shared_starts(conf, out)
    summaries = []
    for seed in seeds:
        run_dir = out / f"seed-{seed}"
        again = resume and latest_checkpoint(run_dir) is not None
        print(f"wheelnav train: seed {seed} -> {run_dir}{' (resumed)' if again else ''}", flush=True)
        run = train(dataclasses.replace(conf, seed=seed), run_dir, resume=again, vec=vec, ray_address=ray_address)
        summaries.append({"seed": seed, **run})
    return summaries


def shared_starts(conf, out: Path):
    """``conf`` with a failure-start set that has no path placed in ``out`` (shared by the seeds)."""
    import dataclasses

    fs = conf.failure_starts
    if fs.share > 0.0 and fs.path is None:
        conf = dataclasses.replace(conf, failure_starts=dataclasses.replace(fs, path=str(out / "failure_starts.json")))
    return conf


def collect_starts(conf, out: Path) -> int:
    """``--starts-only``: the recipe's failure-start set collected into ``out`` (or checked if present)."""
    from classic.errors import ConfigError
    from train.failure_starts import load_starts, prepare_starts

    if conf.failure_starts.share <= 0.0:
        raise ConfigError("--starts-only: the recipe asks for no failure starts (failure_starts.share is 0)")
    conf = prepare_starts(shared_starts(conf, out), out)
    starts = load_starts(conf.failure_starts.path, conf)
    kinds = {k: sum(s.event == k for s in starts) for k in ("fall", "collision")}
    print(
        f"wheelnav train: {len(starts)} failure starts ({kinds['fall']} falls, {kinds['collision']} collisions) "
        f"in {conf.failure_starts.path}",
        flush=True,
    )
    return 0


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from classic.errors import ConfigError
    from train.train import load_conf, train

    conf = load_conf(args.config, total_steps=args.total_steps, n_envs=args.n_envs, seed=args.seed)
    if args.no_progress:
        conf = dataclasses.replace(conf, progress_bar=False)
    if args.no_validation:
        conf = dataclasses.replace(conf, validation=dataclasses.replace(conf.validation, every_steps=0))
    if args.resume and not args.out:
        raise ConfigError("--resume needs --out (the run directory to continue)")
    if args.seeds is not None and args.seed is not None:
        raise ConfigError("give --seed or --seeds, not both")
    out = Path(args.out or f"runs/residual-{datetime.now():%Y%m%d-%H%M%S}")
    check_backend_arguments(args)
    if args.starts_only:
        return collect_starts(conf, out)
    vec = "ray" if args.backend == "ray" else "subproc"
    if args.seeds is not None:
        print(f"wheelnav train: {conf.total_steps} steps x {len(args.seeds)} seeds -> {out}", flush=True)
        summaries = run_seeds(conf, args.seeds, out, args.resume, vec, args.ray_address)
        (out / "seeds.json").write_text(json.dumps(summaries, indent=2))
        print(json.dumps(summaries, indent=2))
        return 0
    print(f"wheelnav train: {conf.total_steps} steps, {conf.n_envs} envs, seed {conf.seed} -> {out}", flush=True)
    summary = train(conf, out, resume=args.resume, vec=vec, ray_address=args.ray_address)
    print(json.dumps(summary, indent=2))
    return 0
