"""The near-miss reward term: true chair-obstacle clearance (SidewalkEnv.obstacle_clearance_m) and its use.

Oracle: with the chair facing a box's flat face, moving the chair back by δ along its heading must add
exactly δ to the clearance (the nearest points stay on the same two faces); beyond ``within_m`` the
clearance is capped; overlapping gives 0.
"""

import math

import numpy as np
import pytest

from classic.errors import ConfigError
from train.callbacks import selection_score
from wheelenv.env import SidewalkEnv
from wheelenv.scenarios import RouteSourceConf, ScenarioConf
from wheelenv.shared_control import SharedControlEnv, SharedRewardConf
from wheelenv.world.conf import ObstacleConf, WorldConf

BOX_S_M = 10.0


def _scenario() -> ScenarioConf:
    world = WorldConf(obstacles=(ObstacleConf("box", BOX_S_M, 0.0),))
    route = RouteSourceConf(source="straight", length_m=20.0)
    return ScenarioConf(name="box-ahead", route=route, world=world)


def _place(env: SidewalkEnv, s_m: float) -> None:
    """Put the chair's axle at arc length s_m on the straight path, facing along it, and read its state."""
    path = env.scenario.path_xy
    d = (path[1] - path[0]) / np.linalg.norm(path[1] - path[0])
    x, y = path[0] + s_m * d
    env.chair.reset(float(x), float(y), math.atan2(d[1], d[0]), float(env.scenario.layout.surface_z(x, y)))
    env._read_state()


@pytest.fixture(scope="module")
def env():
    e = SidewalkEnv(_scenario(), "cooperative")
    e.reset(seed=0)
    yield e
    e.close()


def test_clearance_grows_one_for_one_as_the_chair_backs_away(env):
    _place(env, 8.6)
    near = env.obstacle_clearance_m(1.0)
    assert 0.0 < near < 1.0, near  # the box is within a metre of the chair's front
    for delta in (0.05, 0.12, 0.2):
        _place(env, 8.6 - delta)
        assert env.obstacle_clearance_m(1.0) == pytest.approx(near + delta, abs=2e-3)


def test_clearance_is_capped_far_away_and_zero_in_contact(env):
    _place(env, 3.0)
    assert env.obstacle_clearance_m(0.15) == 0.15
    _place(env, 8.6)
    near = env.obstacle_clearance_m(1.0)
    _place(env, 8.6 + near + 0.05)  # 5 cm into the box
    assert env.obstacle_clearance_m(1.0) == 0.0


def test_near_miss_term_follows_the_clearance():
    conf = {"reward": {"w_near_miss": 0.2, "near_miss_m": 1.0}}
    sc = SharedControlEnv(_scenario(), "cooperative", conf=conf)
    sc.reset(seed=1)
    seen = []
    for _ in range(300):
        _, _, term, trunc, info = sc.step(np.array([1.0, 0.0, 0.0], np.float32))  # full autonomy
        clear = sc.base.obstacle_clearance_m(1.0)
        assert info["reward_terms"]["near_miss"] == pytest.approx(-0.2 * (1.0 - clear / 1.0), abs=1e-12)
        seen.append(clear)
        if term or trunc:
            break
    sc.close()
    assert min(seen) < 1.0 == max(seen)  # the chair comes within a metre of the box: the term acted


def test_near_miss_is_off_by_default_and_validated():
    assert SharedRewardConf().w_near_miss == 0.0
    with pytest.raises(ConfigError, match="near_miss_m"):
        SharedRewardConf(near_miss_m=0.0)


def test_validation_selection_by_safety_puts_falls_first():
    safe = {"fall_or_collision": 0.0, "success": 0.5, "return": 10.0}
    risky = {"fall_or_collision": 0.25, "success": 1.0, "return": 50.0}
    assert selection_score(safe, "safety") > selection_score(risky, "safety")
    assert selection_score(risky, "return") > selection_score(safe, "return")
