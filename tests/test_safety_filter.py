"""policies.safety_filter / train.safety_critic: the filter's choice under hand-made critics (keep the
base when safe, the nearest safe candidate, the least risk, never faster than the base), its model file,
the labels, the AUC, the supervised fit, and one rollout in pybullet (shape, determinism)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from classic.errors import ConfigError
from policies.contract import OBS_INDEX, OBS_SIZE, ContractConf, blended, decode_action, observed_commands
from policies.residual import compose, load_model
from policies.safety_filter import FILTER_RESIDUAL, WIDE, SafetyFilterModel, mlp_risk, save_filter
from train.critic_rollouts import load_rollouts, rollout, save_rollouts
from train.safety_critic import CriticConf, dataset, filter_meta, fit, label, roc_auc

V_IN = OBS_SIZE  # the critic's input index of v / v_full


def _obs(stick=(0.0, 0.0), auto=(0.0, 0.0), classical=(0.0, 0.0)):
    o = np.zeros(OBS_SIZE, np.float32)
    o[[OBS_INDEX["stick_forward"], OBS_INDEX["stick_turn"]]] = stick
    o[[OBS_INDEX["autonomy_v"], OBS_INDEX["autonomy_omega"]]] = auto
    o[[OBS_INDEX["classical_v"], OBS_INDEX["classical_omega"]]] = classical
    return o


def _speed_critic(v_risky: float, gain: float = 40.0):
    """risk = sigmoid(gain (tanh(v) - tanh(v_risky))): above 0.5 exactly when v > v_risky (m/s)."""
    w0 = np.zeros((OBS_SIZE + 2, 1), np.float32)
    w0[V_IN, 0] = 1.0
    return [(w0, np.zeros(1, np.float32)),
            (np.array([[gain]], np.float32), np.array([-gain * np.tanh(v_risky)], np.float32))]


def _save(tmp_path, layers, **meta):
    conf = CriticConf()
    return save_filter(tmp_path / "f.npz", layers, {**filter_meta(conf, (1.0, 1.0)), **meta})


def _executed(model, obs):
    action = compose(obs, model.delta(obs), FILTER_RESIDUAL, model.contract)
    return blended(decode_action(action, model.contract), *observed_commands(obs, model.contract))


def test_the_filter_keeps_a_safe_base_command_and_slows_a_risky_one_to_the_nearest_safe_candidate(tmp_path):
    model = SafetyFilterModel(_save(tmp_path, _speed_critic(0.5)))
    slow = _obs(auto=(0.3, 0.1), classical=(0.3, 0.1))
    assert np.array_equal(model.delta(slow), np.zeros(3, np.float32))
    fast = _obs(auto=(0.9, 0.2), classical=(0.9, 0.2))
    v, w = _executed(model, fast)
    # candidates 0.7 x 0.9 = 0.63 (risky), 0.4 x 0.9 = 0.36 (safe): the nearer safe one, on the same arc
    assert v == pytest.approx(0.36, abs=1e-5) and w == pytest.approx(0.08, abs=1e-5)
    assert model.risk(fast, [v], [w])[0] <= model.threshold


def test_with_every_candidate_risky_the_filter_takes_the_least_risk(tmp_path):
    model = SafetyFilterModel(_save(tmp_path, _speed_critic(-0.5, gain=2.0)))  # risky whatever the speed
    v, w = _executed(model, _obs(auto=(0.9, 0.4), classical=(0.9, 0.4)))
    assert v == pytest.approx(0.0, abs=1e-6)  # the least speed, the least risk ...
    assert w == pytest.approx(0.3, abs=1e-6)  # ... and of those (this critic reads v alone) the nearest


def test_a_stop_only_filter_stops_the_chair_when_it_flags_and_is_the_stack_otherwise(tmp_path, capsys):
    from wheelnav.cli import main

    stop_only = {"speed_scales": [0.0], "turn_offsets_rad_s": [0.0]}
    model = SafetyFilterModel(_save(tmp_path, _speed_critic(0.5), **stop_only))
    slow = _obs(auto=(0.3, 0.1), classical=(0.3, 0.1))
    assert np.array_equal(model.delta(slow), np.zeros(3, np.float32))
    v, w = _executed(model, _obs(auto=(0.9, 0.4), classical=(0.9, 0.4)))
    assert v == pytest.approx(0.0, abs=1e-6) and w == pytest.approx(0.0, abs=1e-6)
    for flag in ("--speed-scales", "--turn-offsets"):
        assert main(["train-critic", flag, "", "--out", str(tmp_path / "run")]) == 2
        assert main(["train-critic", flag, "fast", "--out", str(tmp_path / "run")]) == 2


def test_the_filter_never_drives_faster_than_the_base_nor_the_other_way(tmp_path):
    rng = np.random.default_rng(3)
    w0, b0 = rng.normal(0, 1.0, (OBS_SIZE + 2, 16)), rng.normal(0, 1, 16)
    layers = [(w0.astype(np.float32), b0.astype(np.float32)),
              (rng.normal(0, 1.0, (16, 1)).astype(np.float32), np.zeros(1, np.float32))]
    model = SafetyFilterModel(_save(tmp_path, layers, threshold=0.3))
    acted = 0
    for _ in range(300):
        obs = rng.uniform(-1, 1, OBS_SIZE).astype(np.float32)
        _, vb, _ = model.base_command(obs)
        v, _ = _executed(model, obs)
        assert min(0.0, vb) - 1e-5 <= v <= max(0.0, vb) + 1e-5
        acted += bool(np.any(model.delta(obs)))
    assert 0 < acted < 300  # the random critic accepts some commands and refuses others


def test_a_filter_file_loads_through_load_model_and_bad_files_are_config_errors(tmp_path):
    path = _save(tmp_path, _speed_critic(0.5))
    model = load_model(path)
    assert isinstance(model, SafetyFilterModel) and model.backend == "numpy"
    assert model.spec["base"] == "imitate" and model.spec["cap_speed"] is True
    assert model.bounds == {"dv_max_m_s": WIDE.dv_max_m_s, "domega_max_rad_s": WIDE.domega_max_rad_s}
    with pytest.raises(ConfigError, match="threshold"):
        SafetyFilterModel(_save(tmp_path, _speed_critic(0.5), threshold=1.5))
    with pytest.raises(ConfigError, match="inputs"):
        SafetyFilterModel(_save(tmp_path, [(np.zeros((5, 1), np.float32), np.zeros(1, np.float32))]))
    with pytest.raises(ConfigError, match="spec"):
        SafetyFilterModel(_save(tmp_path, _speed_critic(0.5), spec={"base": "classical"}))
    with pytest.raises(ConfigError, match="lacks"):
        save_filter(tmp_path / "g.npz", _speed_critic(0.5), {"threshold": 0.5})
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip at all")
    with pytest.raises(ConfigError, match="cannot load"):
        load_model(junk)


def test_labels_mark_the_horizon_before_each_event_and_drop_the_unknown_tail():
    event = np.zeros(12, bool)
    event[[1, 8]] = True
    y, keep = label(event, truncated=False, horizon=3)
    assert np.flatnonzero(y).tolist() == [0, 1, 6, 7, 8]
    assert keep.all()
    y, keep = label(np.zeros(10, bool), truncated=True, horizon=3)
    assert not y.any() and np.flatnonzero(~keep).tolist() == [7, 8, 9]


def test_roc_auc_is_the_mann_whitney_statistic():
    from scipy.stats import mannwhitneyu

    rng = np.random.default_rng(4)
    y = rng.random(300) < 0.2
    score = rng.normal(0, 1, 300) + 1.0 * y
    u = mannwhitneyu(score[y], score[~y]).statistic
    assert roc_auc(y, score) == pytest.approx(u / (y.sum() * (~y).sum()))
    assert roc_auc(np.array([0, 1], bool), np.array([0.0, 1.0])) == 1.0
    assert roc_auc(np.zeros(4, bool), np.arange(4.0)) is None


def _synthetic_rollouts(rng, n=40, length=120):
    """Episodes whose steps are risky exactly when the executed speed input exceeds 0.6."""
    out = []
    for k in range(n):
        x = rng.uniform(-1, 1, (length, OBS_SIZE + 2)).astype(np.float32)
        out.append({"index": k, "seed": k, "x": x, "event": x[:, V_IN] > 0.6, "truncated": False,
                    "noise": 0.0, "shield": False, "stick_full": (1.0, 1.0)})
    return out


def test_the_fit_learns_a_risk_the_data_holds_and_measures_it_on_held_out_episodes():
    rollouts = _synthetic_rollouts(np.random.default_rng(5))
    conf = dataclasses.replace(CriticConf(), epochs=30, batch_size=256, learning_rate=3e-3, workers=1)
    layers, metrics = fit(dataset(rollouts, horizon=1), conf, progress=False)
    assert metrics["holdout_auc"] > 0.95
    assert metrics["holdout_events"] == metrics["holdout_events_flagged"] > 0
    x = np.zeros((2, OBS_SIZE + 2), np.float32)
    x[:, V_IN] = (0.0, 0.95)
    p = mlp_risk(layers, x)
    assert p[0] < 0.5 < p[1]


def test_rollouts_round_trip_through_their_file(tmp_path):
    rollouts = _synthetic_rollouts(np.random.default_rng(6), n=3, length=7)
    back = load_rollouts(save_rollouts(rollouts, tmp_path / "r.npz"))
    assert [r["index"] for r in back] == [0, 1, 2]
    for a, b in zip(rollouts, back, strict=True):
        assert np.array_equal(a["x"], b["x"]) and np.array_equal(a["event"], b["event"])
        assert b["stick_full"] == (1.0, 1.0)
    with pytest.raises(ConfigError, match="cannot read"):
        load_rollouts(tmp_path / "missing.npz")
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(ConfigError, match="not a rollouts file"):
        load_rollouts(other)


def test_a_rollout_in_pybullet_is_deterministic_and_records_what_the_chair_executed():
    conf = dataclasses.replace(CriticConf(), max_steps=25, workers=1)
    job = (0, 12345, 0.4, False)
    a, b = rollout(job, conf), rollout(job, conf)
    assert a["x"].shape == (25, OBS_SIZE + 2) and a["event"].dtype == bool and a["truncated"]
    assert np.array_equal(a["x"], b["x"])
    assert np.all(np.abs(a["x"][:, :OBS_SIZE]) <= 1.0)
    contract = ContractConf()
    assert np.all(np.abs(a["x"][:, V_IN]) <= contract.v_max_m_s / a["stick_full"][0] + 1e-6)


def test_train_critic_command_fits_saved_rollouts_and_writes_a_loadable_filter(tmp_path, capsys):
    import json

    from wheelnav.cli import main

    path = save_rollouts(_synthetic_rollouts(np.random.default_rng(7), n=10, length=50), tmp_path / "r.npz")
    out = tmp_path / "run"
    assert main(["train-critic", "--rollouts", str(path), "--epochs", "2", "--out", str(out),
                 "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 10 and summary["steps"] == 500 and summary["holdout_steps"] == 100
    assert isinstance(load_model(out / "safety_filter.npz"), SafetyFilterModel)
    assert main(["train-critic", "--rollouts", str(tmp_path / "none.npz"), "--out", str(out)]) == 2
    # with a history and a hold: the model file says so and its critic reads the history
    assert main(["train-critic", "--rollouts", str(path), "--epochs", "1", "--history-taus", "1,5",
                 "--hold-s", "0.5", "--out", str(tmp_path / "hist"), "--no-progress"]) == 0
    model = load_model(tmp_path / "hist" / "safety_filter.npz")
    assert model.history.taus_s == (1.0, 5.0) and model.hold_ticks == 5
    assert model.layers[0][0].shape[0] == OBS_SIZE + 2 + 14
    assert main(["train-critic", "--history-taus", "1,x", "--out", str(tmp_path / "bad")]) == 2


def test_the_learned_factory_runs_a_filter_file_as_the_chair_would(tmp_path):
    from policies.learned import make_policy

    policy = make_policy(_save(tmp_path, _speed_critic(0.5)))
    assert policy.describe()["backend"] == "numpy" and policy.describe()["base"] == "imitate"
    assert policy.residual.cap_speed and policy.core.conf.shield
    assert make_policy(_save(tmp_path, _speed_critic(0.5)), shield=False).name == "learned-noshield"


def test_an_interrupted_collection_resumes_from_its_checkpoint_and_refuses_another_plan(tmp_path,
                                                                                         monkeypatch):
    import train.critic_rollouts as sc

    ran = []

    def fake_worker(args):
        (k, seed, noise, shield), *_ = args
        ran.append(k)
        x = np.zeros((4, OBS_SIZE + 2), np.float32)
        return {"index": k, "seed": seed, "x": x, "event": np.zeros(4, bool), "truncated": True,
                "noise": noise, "shield": shield, "stick_full": (1.0, 1.0)}

    monkeypatch.setattr(sc, "_worker", fake_worker)
    path = tmp_path / "rollouts.npz"
    conf = dataclasses.replace(CriticConf(), episodes=3, workers=1)
    assert [r["index"] for r in sc.collect(conf, progress=False, checkpoint=path)] == [0, 1, 2]
    ran.clear()
    more = sc.collect(dataclasses.replace(conf, episodes=5), progress=False, checkpoint=path)
    assert ran == [3, 4] and [r["index"] for r in more] == [0, 1, 2, 3, 4]
    with pytest.raises(ConfigError, match="another plan"):
        sc.collect(dataclasses.replace(conf, seed=1), progress=False, checkpoint=path)
