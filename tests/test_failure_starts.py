"""train.failure_starts: the base's own collisions found, a start re-simulated to the same state, the event
reproduced from it, the worker's draws untouched, a set of another config refused, and a tiny training
run that starts its episodes there."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from same import same

from classic.errors import ConfigError
from train.failure_starts import (
    ZERO_DELTA,
    FailureStartConf,
    FailureStartWrapper,
    collect,
    load_starts,
    prepare_starts,
    save,
    stale_starts,
)
from train.train import RandomisedEnv, load_conf

LEAD_S = 3.0


@pytest.fixture(scope="module")
def conf():
    # shield off, the bare classical switch, hazard-dense blocks: the base falls or collides on some of
    # seeds 20000-20003 (which ones depends on the simulated users; the test needs at least one)
    base = load_conf()
    return dataclasses.replace(
        base,
        shield=False,
        residual_base="classical",
        randomisation=dataclasses.replace(base.randomisation, scenarios={"city-dense": 1.0}),
        failure_starts=FailureStartConf(share=1.0, lead_s=LEAD_S, episodes=4, seed=20_000),
    )


@pytest.fixture(scope="module")
def starts(conf):
    return collect(conf, conf.failure_starts)


def test_collect_keeps_each_episodes_first_event_and_the_tick_before_it(starts):
    seeds = [s.seed for s in starts]
    assert seeds and seeds == sorted(set(seeds)) and set(seeds) <= set(range(20_000, 20_004))  # one per episode
    for s in starts:
        assert s.event in ("fall", "collision") and s.scenario == "city-dense"
        assert s.start_tick == max(s.event_tick - round(LEAD_S / 0.1), 0)


def test_collect_in_two_processes_finds_the_same_set(conf, starts):
    assert collect(conf, conf.failure_starts, workers=2) == starts  # an episode is a function of its seed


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


def test_a_start_drawn_again_is_restored_and_goes_on_as_the_replayed_one(conf, starts):
    start = starts[0]
    rng = np.random.default_rng(2)
    deltas = [rng.uniform(-0.5, 0.5, 3).astype(np.float32) for _ in range(start.event_tick - start.start_tick + 10)]

    def episode(env):
        out = [env.reset()]
        for d in deltas:
            out.append(env.step(d))
            if out[-1][2] or out[-1][3]:
                break
        return out

    replaying = FailureStartWrapper(RandomisedEnv(conf, 7), starts[:1], share=1.0, seed=3, snapshots=False)
    restoring = FailureStartWrapper(RandomisedEnv(conf, 7), starts[:1], share=1.0, seed=3)
    try:
        reference = [episode(replaying), episode(replaying)]
        worker = restoring.env.rng.bit_generator.state
        first = episode(restoring)  # replayed, then kept
        assert (restoring.replays, restoring.restores) == (1, 0)
        assert restoring.env.rng.bit_generator.state == worker  # the worker's own stream is put back
        second = episode(restoring)  # restored
        assert (restoring.replays, restoring.restores) == (1, 1) and replaying.replays == 2
        assert restoring.env.rng.bit_generator.state == worker
        assert same(first, reference[0]) and same(second, reference[1])
        assert second[0][1]["failure_start"] and "episode_cost" in second[-1][-1]  # the replayed cost taken out
    finally:
        replaying.close()
        restoring.close()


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


def test_a_stopped_collection_goes_on_from_its_partial_file(conf, starts, tmp_path):
    partial = tmp_path / "fs.json.partial"
    half = dataclasses.replace(conf.failure_starts, episodes=2)
    first = collect(conf, half, partial=partial)  # as if stopped after 2 of the 4 episodes
    assert first == [s for s in starts if s.seed < 20_002] and len(partial.read_text().splitlines()) == 1 + 2
    with partial.open("a") as f:
        f.write('{"seed": 20002, "sta')  # killed mid-write
    assert collect(conf, conf.failure_starts, partial=partial) == starts  # the torn episode ran again
    rows = [json.loads(line) for line in partial.read_text().splitlines()]
    assert sorted(r["seed"] for r in rows[1:]) == [20_000, 20_001, 20_002, 20_003]
    one = dataclasses.replace(conf.failure_starts, episodes=1)
    assert collect(conf, one, partial=partial) == [s for s in starts if s.seed == 20_000]
    assert len(partial.read_text().splitlines()) == 1 + 4  # a narrower search keeps the others' outcomes
    with pytest.raises(ConfigError, match="another config or search"):
        collect(conf, dataclasses.replace(conf.failure_starts, seed=30_000), partial=partial)


def test_a_set_that_no_longer_replays_as_collected_is_named_and_refused(conf, starts, tmp_path):
    # the fingerprint sees the config only; a change to the simulator or the stack shows in the replay
    assert stale_starts(conf, starts) == []
    moved = dataclasses.replace(starts[0], event_tick=starts[0].event_tick + 1)  # as if the code had changed
    relead = dataclasses.replace(starts[-1], start_tick=0)  # another lead: the same episode, not stale
    assert stale_starts(conf, [moved, relead]) == [moved]
    path = tmp_path / "fs.json"
    save(path, [moved, *starts[1:]], conf, conf.failure_starts)
    at = dataclasses.replace(conf, failure_starts=dataclasses.replace(conf.failure_starts, path=str(path)))
    for _ in range(2):  # refused each time, not only the first
        with pytest.raises(
            ConfigError, match=f"1 of the {len(starts)} .*no longer end as collected .*seeds {moved.seed}"
        ):
            prepare_starts(at, tmp_path)


def test_a_set_is_replayed_once_per_process_and_again_when_the_file_changes(conf, starts, tmp_path, monkeypatch):
    import train.failure_starts as fs

    calls = []
    monkeypatch.setattr(fs, "stale_starts", lambda c, s, **kw: calls.append(len(s)) or [])
    path = tmp_path / "fs.json"
    save(path, starts, conf, conf.failure_starts)
    at = dataclasses.replace(conf, failure_starts=dataclasses.replace(conf.failure_starts, path=str(path)))
    prepare_starts(at, tmp_path)
    prepare_starts(at, tmp_path)  # a second seed of `--seeds`: the same file, already replayed
    assert calls == [len(starts)]
    save(path, starts[:1], conf, conf.failure_starts)  # another set in its place
    prepare_starts(at, tmp_path)
    assert calls == [len(starts), 1]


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
        total_steps=384,
        n_envs=1,
        progress_bar=False,
        checkpoint_every_steps=384,
        failure_starts=dataclasses.replace(conf.failure_starts, path=str(path)),
        ppo=dataclasses.replace(conf.ppo, n_steps=64, batch_size=32, n_epochs=1, critic_warmup_steps=0),
        validation=dataclasses.replace(conf.validation, every_steps=0),
    )
    # a training worker's env starts its episodes from the set: its base, left alone, meets the event at its tick
    from train.train import make_env

    env = make_env(run, 0)()
    try:
        _, info = env.reset()  # an unseeded reset (a seeded one is a plain episode of that seed)
        assert info["failure_start"]
        for _ in range(round(LEAD_S / 0.1)):
            *_, terminated, _truncated, info = env.step(ZERO_DELTA)
        assert terminated and (info["fall"] or info["collision"])
    finally:
        env.close()
    out = tmp_path / "run"
    s = train(run, out, vec="dummy")
    assert s["steps"] == 384  # training runs on the set (an untrained actor's residuals may steer clear)
    assert json.loads((out / "summary.json").read_text())["steps"] == 384
    header = (out / "monitor.monitor.csv").read_text().splitlines()[1].split(",")
    assert "failure_start" in header  # the monitor tells the failure-start episodes apart


def test_the_stats_log_ordinary_and_failure_start_episodes_apart():
    from types import SimpleNamespace

    from train.callbacks import StatsCallback

    logged = {}
    cb = StatsCallback()
    buf = [
        {"success": 1.0, "fell": 0.0, "collided": 0.0, "episode_cost": 0.0, "failure_start": False},
        {"success": 0.0, "fell": 1.0, "collided": 0.0, "episode_cost": 1.0, "failure_start": True},
        {"success": 0.0, "fell": 0.0, "collided": 1.0, "episode_cost": 1.0, "failure_start": True},
        {"success": 0.0, "fell": 0.0, "collided": 0.0, "episode_cost": 0.2, "failure_start": True},
    ]
    cb.init_callback(SimpleNamespace(ep_info_buffer=buf, logger=SimpleNamespace(record=logged.__setitem__)))
    cb.num_timesteps = 0
    cb._on_rollout_end()
    assert logged["rollout/fell"] == 0.25 and logged["rollout/success"] == 0.25  # all four
    assert logged["rollout/ordinary_success"] == 1.0 and logged["rollout/ordinary_episodes"] == 1
    assert logged["rollout/failure_start_fell"] == pytest.approx(1 / 3)
    assert logged["rollout/failure_start_collided"] == pytest.approx(1 / 3)
    assert logged["rollout/failure_start_episodes"] == 3


def test_the_snapshot_cache_drops_the_least_recently_drawn_start(conf, starts):
    from train.failure_starts import FailureStart, _Saved

    env = FailureStartWrapper(RandomisedEnv(conf, 7), starts, share=1.0, seed=3, max_snapshots=2)
    try:
        a, b, c = (FailureStart(20_000 + k, "city-dense", 40, "fall", 10) for k in range(3))
        saved = _Saved(None, np.zeros(1), {}, 0.0)
        env._keep(a, saved)
        env._keep(b, saved)
        env._keep(a, env._saved.pop(a))  # a drawn again (as _restore does): b is now the least recent
        env._keep(c, saved)
        assert list(env._saved) == [a, c]
    finally:
        env.close()
