"""wheelenv.snapshot: an episode restored mid-way goes on exactly as the uninterrupted one, after
other episodes in between; restored into another episode, it refuses."""

from __future__ import annotations

import numpy as np
import pytest
from same import same

from wheelenv.env import SidewalkEnv
from wheelenv.shared_control import SharedControlEnv
from wheelenv.snapshot import SnapshotError, take


def _steps(env, actions):
    out = []
    for a in actions:
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            break
    return out


@pytest.mark.parametrize("make", [lambda: SharedControlEnv("city", "train"), lambda: SidewalkEnv("city", "train")])
def test_a_restored_episode_goes_on_as_the_uninterrupted_one(make):
    env = make()
    try:
        dim = env.action_space.shape[0]
        rng = np.random.default_rng(4)
        before = [rng.uniform(-1.0, 1.0, dim).astype(np.float32) for _ in range(60)]
        after = [rng.uniform(-1.0, 1.0, dim).astype(np.float32) for _ in range(120)]
        env.reset(seed=11)
        _steps(env, before)
        snap = take(env)
        uninterrupted = _steps(env, after)
        env.reset(seed=12)  # another world in between
        _steps(env, before[:20])
        with pytest.raises(SnapshotError, match="reset the environment"):
            snap.restore(env)  # the world of episode 12 is there, not 11's
        env.reset(seed=11)
        snap.restore(env)
        assert same(_steps(env, after), uninterrupted)
        env.reset(seed=11)
        snap.restore(env)  # a snapshot restores any number of times
        assert same(_steps(env, after[:30]), uninterrupted[:30])
    finally:
        env.close()


def test_a_snapshot_restores_only_into_the_env_it_was_taken_from():
    a, b = SidewalkEnv("thesis-square", "cooperative"), SidewalkEnv("thesis-square", "cooperative")
    try:
        a.reset(seed=1)
        snap = take(a)
        b.reset(seed=1)
        with pytest.raises(SnapshotError, match="another environment"):
            snap.restore(b)
    finally:
        a.close()
        b.close()
