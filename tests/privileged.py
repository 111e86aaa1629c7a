"""Test helper for the ground-truth reward terms (near_miss, near_hole): a straight scenario holding one
world feature, the chair placed on its path, and the check that a term follows its distance."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from wheelenv.env import SidewalkEnv
from wheelenv.scenarios import RouteSourceConf, ScenarioConf
from wheelenv.shared_control import SharedControlEnv
from wheelenv.world.conf import WorldConf


def straight_scenario(name: str, world: WorldConf | None = None) -> ScenarioConf:
    """A 20 m straight sidewalk with ``world``'s features."""
    route = RouteSourceConf(source="straight", length_m=20.0)
    return ScenarioConf(name=name, route=route, world=world or WorldConf())


def place(env: SidewalkEnv, s_m: float) -> None:
    """Put the chair's axle at arc length s_m on the straight path, facing along it, and read its state."""
    path = env.scenario.path_xy
    d = (path[1] - path[0]) / np.linalg.norm(path[1] - path[0])
    x, y = path[0] + s_m * d
    env.chair.reset(float(x), float(y), math.atan2(d[1], d[0]), float(env.scenario.layout.surface_z(x, y)))
    env._read_state()


def opened(scenario: ScenarioConf):
    """A module fixture's body: a cooperative SidewalkEnv on ``scenario``, reset, closed afterwards."""
    env = SidewalkEnv(scenario, "cooperative")
    env.reset(seed=0)
    yield env
    env.close()


Distance = Callable[[SidewalkEnv, float], float]
"""A true distance of the env (m) capped at its second argument (within_m)."""


def assert_one_for_one(env: SidewalkEnv, distance: Distance, s_m: float) -> float:
    """Placed at s_m the chair is within a metre of the feature; each δ backed away must add δ to the
    distance (the nearest points stay on the same faces). Returns the distance at s_m."""
    place(env, s_m)
    near = distance(env, 1.0)
    assert 0.0 < near < 1.0, near
    for delta in (0.05, 0.12, 0.2):
        place(env, s_m - delta)
        assert distance(env, 1.0) == pytest.approx(near + delta, abs=2e-3)
    return near


def assert_term_follows(scenario: ScenarioConf, term: str, weight: str, within: str, distance: Distance) -> None:
    """Drive ``scenario`` under full autonomy with the term's weight 0.2 and range 1 m: every step's term
    must be -0.2 x (1 - d / 1 m) for the true ``distance(env, 1.0)``, and d must come below 1 m."""
    sc = SharedControlEnv(scenario, "cooperative", conf={"reward": {weight: 0.2, within: 1.0}})
    sc.reset(seed=1)
    seen = []
    for _ in range(300):
        _, _, stop, cut, info = sc.step(np.array([1.0, 0.0, 0.0], np.float32))
        d = distance(sc.base, 1.0)
        assert info["reward_terms"][term] == pytest.approx(-0.2 * (1.0 - d / 1.0), abs=1e-12)
        seen.append(d)
        if stop or cut:
            break
    sc.close()
    assert min(seen) < 1.0 == max(seen)  # the chair came within a metre: the term acted
