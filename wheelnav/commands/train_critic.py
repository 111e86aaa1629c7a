"""``wheelnav train-critic``: rollouts, labels and the supervised safety critic of the learned safety filter
(train/critic_rollouts.py, train/safety_critic.py); the model (``safety_filter.npz``) and a summary in
--out."""

from __future__ import annotations

import argparse
import dataclasses
import json
from datetime import datetime
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--episodes", type=int, default=None, metavar="N", help="rollouts (default 400)")
    parser.add_argument("--workers", type=int, default=None, metavar="K",
                        help="rollout processes (default 2)")
    parser.add_argument("--seed", type=int, default=None, metavar="S",
                        help="seed of the rollouts and the fit")
    parser.add_argument("--max-steps", type=int, default=None, metavar="N",
                        help="cut each rollout after N steps")
    parser.add_argument("--threshold", type=float, default=None, metavar="P",
                        help="risk above which the filter acts (default 0.5)")
    parser.add_argument("--epochs", type=int, default=None, metavar="N", help="passes over the data")
    parser.add_argument("--cf-weight", type=float, default=None, metavar="W",
                        help="total loss weight of the counterfactual rows against the behaviour rows' 1 "
                             "(default 1)")
    parser.add_argument("--speed-scales", default=None, metavar="S,S,...",
                        help="the filter's candidate speed scales in [0, 1] (default 1,0.7,0.4,0; 0 alone "
                             "with --turn-offsets 0: the filter stops the chair when it acts)")
    parser.add_argument("--turn-offsets", default=None, metavar="W,W,...",
                        help="the filter's candidate turn offsets, rad/s (default -0.6,-0.3,0,0.3,0.6)")
    parser.add_argument("--history-taus", default=None, metavar="T,T,...",
                        help="the critic also reads exponential averages of how the stack and the user "
                             "have been interacting over these time constants, s (default none)")
    parser.add_argument("--hold-s", type=float, default=None, metavar="S",
                        help="once the filter acts it refuses the stack's command for S seconds (default 0)")
    parser.add_argument("--rollouts", default=None, metavar="FILE.npz",
                        help="fit on these rollouts (a previous run's rollouts.npz) instead of collecting")
    parser.add_argument("--counterfactual", default=None, metavar="PROPOSAL.npz",
                        help="label the candidates by forking the simulator at the branch points this "
                             "filter's critic picks (train/counterfactual.py)")
    parser.add_argument("--before-events", default=None, metavar="ROLLOUTS.npz",
                        help="with --counterfactual: replay the episodes of this collection (same --episodes "
                             "and --seed) that had a fall or collision and branch at every step of the "
                             "3 s before it")
    parser.add_argument("--events-shield", choices=("on", "off", "any"), default="any",
                        help="with --before-events: only the episodes with the shield on / off")
    parser.add_argument("--option-s", type=float, default=None, metavar="S",
                        help="with --counterfactual: a branch drives its candidate for S seconds, then the "
                             "stack, up to the 2 s horizon (default 0.5; 2 = the candidate throughout)")
    parser.add_argument("--noise-levels", default=None, metavar="A,B,...",
                        help="exploration noise std per episode, drawn among these (default 0,0.15,0.4)")
    parser.add_argument("--shield-share", type=float, default=None, metavar="P",
                        help="share of rollouts with the shield on (default 0.5)")
    parser.add_argument("--extra-rollouts", default=None, metavar="FILE.npz[,FILE.npz...]",
                        help="fit on these saved rollouts too (previous runs' rollouts.npz, comma-separated)")
    parser.add_argument("--out", default=None, metavar="DIR", help="run directory (default runs/critic-DATE)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    from classic.errors import ConfigError
    from train.counterfactual import BranchConf
    from train.safety_critic import CriticConf, train_critic

    def numbers(flag: str, text: str | None) -> tuple[float, ...] | None:
        if text is None:
            return None
        try:
            out = tuple(float(v) for v in text.split(",") if v.strip())
        except ValueError as exc:
            raise ConfigError(f"{flag}: comma-separated numbers, not {text!r}") from exc
        if not out:
            raise ConfigError(f"{flag}: at least one number")
        return out

    noise = numbers("--noise-levels", args.noise_levels)
    overrides = {"episodes": args.episodes, "workers": args.workers, "seed": args.seed,
                 "max_steps": args.max_steps, "threshold": args.threshold, "epochs": args.epochs,
                 "noise_levels": noise, "shield_share": args.shield_share, "cf_weight": args.cf_weight,
                 "speed_scales": numbers("--speed-scales", args.speed_scales),
                 "turn_offsets_rad_s": numbers("--turn-offsets", args.turn_offsets),
                 "history_taus_s": numbers("--history-taus", args.history_taus), "hold_s": args.hold_s}
    conf = dataclasses.replace(CriticConf(), **{k: v for k, v in overrides.items() if v is not None})
    out = Path(args.out or f"runs/critic-{datetime.now():%Y%m%d-%H%M%S}")
    source = (f"the rollouts of {args.rollouts}" if args.rollouts else
              f"{conf.episodes} rollouts, {conf.workers} workers")
    print(f"wheelnav train-critic: {source}, seed {conf.seed} -> {out}", flush=True)
    branch = None
    if args.counterfactual is not None:
        if not Path(args.counterfactual).is_file():
            raise ConfigError(f"--counterfactual: no such file {args.counterfactual}")
        at_steps = ()
        if args.before_events is not None:
            from train.counterfactual import pre_event_steps
            from train.critic_rollouts import load_rollouts

            shield = {"on": True, "off": False, "any": None}[args.events_shield]
            at_steps = pre_event_steps(load_rollouts(args.before_events), stride=1, shield=shield)
            print(f"branching before the events of {len(at_steps)} episodes of {args.before_events}",
                  flush=True)
        option = {"option_s": args.option_s} if args.option_s is not None else {}
        branch = BranchConf(proposal=str(args.counterfactual), at_steps=at_steps, **option)
    elif args.before_events is not None or args.option_s is not None:
        raise ConfigError("--before-events and --option-s need --counterfactual PROPOSAL.npz")
    summary = train_critic(conf, out, rollouts_path=args.rollouts, progress=not args.no_progress,
                           branch=branch,
                           extra_rollouts=[f for f in (args.extra_rollouts or "").split(",") if f])
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return 0
