"""train.train / train.callbacks: the config (shipped file, unknown keys), the dual update, seeded domain
randomisation through SidewalkEnv's reset options (and those options' checks), validation episodes run to
the env's own time limit, and a tiny real training run with checkpoints, provenance, validation and
--resume."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pybullet as p
import pytest
import yaml

from classic.config import load_yaml
from classic.errors import ConfigError
from train.callbacks import lagrange_update
from train.train import DEFAULT_CONFIG, LagrangeConf, RandomisedEnv, TrainConf, load_conf
from wheelenv.chair import WHEEL_LINKS, ChairConf
from wheelenv.env import EnvConf, SidewalkEnv
from wheelenv.sensors.gps import gps_preset


def test_shipped_config_loads_and_unknown_keys_are_rejected(tmp_path):
    conf = load_conf()
    assert conf.ppo.net_arch == (64, 64) and conf.n_envs == 2 and conf.shield
    assert conf.randomisation.user_pool == "train" and conf.validation.users == "heldout"
    data = yaml.safe_load(DEFAULT_CONFIG.read_text())
    data["ppo"]["learning_rat"] = 1e-3
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="learning_rat"):
        load_conf(bad)
    assert load_conf(total_steps=77, seed=None).total_steps == 77
    with pytest.raises(ConfigError):
        TrainConf(n_envs=0)
    with pytest.raises(ConfigError, match="w_delta"):
        TrainConf(w_delta=-0.5)


def test_lagrange_dual_ascent():
    c = LagrangeConf(cost_limit=0.1, lr=2.0, max=10.0)
    assert lagrange_update(1.0, 0.6, c) == pytest.approx(1.0 + 2.0 * 0.5)
    assert lagrange_update(1.0, 0.0, c) == pytest.approx(0.8)
    assert lagrange_update(0.1, 0.0, c) == 0.0  # projected onto λ >= 0
    assert lagrange_update(9.5, 5.0, c) == 10.0


def _draws(seed):
    conf = TrainConf()
    env = RandomisedEnv(conf, seed, scenarios={"thesis-line": 1.0, "thesis-square": 1.0})
    out = []
    try:
        for _ in range(3):
            _obs, info = env.reset()
            base = env.current.unwrapped.base
            ec = base.episode_conf
            assert base.conf == EnvConf(start_lateral_m=0.2, start_heading_rad=0.15)  # never rewritten
            # the options went through the residual and shared-control wrappers into the physics
            assert base.chair.total_mass_kg == pytest.approx(ec.chair.mass_kg)
            assert base.gps.conf == gps_preset(ec.gps_preset)
            out.append((info["scenario"], ec.gps_preset, ec.chair.mass_kg, info["user"], info["episode_seed"]))
        _obs, info = env.reset(options={"gps_preset": "urban"})  # the caller's options win
        assert env.current.unwrapped.base.episode_conf.gps_preset == "urban"
    finally:
        env.close()
    return out


def test_domain_randomisation_is_seeded_and_draws_from_the_training_pool():
    a, b, c = _draws(1), _draws(1), _draws(2)
    assert a == b and a != c
    r = TrainConf().randomisation
    for scen, gps, mass, user, _ in a + c:
        assert scen in ("thesis-line", "thesis-square") and gps in r.gps_presets
        assert r.mass_kg[0] <= mass <= r.mass_kg[1] and user.startswith("train:")


def _drive(env, seed, options=None, steps=15):
    env.reset(seed=seed, options=options)
    return [
        tuple(env.step(np.array([0.8, 0.1], np.float32))[-1][k] for k in ("x_m", "y_m", "theta_rad"))
        for _ in range(steps)
    ]


def test_reset_options_hold_for_one_episode_and_bad_ones_are_typed_errors():
    env = SidewalkEnv("thesis-line", "cooperative")
    try:
        plain = _drive(env, 3)
        # default-valued options: the same episode bit for bit (no random stream is disturbed)
        assert _drive(env, 3, {"chair": env.conf.chair, "gps_preset": "gps18-waas"}) == plain
        heavy = dataclasses.replace(env.conf.chair, mass_kg=137.5, wheel_friction=0.75, wheel_torque_nm=20.0)
        other = _drive(env, 3, {"chair": heavy, "gps_preset": "rtk"})
        assert env.chair.total_mass_kg == pytest.approx(137.5)
        wheel = env.chair.link_ids[WHEEL_LINKS[0]]
        assert p.getDynamicsInfo(env.chair.body_id, wheel, physicsClientId=env.client_id)[1] == 0.75
        assert env.gps.conf == gps_preset("rtk") and env.episode_conf.chair == heavy
        assert other != plain  # a heavier, weaker chair on a different GPS drives differently
        assert env.conf.chair == ChairConf()  # the env's own conf is untouched ...
        assert _drive(env, 3) == plain  # ... and the next reset without options is the default episode
        assert env.episode_conf == env.conf and env.chair.total_mass_kg == pytest.approx(120.0)
        env.reset(seed=3, options={"chair": {"mass_kg": 110.0}})  # a mapping overrides conf.chair's fields
        assert env.episode_conf.chair == dataclasses.replace(env.conf.chair, mass_kg=110.0)
        for bad, match in (
            ({"chairs": heavy}, "unknown reset option"),
            ({"gps_preset": "nope"}, "nope"),
            ({"gps_preset": 5}, "preset name"),
            ({"chair": {"max_speed_m_s": 3.0}}, "limits"),
            ({"chair": {"mass_kg": 10.0}}, "mass_kg"),
            ({"chair": {"mas_kg": 1.0}}, "mas_kg"),
            ({"chair": 3}, "ChairConf"),
            (["chair"], "dict"),
        ):
            with pytest.raises(ConfigError, match=match):
                env.reset(seed=3, options=bad)
            assert env.episode_conf.chair.mass_kg == 110.0  # a refused reset changed nothing
    finally:
        env.close()


def test_validation_runs_each_episode_to_the_env_time_limit(tmp_path):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from train.callbacks import ValidationCallback, episode_step_cap
    from train.train import build_model, make_env

    base = load_conf()
    assert base.validation.max_steps is None  # the shipped config: no fixed cap
    conf = dataclasses.replace(
        base,
        n_envs=1,
        env={"env": {"time_limit_s": 3.0}},
        randomisation=dataclasses.replace(base.randomisation, scenarios={"thesis-line": 1.0}),
        validation=dataclasses.replace(base.validation, episodes=2, scenarios=("thesis-line",)),
    )
    vec = DummyVecEnv([make_env(conf, 0)])
    try:
        cb = ValidationCallback(conf, tmp_path, 1)
        cb.init_callback(build_model(conf, vec, None))
        res = cb.run()  # the zero-initialised residual = the classical stack; 3 s is too short for the goal
        assert res["episode_s"] == pytest.approx(3.0) and res["timeout"] == 1.0 and res["success"] == 0.0
        cb.vconf = dataclasses.replace(conf.validation, max_steps=5)  # an explicit cap still caps
        res = cb.run()
        assert res["episode_s"] == pytest.approx(0.5) and res["timeout"] == 0.0
        cb._on_training_end()
    finally:
        vec.close()
    city = SidewalkEnv("city", "cooperative")
    try:
        city.reset(seed=0)
        limit = city.scenario.time_limit_s
        assert episode_step_cap(city) == math.ceil(limit / 0.1) + 1 > 1200  # the old cap cut city episodes
    finally:
        city.close()


def test_tiny_training_run_checkpoints_provenance_validation_and_resume(tmp_path):
    from train.run_logs import read_progress
    from train.train import latest_checkpoint, train

    base = load_conf()
    conf = dataclasses.replace(
        base,
        total_steps=128,
        n_envs=1,
        progress_bar=False,
        checkpoint_every_steps=64,
        env={"env": {"time_limit_s": 3.0}},  # 30-step episodes: several end in each rollout
        randomisation=dataclasses.replace(base.randomisation, scenarios={"thesis-line": 1.0}),
        ppo=dataclasses.replace(base.ppo, n_steps=64, batch_size=32, n_epochs=1),
        validation=dataclasses.replace(
            base.validation, every_steps=64, episodes=1, max_steps=5, scenarios=("thesis-line",)
        ),
    )
    out = tmp_path / "run"
    s = train(conf, out, vec="dummy")
    assert s["steps"] == 128
    assert load_yaml(TrainConf, out / "config.yaml") == conf  # the exact config, reloadable
    v = yaml.safe_load((out / "versions.yaml").read_text())
    assert {"python", "torch", "stable_baselines3", "gymnasium", "pybullet", "git_commit"} <= set(v)
    assert v["last_line"] is True  # the chair's supervisor and limiter in the loop by default
    assert (out / "final_model.zip").is_file() and (out / "best_model.zip").is_file()
    assert latest_checkpoint(out).name == "residual_128_steps.zip"
    rows = (out / "validation.csv").read_text().splitlines()
    assert rows[0].startswith("return,cost,success") and len(rows) == 3
    lam = json.loads((out / "lagrange.json").read_text())["lambda"]
    # episodes without cost: λ falls by lr x cost_limit per rollout (2 rollouts)
    assert lam == pytest.approx(conf.lagrange.init - 2 * conf.lagrange.lr * conf.lagrange.cost_limit)
    with pytest.raises(ConfigError):
        train(conf, out, vec="dummy")  # would overwrite a trained model
    first_part = (out / "progress.csv").read_text()
    s2 = train(dataclasses.replace(conf, total_steps=192), out, resume=True, vec="dummy")
    assert s2["steps"] == 192 and latest_checkpoint(out).name == "residual_192_steps.zip"
    # the part before the resume is kept, and the run reads back as one table in step order
    assert (out / "parts" / "0" / "progress.csv").read_text() == first_part
    assert (out / "parts" / "0" / "monitor.monitor.csv").is_file() and (out / "parts" / "0" / "versions.yaml").is_file()
    steps = [int(float(r["time/total_timesteps"])) for r in read_progress(out)]
    assert steps == [64, 128, 192]
    assert json.loads((out / "lagrange.json").read_text())["lambda"] == pytest.approx(
        lam - conf.lagrange.lr * conf.lagrange.cost_limit
    )
    with pytest.raises(ConfigError):
        train(conf, tmp_path / "empty", resume=True, vec="dummy")
    assert np.isfinite(s2["steps_per_s"])


def test_init_from_starts_with_another_runs_weights_and_the_warmup_freezes_the_actor(tmp_path):
    """Fine-tuning: a run started from another's final model has its weights at step 0; with the critic
    warm-up covering the whole run only the value branch moves. A model of other spaces is a ConfigError."""
    import torch

    from train.callbacks import actor_parameters
    from train.train import train

    base = load_conf()
    conf = dataclasses.replace(
        base,
        total_steps=64,
        n_envs=1,
        progress_bar=False,
        checkpoint_every_steps=64,
        env={"env": {"time_limit_s": 3.0}},
        randomisation=dataclasses.replace(base.randomisation, scenarios={"thesis-line": 1.0}),
        ppo=dataclasses.replace(base.ppo, n_steps=32, batch_size=32, n_epochs=2),
        validation=dataclasses.replace(base.validation, every_steps=0),
    )
    train(conf, tmp_path / "a", vec="dummy")
    from stable_baselines3 import PPO

    first = PPO.load(str(tmp_path / "a" / "final_model.zip"), device="cpu").policy
    tuned = dataclasses.replace(
        conf,
        init_from=str(tmp_path / "a" / "final_model.zip"),
        ppo=dataclasses.replace(conf.ppo, critic_warmup_steps=64),
    )
    train(tuned, tmp_path / "b", vec="dummy")
    second = PPO.load(str(tmp_path / "b" / "final_model.zip"), device="cpu").policy
    for p0, p1 in zip(actor_parameters(first), actor_parameters(second), strict=True):
        torch.testing.assert_close(p0, p1, rtol=0, atol=0)  # the actor did not move
    v0 = torch.cat([p.flatten() for p in first.mlp_extractor.value_net.parameters()])
    v1 = torch.cat([p.flatten() for p in second.mlp_extractor.value_net.parameters()])
    assert not torch.equal(v0, v1)  # the critic did
    assert all(p.requires_grad for p in actor_parameters(second))
    other = dataclasses.replace(
        conf, init_from=str(tmp_path / "a" / "final_model.zip"), ppo=dataclasses.replace(conf.ppo, net_arch=(32,))
    )
    with pytest.raises(ConfigError, match="does not fit"):
        train(other, tmp_path / "c", vec="dummy")
    with pytest.raises(ConfigError, match="no such model"):
        train(dataclasses.replace(conf, init_from=str(tmp_path / "nothing.zip")), tmp_path / "d", vec="dummy")
