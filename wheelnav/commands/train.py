"""``wheelnav train``: residual PPO on SharedControl-v0 (train/train.py), model and provenance in --out."""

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
    parser.add_argument("--n-envs", type=int, default=None, metavar="K", help="SubprocVecEnv workers")
    parser.add_argument("--seed", type=int, default=None, metavar="S", help="training seed")
    parser.add_argument("--out", default=None, metavar="DIR", help="run directory (default runs/residual-DATE)")
    parser.add_argument("--resume", action="store_true", help="continue from the latest checkpoint in --out")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-validation", action="store_true", help="skip the held-out validation rounds")
    add_backend_arguments(parser, "SubprocVecEnv workers", "--n-envs")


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
    out = Path(args.out or f"runs/residual-{datetime.now():%Y%m%d-%H%M%S}")
    print(f"wheelnav train: {conf.total_steps} steps, {conf.n_envs} envs, seed {conf.seed} -> {out}", flush=True)
    check_backend_arguments(args)
    vec = "ray" if args.backend == "ray" else "subproc"
    summary = train(conf, out, resume=args.resume, vec=vec, ray_address=args.ray_address)
    print(json.dumps(summary, indent=2))
    return 0
