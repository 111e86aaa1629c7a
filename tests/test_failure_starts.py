"""train.failure_starts: the base's own collisions found, a start re-simulated to the same state, the event
reproduced from it, the worker's draws untouched, a set of another config refused, and a tiny training
run that starts its episodes there."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from classic.errors import ConfigError
from train.failure_starts import (
    ZERO_DELTA,
    FailureStartConf,
    FailureStartWrapper,
    collect,
    load_starts,
    prepare_starts,
    save,
)
from train.train import RandomisedEnv, load_conf

LEAD_S = 3.0


@pytest.fixture(scope="module")
def conf():
    # shield off, the bare classical switch, hazard-dense blocks: the base collides within seconds on
    # seeds 20000-20001 (measured 2026-12-24: ticks 129 and 80)
    base = load_conf()
    return dataclasses.replace(
        base,
        shield=False,
        residual_base="classical",
        randomisation=dataclasses.replace(base.randomisation, scenarios={"city-dense": 1.0}),
        failure_starts=FailureStartConf(share=1.0, lead_s=LEAD_S, episodes=2, seed=20_000),
    )


@pytest.fixture(scope="module")
def starts(conf):
    return collect(conf, conf.failure_starts)


def test_collect_keeps_each_episodes_first_event_and_the_tick_before_it(starts):
    assert [s.seed for s in starts] == [20_000, 20_001]
    for s in starts:
        assert s.event in ("fall", "collision") and s.scenario == "city-dense"
        assert s.start_tick == max(s.event_tick - round(LEAD_S / 0.1), 0)


def test_a_start_is_the_same_state_and_the_event_comes_back(conf, starts):
    start = starts[0]
    plain = RandomisedEnv(conf, 0)
    wrapped = FailureStartWrapper(RandomisedEnv(conf, 7), starts[:1], share=1.0, seed=3)
    try:
        obs, _ = plain.reset(seed=start.seed)
        for _ in range(start.start_tick):
            obs, *_ = plain.step(ZERO_DELTA)
        worker = wrapped.env.rng.bit_generator.state
        obs_start, info = wrapped.reset()
        assert info["failure_start"] and np.array_equal(obs_start, obs)
        assert wrapped.env.rng.bit_generator.state == worker  # the worker's own stream is put back
        for tick in range(start.start_tick + 1, start.event_tick + 1):
            *_, info = wrapped.step(ZERO_DELTA)
            if tick < start.event_tick:
                assert not (info["fall"] or info["collision"])
        assert info[start.event] and info["failure_start"]  # the base's event, at its tick
    finally:
        plain.close()
        wrapped.close()


def test_share_zero_never_replays_and_a_set_of_another_config_is_refused(conf, starts, tmp_path):
    env = FailureStartWrapper(RandomisedEnv(conf, 7), starts, share=0.0, seed=3)
    try:
        _, info = env.reset()
        assert "failure_start" not in info
    finally:
        env.close()
    path = tmp_path / "fs.json"
    save(path, starts, conf, conf.failure_starts)
    assert load_starts(path, conf) == starts
    with pytest.raises(ConfigError, match="another env"):
        load_starts(path, dataclasses.replace(conf, shield=True))
    path.write_text("{not json")
    with pytest.raises(ConfigError, match="cannot read"):
        load_starts(path, conf)
    for bad in ({"share": 1.5}, {"lead_s": -1.0}, {"episodes": 0}):
        with pytest.raises(ConfigError):
            FailureStartConf(**bad)


def test_a_tiny_training_run_starts_from_the_set(conf, starts, tmp_path):
    from train.train import train

    off = dataclasses.replace(conf, failure_starts=FailureStartConf())
    assert prepare_starts(off, tmp_path) is off and not (tmp_path / "failure_starts.json").exists()
    path = tmp_path / "fs.json"
    save(path, starts, conf, conf.failure_starts)
    resolved = prepare_starts(
        dataclasses.replace(conf, failure_starts=dataclasses.replace(conf.failure_starts, path=str(path))), tmp_path
    )
    assert resolved.failure_starts.path == str(path)  # an existing set is checked and used, not collected again
    run = dataclasses.replace(
        conf,
        total_steps=128,
        n_envs=1,
        progress_bar=False,
        checkpoint_every_steps=128,
        failure_starts=dataclasses.replace(conf.failure_starts, path=str(path)),
        ppo=dataclasses.replace(conf.ppo, n_steps=64, batch_size=32, n_epochs=1, critic_warmup_steps=0),
        validation=dataclasses.replace(conf.validation, every_steps=0),
    )
    out = tmp_path / "run"
    s = train(run, out, vec="dummy")
    assert s["steps"] == 128
    # the episodes that ended were the collisions the starts lead into (share 1): each cost counted once
    monitor = (out / "monitor.monitor.csv").read_text().splitlines()[2:]
    assert monitor, "no episode ended in 128 steps from 3 s before a collision"
    assert all(float(row.split(",")[3]) > 0 for row in monitor)  # episode_cost: the collision's
    assert json.loads((out / "summary.json").read_text())["steps"] == 128
