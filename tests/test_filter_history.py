"""policies.safety_filter with a memory: the InteractionHistory (online = batch, by hand), a critic that
reads it, the hold of a stop, the reset between episodes, and the model file's checks."""

from __future__ import annotations

import numpy as np
import pytest

from classic.errors import ConfigError
from policies.contract import OBS_INDEX, OBS_SIZE
from policies.safety_filter import CONTROL_DT_S, InteractionHistory, SafetyFilterModel, save_filter
from train.safety_critic import CriticConf, dataset, filter_meta
from wheelenv.chair import ChairConf

STOP_ONLY = {"speed_scales": [0.0], "turn_offsets_rad_s": [0.0]}


def _obs(classical_v=0.5, reflex=0.0):
    o = np.zeros(OBS_SIZE, np.float32)
    o[[OBS_INDEX["autonomy_v"], OBS_INDEX["classical_v"]]] = classical_v
    o[OBS_INDEX["reflex_obstacle"]] = reflex
    o[[OBS_INDEX[f"negative_{k}"] for k in range(7)]] = 1.0  # no drop in sight
    return o


def test_the_control_period_is_the_simulated_chairs():
    assert ChairConf.control_dt_s == CONTROL_DT_S


def test_history_online_equals_batch_and_averages_by_hand():
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, (50, OBS_SIZE)).astype(np.float32)
    h = InteractionHistory((1.0, 3.0))
    batch = h.features(obs)
    h.reset()
    online = np.stack([h.update(o) for o in obs])
    assert np.array_equal(batch, online) and batch.shape == (50, 14)
    # the obstacle reflex deciding every tick: after n ticks its tau = 1 s average is 1 - 0.9 ** n
    h.reset()
    for _ in range(10):
        f = h.update(_obs(reflex=1.0))
    assert f[0] == pytest.approx(1.0 - 0.9 ** 10, rel=1e-5)
    assert f[7] == pytest.approx(1.0 - (1.0 - 0.1 / 3.0) ** 10, rel=1e-5)
    assert f[6] == pytest.approx(0.0)  # no drop ahead
    with pytest.raises(ConfigError):
        InteractionHistory((0.0,))


def _history_critic():
    """risk = sigmoid(40 (tanh(h) + tanh(v / v_full) - 2 tanh(0.5))), h the obstacle reflex's tau = 1 s
    average: at v = 0.5 v_full risky once h > 0.5 (the reflex deciding 7 ticks in a row); a stop never."""
    n = OBS_SIZE + 2 + 7
    w0 = np.zeros((n, 2), np.float32)
    w0[OBS_SIZE + 2, 0] = 1.0
    w0[OBS_SIZE, 1] = 1.0
    out = (np.array([[40.0], [40.0]], np.float32), np.array([-80.0 * np.tanh(0.5)], np.float32))
    return [(w0, np.zeros(2, np.float32)), out]


def _model(tmp_path, layers, **meta):
    path = save_filter(tmp_path / "h.npz", layers, {**filter_meta(CriticConf(), (1.0, 1.0)), **STOP_ONLY,
                                                    "history_taus_s": [1.0], **meta})
    return SafetyFilterModel(path)


def _stopped(model, obs) -> bool:
    delta = model.delta(obs)
    return bool(np.any(delta != 0.0))


def test_a_critic_with_a_history_acts_on_what_has_been_happening_and_forgets_it_at_reset(tmp_path):
    model = _model(tmp_path, _history_critic())
    acted = [_stopped(model, _obs(reflex=1.0)) for _ in range(12)]
    first = acted.index(True)
    assert 5 <= first <= 8 and all(acted[first:])  # 1 - 0.9 ** n > 0.5 from n = 7
    model.reset()
    assert not _stopped(model, _obs(reflex=1.0))  # a new episode: no past
    # the same observation with no past and no hold is the plain stack's command
    assert not _stopped(model, _obs(reflex=0.0))


def test_a_hold_keeps_the_stop_after_the_risk_drops(tmp_path):
    model = _model(tmp_path, _history_critic(), hold_s=0.5)
    while not _stopped(model, _obs(reflex=1.0)):
        pass
    # the reflex stops deciding: the tau = 1 s average falls below 0.5 within ~5 ticks, the hold lasts 5
    after = [_stopped(model, _obs(reflex=0.0)) for _ in range(30)]
    assert all(after[:5]) and not any(after[-10:])
    hold_free = _model(tmp_path, _history_critic())
    while not _stopped(hold_free, _obs(reflex=1.0)):
        pass
    free = [_stopped(hold_free, _obs(reflex=0.0)) for _ in range(30)]
    assert sum(after) > sum(free)


def test_a_history_model_file_must_read_the_history(tmp_path):
    w0 = np.zeros((OBS_SIZE + 2, 1), np.float32)
    layers = [(w0, np.zeros(1, np.float32)), (np.ones((1, 1), np.float32), np.zeros(1, np.float32))]
    with pytest.raises(ConfigError, match="must read 50 inputs"):
        _model(tmp_path, layers)
    with pytest.raises(ConfigError, match="hold_s"):
        _model(tmp_path, _history_critic(), hold_s=-1.0)


def test_the_dataset_appends_the_history_and_refuses_counterfactual_rows():
    rng = np.random.default_rng(1)
    x = rng.uniform(-1, 1, (40, OBS_SIZE + 2)).astype(np.float32)
    r = {"x": x, "event": np.zeros(40, bool), "truncated": False, "index": 0, "noise": 0.0, "shield": True}
    d = dataset([r], 20, (1.0, 10.0))
    assert d["x"].shape == (40, OBS_SIZE + 2 + 14)
    assert np.array_equal(d["x"][:, OBS_SIZE + 2:], InteractionHistory((1.0, 10.0)).features(x[:, :OBS_SIZE]))
    with pytest.raises(ConfigError, match="counterfactual"):
        dataset([{**r, "branch_x": x[:3], "branch_y": np.zeros(3, bool)}], 20, (1.0,))
