"""``wheelnav bench users``: the simulated user's cost per 10 Hz tick, with and without seeing the world.

City worlds (``wheelenv.scenarios`` ``city``, seeds ``--seed``..) are laid out once each; the user
(``--user`` preset) drives a kinematic unicycle along the user's path under its own stick, without
pybullet, so only the user is timed: ``SimulatedUser.act`` per tick with the world (perception of the
layout's obstacles and holes + the local driver) and, on the same trajectory, with nothing to see
(an empty world: the route intent and the impairments, perception and the driver with nothing to look
at). The difference is the cost of perceiving and driving among the world's hazards.
Building the :class:`~wheelenv.users.perception.SeenWorld` (once per episode) is timed apart.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from classic.types import Pose2D
from wheelenv.scenarios import load_scenario
from wheelenv.users import Goal, SimulatedUser, preset
from wheelenv.users.perception import SeenWorld

DT_S = 0.1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=int, default=0, help="first city seed (default 0)")
    parser.add_argument("--worlds", type=int, default=10, help="city worlds (default 10)")
    parser.add_argument("--ticks", type=int, default=1500, help="10 Hz ticks per world at most (default 1500)")
    parser.add_argument("--user", default="cooperative", help="user preset (default cooperative)")


def _drive(user: SimulatedUser, path: np.ndarray, ticks: int) -> tuple[list[tuple[float, float, float, float]], float]:
    """Poses (x, y, θ, v) of a unicycle under the user's stick, and the seconds spent in ``act``."""
    x, y = float(path[0, 0]), float(path[0, 1])
    th, v, spent, poses = math.atan2(path[1, 1] - y, path[1, 0] - x), 0.0, 0.0, []
    for k in range(ticks):
        poses.append((x, y, th, v))
        t0 = time.perf_counter()
        js = user.act(k * DT_S, Pose2D(x, y, th), v)
        spent += time.perf_counter() - t0
        v, w = js.forward, js.turn
        x, y, th = x + v * DT_S * math.cos(th), y + v * DT_S * math.sin(th), th + w * DT_S
        if user.arrived or user.blocked:
            break
    return poses, spent


def _replay(user: SimulatedUser, poses) -> float:
    spent = 0.0
    for k, (x, y, th, v) in enumerate(poses):
        t0 = time.perf_counter()
        user.act(k * DT_S, Pose2D(x, y, th), v)
        spent += time.perf_counter() - t0
    return spent


def measure(args: argparse.Namespace) -> dict:
    conf = preset(args.user)
    seeing = blind = build = 0.0
    ticks = hazards = 0
    for i in range(args.worlds):
        scen = load_scenario("city", np.random.default_rng(args.seed + i))
        path, layout = scen.user_path_xy, scen.layout
        goal = Goal(tuple(path[-1].tolist()))
        t0 = time.perf_counter()
        world = SeenWorld.from_layout(layout, path)
        build += time.perf_counter() - t0
        hazards += len(world)
        user = SimulatedUser(conf, np.random.default_rng(i))
        user.reset(path, goal, 0.0, world)
        poses, spent = _drive(user, path, args.ticks)
        seeing += spent
        user = SimulatedUser(conf, np.random.default_rng(i))
        user.reset(path, goal, 0.0)
        blind += _replay(user, poses)
        ticks += len(poses)
    return {
        "user": args.user,
        "worlds": args.worlds,
        "ticks": ticks,
        "hazards_per_world": hazards / args.worlds,
        "act_ms_per_tick": 1e3 * seeing / ticks,
        "act_blind_ms_per_tick": 1e3 * blind / ticks,
        "perception_driving_ms_per_tick": 1e3 * (seeing - blind) / ticks,
        "seen_world_build_ms": 1e3 * build / args.worlds,
    }


def format_table(result: dict) -> str:
    return "\n".join(
        [
            f"user {result['user']}: {result['worlds']} city worlds, {result['ticks']} ticks, "
            f"{result['hazards_per_world']:.1f} hazards per world",
            f"SimulatedUser.act, seeing the world     {result['act_ms_per_tick']:.3f} ms/tick",
            f"SimulatedUser.act, nothing to see       {result['act_blind_ms_per_tick']:.3f} ms/tick",
            f"perception + driving                    {result['perception_driving_ms_per_tick']:.3f} ms/tick",
            f"SeenWorld.from_layout (once an episode) {result['seen_world_build_ms']:.2f} ms",
        ]
    )
