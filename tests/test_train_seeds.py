"""wheelnav train --seeds: the recipe once per seed into --out/seed-S, each its own seed, one summary file."""

from __future__ import annotations

import json

import pytest
import yaml

from train.train import DEFAULT_CONFIG
from wheelnav.cli import main


def tiny_config(tmp_path, n_envs: int = 1, time_limit_s: float = 3.0):
    """The shipped recipe cut to 64 steps of thesis-line (``time_limit_s`` episodes), 32-step rollouts."""
    data = yaml.safe_load(DEFAULT_CONFIG.read_text())
    data.update(n_envs=n_envs, total_steps=64, checkpoint_every_steps=64, progress_bar=False)
    data["env"] = {**data["env"], "env": {"time_limit_s": time_limit_s}}
    data["randomisation"]["scenarios"] = {"thesis-line": 1.0}
    data["ppo"].update(n_steps=32, batch_size=32, n_epochs=1, critic_warmup_steps=0)
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_one_run_per_seed(tmp_path, capsys):
    out = tmp_path / "recipe"
    args = ["train", "--config", str(tiny_config(tmp_path)), "--out", str(out), "--no-validation", "--no-progress"]
    assert main([*args, "--seeds", "3,5"]) == 0
    summaries = json.loads((out / "seeds.json").read_text())
    assert [s["seed"] for s in summaries] == [3, 5] and all(s["steps"] == 64 for s in summaries)
    for seed in (3, 5):
        assert (out / f"seed-{seed}" / "final_model.zip").is_file()
        assert yaml.safe_load((out / f"seed-{seed}" / "config.yaml").read_text())["seed"] == seed
    assert main([*args, "--seeds", "3,5", "--seed", "1"]) == 2
    assert "not both" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*args, "--seeds", "3,3"])


def test_the_v2_recipe_asks_for_failure_starts_the_pid_lagrangian_and_the_warmup():
    from train.train import load_conf

    conf = load_conf(DEFAULT_CONFIG.parent / "residual_ppo_v2.yaml")
    assert conf.failure_starts.share == 0.3 and conf.failure_starts.path is None
    assert conf.lagrange.method == "pid" and conf.lagrange.hold_during_warmup
    assert conf.ppo.critic_warmup_steps > 0 and conf.total_steps >= 2_000_000
    assert load_conf().failure_starts.share == 0.0 and load_conf().lagrange.method == "plain"  # run 8 unchanged


def test_the_v3_recipe_is_v2_with_a_wider_failure_search_and_the_same_set_fingerprint():
    import dataclasses

    from train.failure_starts import fingerprint
    from train.train import load_conf

    v2 = load_conf(DEFAULT_CONFIG.parent / "residual_ppo_v2.yaml")
    v3 = load_conf(DEFAULT_CONFIG.parent / "residual_ppo_v3.yaml")
    assert v3.failure_starts.episodes == 2000 and v2.failure_starts.episodes == 400
    assert dataclasses.replace(v3, failure_starts=v2.failure_starts) == v2  # nothing else changed
    assert fingerprint(v3) == fingerprint(v2)


def test_starts_only_collects_the_set_and_stops(tmp_path, capsys):
    config = tiny_config(tmp_path)
    data = yaml.safe_load(config.read_text())
    data["failure_starts"] = {"share": 0.0}
    config.write_text(yaml.safe_dump(data))
    out = tmp_path / "recipe"
    args = ["train", "--config", str(config), "--out", str(out), "--no-progress", "--starts-only"]
    assert main(args) == 2 and "asks for no failure starts" in capsys.readouterr().err
    data["failure_starts"] = {"share": 0.3, "episodes": 2, "seed": 20_000}
    config.write_text(yaml.safe_dump(data))
    # 3 s of the thesis line: no fall or collision, so the set is empty and the run stops with that said
    assert main(args) == 2 and "holds no fall or collision" in capsys.readouterr().err
    payload = json.loads((out / "failure_starts.json").read_text())
    assert payload["episodes"] == 2 and payload["starts"] == []
    assert not (out / "failure_starts.json.partial").exists() and not (out / "seed-0").exists()  # nothing trained
