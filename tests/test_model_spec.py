"""What a model's action means: the ``imitate`` residual base is the classical command through the action;
a run with the wide contract writes its residual bounds and base into every zip and the ONNX export; a
policy executes a model under what it was trained under (the shipped model, older than the entry: the
defaults)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from classic.errors import ConfigError
from policies.contract import OBS_SIZE, ContractConf, SharedConf
from policies.imitation import ImitationModel
from policies.residual import (
    DEFAULT_SPEC,
    SPEC_KEY,
    ResidualConf,
    ResidualPolicy,
    TorchModel,
    action_bounds,
    action_spec,
    base_action,
    compose,
    parse_spec,
)
from train.train import TrainConf, load_conf, run_residual

WIDE = {"dv_max_m_s": 1.0, "domega_max_rad_s": 1.5}


def test_shipped_recipe_and_base():
    shipped = load_conf()  # the shipped recipe (run 8); earlier recipes are in git history (docs/experiments.md)
    assert shipped.residual_base == "imitate" and shipped.ppo.critic_warmup_steps > 0
    assert shipped.env["shared"]["contract"] == WIDE
    assert shipped.w_delta == 0.2 and shipped.env["reward"]["w_near_hole"] == 0.1
    assert "city-dense" in shipped.randomisation.scenarios
    assert run_residual(shipped) == ResidualConf(base="imitate", cap_speed=True, cap_turn=True)
    with pytest.raises(ConfigError):
        TrainConf(residual_base="nothing")
    with pytest.raises(ConfigError, match="needs the contract"):
        base_action(np.zeros(OBS_SIZE, np.float32), ResidualConf(base="imitate"))


def test_the_imitate_base_is_the_classical_command_and_a_zero_delta_keeps_it():
    contract = ContractConf(**WIDE)
    teacher = ImitationModel(contract)
    rng = np.random.default_rng(0)
    conf = ResidualConf(base="imitate")
    for _ in range(200):
        o = rng.uniform(-1, 1, OBS_SIZE).astype(np.float32)
        np.testing.assert_array_equal(compose(o, np.zeros(3), conf, contract), teacher.action(o))
    assert np.all(ImitationModel(contract, conf).delta(o) == 0.0)


def test_model_spec_entry_is_checked():
    assert (
        parse_spec(None, "m")
        == DEFAULT_SPEC
        == {
            "dv_max_m_s": 0.3,
            "domega_max_rad_s": 0.5,
            "base": "classical",
            "blend_alpha": 0.5,
            "cap_speed": False,
            "cap_turn": False,
        }
    )
    good = '{"dv_max_m_s": 1.0, "domega_max_rad_s": 1.5, "base": "blend", "blend_alpha": 0.25}'
    # a file older than the cap entries was trained without them
    assert parse_spec(good, "m") == {
        **WIDE,
        "base": "blend",
        "blend_alpha": 0.25,
        "cap_speed": False,
        "cap_turn": False,
    }
    capped = good.replace("}", ', "cap_speed": true}')
    assert parse_spec(capped, "m")["cap_speed"] is True
    turn = good.replace("}", ', "cap_turn": true}')
    assert parse_spec(turn, "m")["cap_turn"] is True and not parse_spec(turn, "m")["cap_speed"]
    for bad in (
        '{"dv_max_m_s": 1.0}',
        "not json",
        good.replace("1.0", "-1"),
        good.replace('blend"', 'x"'),
        capped.replace("true", '"yes"'),
        turn.replace("true", "1"),
    ):
        with pytest.raises(ConfigError, match=SPEC_KEY):
            parse_spec(bad, "m")


def test_a_run_saves_its_spec_in_every_model_file_and_the_policy_runs_under_it(tmp_path):
    from policies.learned import DEFAULT_MODEL, cached_model
    from policies.residual import OnnxModel
    from train.export import export_onnx
    from train.train import train

    base = load_conf()
    conf = dataclasses.replace(
        base,
        total_steps=32,
        n_envs=1,
        progress_bar=False,
        checkpoint_every_steps=32,
        env={**base.env, "env": {"time_limit_s": 3.0}},
        randomisation=dataclasses.replace(base.randomisation, scenarios={"thesis-line": 1.0}),
        ppo=dataclasses.replace(base.ppo, n_steps=32, batch_size=32, n_epochs=1, critic_warmup_steps=0),
        validation=dataclasses.replace(base.validation, every_steps=0),
    )
    train(conf, tmp_path / "run", vec="dummy")
    for name in ("final_model.zip", "checkpoints/residual_32_steps.zip"):
        assert TorchModel(tmp_path / "run" / name).bounds == WIDE, name
    onnx = tmp_path / "run" / "final.onnx"
    assert export_onnx(tmp_path / "run" / "final_model.zip", onnx)["spec"] == {
        **WIDE,
        "base": "imitate",
        "blend_alpha": 0.5,
        "cap_speed": True,
        "cap_turn": True,
    }
    model = OnnxModel(onnx)
    assert model.bounds == WIDE
    policy = ResidualPolicy(model, SharedConf())  # a default contract: the model's bounds win
    assert action_bounds(policy.core.conf.contract) == WIDE
    shipped = cached_model(DEFAULT_MODEL)  # trained under the shipped config: its bounds, base and cap
    assert shipped.bounds == WIDE == load_conf().env["shared"]["contract"]
    assert shipped.spec == action_spec(ContractConf(**WIDE), run_residual(load_conf()))
    assert action_bounds(ResidualPolicy(shipped, SharedConf()).core.conf.contract) == shipped.bounds


def test_a_model_corrects_the_base_it_was_trained_on():
    model = ImitationModel(ContractConf(**WIDE), ResidualConf(base="blend", blend_alpha=0.25))
    policy = ResidualPolicy(model, SharedConf(), ResidualConf(base="classical"))
    assert (policy.residual.base, policy.residual.blend_alpha) == ("blend", 0.25)
    assert ResidualPolicy(None, SharedConf()).residual.base == "classical"  # no model: the default


def test_a_speed_capped_residual_slows_or_steers_but_never_drives_faster_than_its_base():
    from policies.contract import cap_speed, executed_v

    contract = ContractConf(**WIDE)
    free, capped = ResidualConf(base="imitate"), ResidualConf(base="imitate", cap_speed=True)
    rng = np.random.default_rng(5)
    changed = 0
    for k in range(3000):
        o = rng.uniform(-1, 1, OBS_SIZE).astype(np.float32)
        if k % 3 == 0:
            o[0:2] *= 0.03  # stick released
        d = rng.uniform(-0.6, 0.6, 3).astype(np.float32)
        base, a_free, a_cap = (
            base_action(o, free, contract),
            compose(o, d, free, contract),
            compose(o, d, capped, contract),
        )
        v_base, v_free, v_cap = (executed_v(o, a, contract) for a in (base, a_free, a_cap))
        assert min(0.0, v_base) - 1e-5 <= v_cap <= max(0.0, v_base) + 1e-5
        assert a_cap[0] == a_free[0] and a_cap[2] == a_free[2]  # α and the turn: the network's
        if min(0.0, v_base) <= v_free <= max(0.0, v_base):
            np.testing.assert_array_equal(a_cap, a_free)  # inside the cap: untouched
        else:
            changed += 1
            assert abs(v_cap) < abs(v_free) or np.sign(v_cap) != np.sign(v_free)
        np.testing.assert_array_equal(compose(o, np.zeros(3), capped, contract), base)
    assert changed > 300
    # where the base stands still (a reflex's stop), a forward correction does not move the chair
    o = np.zeros(OBS_SIZE, np.float32)
    stop = np.array([-1.0, 0.0, 0.0], np.float32)
    forward = np.array([-1.0, 0.1, 0.3], np.float32)
    assert executed_v(o, cap_speed(o, forward, stop, contract), contract) == 0.0
    with pytest.raises(ConfigError, match="speed-capped"):
        compose(o, np.zeros(3), ResidualConf(cap_speed=True))
    model = ImitationModel(contract, ResidualConf(base="imitate"))
    model.spec = {**model.spec, "cap_speed": True}
    assert ResidualPolicy(model, SharedConf()).residual.cap_speed  # the policy runs the model's cap


def test_a_turn_capped_residual_turns_between_the_user_and_its_base_never_beyond():
    """cap_turn: the executed yaw rate lies between the stick's and the base's (the stack's, for the
    imitate base); inside that range the network's action is untouched, and α and Δv stay the network's."""
    from policies.contract import cap_turn, executed_omega, observed_commands

    contract = ContractConf(**WIDE)
    free = ResidualConf(base="imitate", cap_speed=True)
    capped = ResidualConf(base="imitate", cap_speed=True, cap_turn=True)
    rng = np.random.default_rng(7)
    changed = 0
    for _ in range(3000):
        o = rng.uniform(-1, 1, OBS_SIZE).astype(np.float32)
        d = rng.uniform(-0.6, 0.6, 3).astype(np.float32)
        base, a_free, a_cap = (
            base_action(o, free, contract),
            compose(o, d, free, contract),
            compose(o, d, capped, contract),
        )
        w_user = observed_commands(o, contract)[0].omega_rad_s
        w_base, w_free, w_cap = (executed_omega(o, a, contract) for a in (base, a_free, a_cap))
        lo, hi = min(w_user, w_base), max(w_user, w_base)
        assert lo - 1e-5 <= w_cap <= hi + 1e-5
        assert a_cap[0] == a_free[0] and a_cap[1] == a_free[1]
        if lo <= w_free <= hi:
            np.testing.assert_array_equal(a_cap, a_free)
        else:
            changed += 1
        np.testing.assert_array_equal(compose(o, np.zeros(3), capped, contract), base)
    assert changed > 300
    # the user asks no turn and the base none: a turn of the network's own is removed
    o = np.zeros(OBS_SIZE, np.float32)
    straight = np.array([1.0, 0.0, 0.0], np.float32)
    assert executed_omega(o, cap_turn(o, np.array([1.0, 0.0, 0.4], np.float32), straight, contract), contract) == 0.0
    with pytest.raises(ConfigError, match="turn-capped"):
        compose(o, np.zeros(3), ResidualConf(cap_turn=True))
