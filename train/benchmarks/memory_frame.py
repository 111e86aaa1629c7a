"""``wheelnav bench memory-frame``: what the classical stack's drop memory loses to its odometry frame.

The stack keeps the drops and obstacles its tilted laser has passed in the odometry frame
(:attr:`classic.controller.ClassicalController.odometry_pose`: wheel odometry alone). The wheels slip
when an impaired user's stick jerks the chair about (``wheelnav bench slip``: 6-8 % of the turn), and a
remembered hole drifts away from the real one. This benchmark runs the classical stack on the held-out
impaired city episodes of ``wheelnav evaluate --users impaired --scenarios city`` (the same seeds, the
same worlds and users) with that frame taken, every tick, from:

* ``odometry``: the wheel odometry (the stack as it ships; the same episodes as ``wheelnav evaluate``);
* ``heading``: the odometry's position with the simulator's true heading (an ideal gyro, the upper
  bound of what one would give);
* ``pose``: the simulator's true pose (a frame that never drifts).

Only the memory's frame changes: the localiser, the navigator and the reflexes are the stack's. A sim
oracle, for deciding what a sensor would be worth, never a controller. Per frame it prints the events
(falls by kind, collisions) per km with a 95 % bootstrap interval over episodes, and the share of
episodes that reach the user's goal.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from classic.errors import ConfigError
from train.metrics import bootstrap_ci, per_km
from train.parallel import imap_progress

FRAMES = ("odometry", "heading", "pose")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", default=",".join(FRAMES),
                        help=f"comma-separated memory frames, of {', '.join(FRAMES)} (default all)")
    parser.add_argument("--episodes", type=int, default=20, help="episodes per frame (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode (default 0)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--max-steps", type=int, default=None,
                        help="cut each episode after this many 10 Hz ticks (default: its own time limit)")
    parser.add_argument("--episodes-out", default=None, help="also write one JSON line per episode here")


def align_frame(ctl, frame: str, truth: tuple[float, float, float]) -> None:
    """Set the controller's odometry frame (x m, y m, θ rad) for the tick about to run: unchanged
    (``odometry``), with the true heading (``heading``) or to the true pose (``pose``); ``truth`` is the
    true pose at the tick's start, which the tick's odometry then moves, as it moves the real frame.
    It writes the controller's private dead-reckoned pose: an oracle reaches inside, no controller may."""
    if frame == "pose":
        ctl._odo = tuple(truth)
    elif frame == "heading":
        ctl._odo = (ctl._odo[0], ctl._odo[1], truth[2])
    elif frame != "odometry":
        raise ConfigError(f"unknown memory frame {frame!r}; choose from {', '.join(FRAMES)}")


def run_episode(frame: str, seed: int, max_steps: int | None = None) -> dict:
    """One held-out impaired city episode of the classical stack with its memory frame from ``frame``."""
    from train.evaluate import _env, make_controller_policy

    env = _env("city", "heldout")
    policy = make_controller_policy("classical", env)
    _obs, info = env.reset(seed=seed)
    policy.reset(env.route, env.start_pose, env.t_s)
    ctl = policy.ctl
    truth = (env.start_pose.x_m, env.start_pose.y_m, env.start_pose.theta_rad)  # at the tick's start
    distance, steps, done = 0.0, 0, False
    while not done:
        align_frame(ctl, frame, truth)
        cmd = policy.step(env.frame)
        _obs, _r, terminated, truncated, info = env.step_command(cmd)
        distance += math.hypot(info["x_m"] - truth[0], info["y_m"] - truth[1])
        truth = (info["x_m"], info["y_m"], info["theta_rad"])
        steps += 1
        done = terminated or truncated or (max_steps is not None and steps >= max_steps)
    return {"frame": frame, "seed": seed, "events": list(info["events"]),
            "success": bool(info["reached_goal"]), "fall": bool(info["fall"]),
            "collision": bool(info["collision"]), "time_s": float(info["t_s"]), "distance_m": distance}


def _worker(job: tuple[str, int, int | None]) -> dict:
    return run_episode(*job)


def summarise(episodes: list[dict], seed: int = 0, n_boot: int = 2000) -> dict:
    """Per frame: km, falls by kind, collisions, events per km [95 % bootstrap over episodes], success."""
    out = {}
    for k, frame in enumerate(dict.fromkeys(e["frame"] for e in episodes)):
        mine = [e for e in episodes if e["frame"] == frame]
        ev = np.array([int(e["fall"] or e["collision"]) for e in mine], float)
        rows = np.stack([ev, [e["distance_m"] for e in mine]], axis=1)
        km = rows[:, 1].sum() / 1000.0
        kinds = [":".join(e["events"][0].split(":")[:2]) for e in mine if e["events"]]
        ci = bootstrap_ci(rows, per_km, np.random.default_rng([seed, k]), n_boot)
        out[frame] = {"episodes": len(mine), "km": float(km), "events": int(ev.sum()),
                      "by_kind": {kd: kinds.count(kd) for kd in sorted(set(kinds))},
                      "events_per_km": per_km(rows), "events_per_km_ci": list(ci),
                      "success": float(np.mean([e["success"] for e in mine])),
                      "seeds_with_event": [e["seed"] for e in mine if e["fall"] or e["collision"]]}
    return out


def measure(args: argparse.Namespace) -> dict:
    frames = tuple(f.strip() for f in args.frames.split(",") if f.strip())
    bad = [f for f in frames if f not in FRAMES]
    if bad or not frames:
        raise ConfigError(f"--frames: unknown {bad}; choose from {', '.join(FRAMES)}")
    if args.episodes < 1:
        raise ConfigError(f"--episodes must be >= 1, got {args.episodes}")
    jobs = [(f, args.seed + i, args.max_steps) for f in frames for i in range(args.episodes)]
    episodes = list(imap_progress(_worker, jobs, args.workers, "memory-frame"))
    episodes.sort(key=lambda e: (frames.index(e["frame"]), e["seed"]))
    if args.episodes_out:
        with open(args.episodes_out, "w", encoding="utf-8") as fh:
            fh.writelines(json.dumps(e) + "\n" for e in episodes)
    return summarise(episodes, args.seed)


def format_table(result: dict) -> str:
    rows = ["| memory frame | episodes | km | events | by kind | events/km [95 %] | success |",
            "|---|---|---|---|---|---|---|"]
    for frame, r in result.items():
        kinds = ", ".join(f"{k} {n}" for k, n in r["by_kind"].items()) or "-"
        lo, hi = r["events_per_km_ci"]
        rows.append(f"| {frame} | {r['episodes']} | {r['km']:.2f} | {r['events']} | {kinds} | "
                    f"{r['events_per_km']:.2f} [{lo:.2f}, {hi:.2f}] | {r['success']:.2f} |")
    return "\n".join(rows)
