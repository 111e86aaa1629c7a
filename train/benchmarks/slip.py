"""``wheelnav bench slip``: how much of the pybullet chair's turn its wheels do not see, by command pattern.

The chair (``wheelenv.chair.Chair``, default ``ChairConf``) alone on a flat plane (pybullet's
``plane.urdf``, friction 1), driven at the 10 Hz control rate with 100 Hz physics. For each pattern:

* ``true_turn_rad``: the chair's yaw change (sum of wrapped per-tick changes);
* ``wheel_turn_rad``: what its wheels' rotation says, ``r (Δφ_right - Δφ_left) / track`` with the
  URDF's own radius (0.17 m) and track (0.55 m), as the chair measures them: an encoder with no
  noise, quantisation or calibration error (those are ``wheelenv.sensors.odometry``'s job);
* ``slip_rad`` = true - wheel, and ``slip_pct`` = |slip| / Σ|per-tick true turn|: the heading an
  odometry loses to the physics alone, per radian the chair actually turned.

Patterns: steady arcs and turns in place; commands that flip every 0.2 s (a reflex flipping its
turn, forward/reverse with turns); a uniformly random command every tick (a noisy-pilot stick,
Reddy et al. 2018) raw and through first-order low-passes. Seeded; the physics is deterministic.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import pybullet as p
import pybullet_data

from wheelenv.chair import Chair, ChairConf

SUBSTEPS = 10
"""Physics steps (100 Hz) per 10 Hz control tick."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=0, help="seed of the random-command patterns (default 0)")
    parser.add_argument("--ticks", type=int, default=100, help="10 Hz ticks per pattern (default 100)")


def patterns(ticks: int, rng: np.random.Generator) -> dict[str, list[tuple[float, float]]]:
    """Command sequences (v m/s, ω rad/s per tick) by name."""

    def cycle(parts):
        seq = [c for c, n in parts for _ in range(n)]
        return (seq * (ticks // len(seq) + 1))[:ticks]

    raw = [(float(rng.uniform(-0.3, 0.8)), float(rng.uniform(-1.0, 1.0))) for _ in range(ticks)]
    out = {
        "turn in place 0.5 rad/s": [(0.0, 0.5)] * ticks,
        "arc 0.6 m/s, 0.3 rad/s": [(0.6, 0.3)] * ticks,
        "turn flips every 0.2 s": cycle([((0.0, 0.5), 2), ((0.0, -0.5), 2)]),
        "fwd+turn / rev+turn, 0.2 s": cycle([((0.4, 0.5), 2), ((-0.3, 0.9), 2)]),
        "random every tick": raw,
    }
    for tau in (0.15, 0.5):
        a, s, seq = 1.0 - math.exp(-0.1 / tau), np.zeros(2), []
        for cmd in raw:
            s = s + a * (np.asarray(cmd) - s)
            seq.append((float(s[0]), float(s[1])))
        out[f"random, low-pass {tau} s"] = seq
    return out


def _drive(cid: int, chair: Chair, commands) -> dict:
    chair.reset(0.0, 0.0, 0.0)
    for _ in range(50):  # settle on the ground
        p.stepSimulation(physicsClientId=cid)
    left0, right0 = chair.wheel_angles_rad()
    prev = chair.pose().theta_rad
    turn = abs_turn = 0.0
    for v, w in commands:
        chair.command(v, w)
        for _ in range(SUBSTEPS):
            p.stepSimulation(physicsClientId=cid)
        theta = chair.pose().theta_rad
        d = math.remainder(theta - prev, 2.0 * math.pi)
        turn, abs_turn, prev = turn + d, abs_turn + abs(d), theta
    left1, right1 = chair.wheel_angles_rad()
    wheel = chair.wheel_radius_m * ((right1 - right0) - (left1 - left0)) / chair.track_m
    slip = turn - wheel
    return {
        "true_turn_rad": turn,
        "wheel_turn_rad": wheel,
        "slip_rad": slip,
        "slip_pct": 100.0 * abs(slip) / abs_turn if abs_turn > 1e-9 else 0.0,
    }


def measure(args: argparse.Namespace) -> dict:
    cid = p.connect(p.DIRECT)
    try:
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
        p.setGravity(0.0, 0.0, -9.81, physicsClientId=cid)
        p.setTimeStep(0.1 / SUBSTEPS, physicsClientId=cid)
        p.loadURDF("plane.urdf", physicsClientId=cid)
        chair = Chair(cid, ChairConf())
        rng = np.random.default_rng(args.seed)
        return {name: _drive(cid, chair, cmds) for name, cmds in patterns(args.ticks, rng).items()}
    finally:
        p.disconnect(physicsClientId=cid)


def format_table(result: dict) -> str:
    rows = [
        "| command pattern | true turn rad | wheel turn rad | slip rad | slip % of |turn| |",
        "|---|---|---|---|---|",
    ]
    rows += [
        f"| {name} | {r['true_turn_rad']:+.3f} | {r['wheel_turn_rad']:+.3f} | {r['slip_rad']:+.3f} | "
        f"{r['slip_pct']:.1f} |"
        for name, r in result.items()
    ]
    return "\n".join(rows)
