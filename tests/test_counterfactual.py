"""train.counterfactual: a forked branch is what the simulator would have done and leaves the episode
unchanged, the candidates' rows and labels, the filter's decision at a branch point, the loss weights of
behaviour and counterfactual rows, and the rollouts file keeping the counterfactual rows."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from classic.errors import ConfigError, WheelnavError
from policies.contract import OBS_SIZE
from policies.safety_filter import (
    SafetyFilterModel,
    base_command,
    candidate_commands,
    choose_index,
    save_filter,
)
from train.counterfactual import (
    BranchConf,
    Brancher,
    branch_outcomes,
    branch_points,
    decision_metrics,
    in_fork,
)
from train.critic_rollouts import _env, load_rollouts, rollout, save_rollouts
from train.safety_critic import CriticConf, dataset, filter_meta, sample_weights

SHORT = {"option_s": 0.2, "horizon_s": 0.5}


def _proposal(tmp_path, bias: float = -5.0):
    """A filter file whose critic's risk is sigmoid(bias) everywhere (no branch point by risk)."""
    layers = [(np.zeros((OBS_SIZE + 2, 1), np.float32), np.array([bias], np.float32))]
    return save_filter(tmp_path / "proposal.npz", layers, filter_meta(CriticConf(), (1.0, 1.0)))


def test_a_forked_branch_is_exactly_what_the_simulator_does_and_leaves_the_parent_unchanged():
    env = _env(True)
    env.reset(seed=4321)
    for _ in range(5):
        env.step(np.zeros(3, np.float32))

    def drive():
        out = []
        for _ in range(8):
            _, _, _, _, info = env.step(np.array([0.0, 0.3, 0.5], np.float32))
            out.append((info["x_m"], info["y_m"], info["theta_rad"]))
        return out

    forked = in_fork(drive)
    assert len(forked) == 8
    assert drive() == forked  # the parent, driven the same way afterwards, meets the same states


def test_a_failing_branch_raises_with_the_childs_traceback():
    def broken():
        raise ValueError("boom in the child")

    with pytest.raises(WheelnavError, match="boom in the child"):
        in_fork(broken)


def test_branching_leaves_the_rollout_unchanged_and_labels_every_candidate(tmp_path):
    conf = dataclasses.replace(CriticConf(), max_steps=24, workers=1)
    brancher = Brancher(BranchConf(proposal=str(_proposal(tmp_path)), every_steps=10, **SHORT))
    job = (0, 777, 0.15, True)
    plain, branched = rollout(job, conf), rollout(job, conf, brancher)
    assert np.array_equal(plain["x"], branched["x"]) and np.array_equal(plain["event"], branched["event"])
    n_cand = 1 + len(brancher.model.pairs)
    assert n_cand == 1 + len(CriticConf().speed_scales) * len(CriticConf().turn_offsets_rad_s) - 1
    assert branched["branch_x"].shape == (3 * n_cand, OBS_SIZE + 2)  # steps 0, 10, 20
    assert branched["branch_y"].dtype == bool and len(plain["branch_y"]) == 0
    assert [sl.stop - sl.start for sl in branch_points(branched["branch_x"])] == [n_cand] * 3
    # each branch point's observation is the rollout's at that step; the first candidate is the base
    for sl, step in zip(branch_points(branched["branch_x"]), (0, 10, 20), strict=True):
        assert np.array_equal(branched["branch_x"][sl][0, :OBS_SIZE], plain["x"][step, :OBS_SIZE])


def test_the_branch_rows_are_the_filters_candidates_at_that_state_and_standing_still_does_not_fall(tmp_path):
    model = SafetyFilterModel(_proposal(tmp_path))
    env = _env(True)
    obs, _ = env.reset(seed=99)
    x, hit = branch_outcomes(env, obs, model, BranchConf(proposal="unused", **SHORT))
    _, vb, wb = base_command(obs, model.contract)
    v, w = candidate_commands(vb, wb, model.pairs, model.contract.omega_max_rad_s)
    assert x.shape == (1 + len(model.pairs), OBS_SIZE + 2) and np.all(x[:, :OBS_SIZE] == obs)
    assert np.allclose(x[:, OBS_SIZE], v / model.contract.v_full_m_s)
    assert np.allclose(x[:, OBS_SIZE + 1], w / model.contract.omega_full_rad_s)
    stop = 1 + model.pairs.index((0.0, 0.0))
    assert x[stop, OBS_SIZE] == 0.0 and x[stop, OBS_SIZE + 1] == 0.0
    assert not hit[stop]  # the chair at rest at its start, kept still for 0.5 s


def test_the_branch_points_are_where_the_proposal_flags_the_base_at_most_every_min_gap(tmp_path):
    risky = Brancher(BranchConf(proposal=str(_proposal(tmp_path, bias=5.0)), min_gap_steps=3,
                                every_steps=1000, **SHORT))
    obs = np.zeros(OBS_SIZE, np.float32)
    picked = [t for t in range(10) if risky.wants(obs, t) and not setattr(risky, "last", t)]
    assert picked == [0, 3, 6, 9]
    calm = Brancher(BranchConf(proposal=str(_proposal(tmp_path, bias=-5.0)), every_steps=4, **SHORT))
    assert [t for t in range(10) if calm.wants(obs, t)] == [0, 4, 8]
    with pytest.raises(ConfigError):
        BranchConf(proposal="x", option_s=3.0, horizon_s=2.0)


def test_the_filter_choice_at_a_branch_point_and_its_decision_metrics():
    # three candidates: the base (fast), slower, stop; commands in full-stick units in the last columns
    x = np.zeros((3, OBS_SIZE + 2), np.float32)
    x[:, OBS_SIZE] = [0.8, 0.4, 0.0]
    cmd = x[:, -2:]
    assert choose_index(np.array([0.2, 0.1, 0.0]), cmd, 0.5) == 0  # base accepted
    assert choose_index(np.array([0.9, 0.4, 0.0]), cmd, 0.5) == 1  # nearest accepted
    assert choose_index(np.array([0.9, 0.8, 0.7]), cmd, 0.5) == 2  # least risk
    # a critic whose risk is the speed itself: at threshold 0.5 it slows every branch point to 0.4
    w0 = np.zeros((OBS_SIZE + 2, 1), np.float32)
    w0[OBS_SIZE, 0] = 40.0
    layers = [(w0, np.array([-40.0 * 0.6], np.float32))]
    xs = np.concatenate([x, x + np.eye(1, OBS_SIZE + 2, 0, np.float32)])  # two branch points
    ys = np.array([True, False, False, False, False, True])
    m = decision_metrics(layers, xs, ys, 0.5)
    assert m == {"branch_points": 2, "acted": 2, "acted_on_safe_base": 1, "base_hits": 1, "chosen_hits": 0,
                 "avoidable_hits": 1}


def test_behaviour_and_counterfactual_rows_weigh_as_configured_and_are_kept_by_the_rollouts_file(tmp_path):
    y = np.array([1, 0, 0, 0, 1, 0], bool)
    cf = np.array([0, 0, 0, 0, 1, 1], bool)
    w = sample_weights(y, cf, cf_weight=2.0)
    assert w.mean() == pytest.approx(1.0)
    assert w[~cf].sum() * 2.0 == pytest.approx(w[cf].sum())
    assert w[~cf & y].sum() == pytest.approx(w[~cf & ~y].sum())
    rng = np.random.default_rng(3)
    rollouts = [{"index": k, "seed": k, "x": rng.random((6, OBS_SIZE + 2)).astype(np.float32),
                 "event": np.zeros(6, bool), "truncated": False, "noise": 0.0, "shield": True,
                 "stick_full": (1.0, 1.0), "branch_x": rng.random((2 * k, OBS_SIZE + 2)).astype(np.float32),
                 "branch_y": np.arange(2 * k) % 2 == 0} for k in range(3)]
    back = load_rollouts(save_rollouts(rollouts, tmp_path / "r.npz"))
    for a, b in zip(rollouts, back, strict=True):
        assert np.array_equal(a["branch_x"], b["branch_x"]) and np.array_equal(a["branch_y"], b["branch_y"])
    data = dataset(back, horizon=2)
    assert data["cf"].sum() == 6 and len(data["y"]) == 18 + 6
    assert np.array_equal(data["y"][data["cf"]], np.concatenate([r["branch_y"] for r in rollouts]))


def test_train_critic_refuses_a_missing_proposal_and_bad_noise_levels(tmp_path):
    from wheelnav.cli import main

    out = str(tmp_path / "run")
    assert main(["train-critic", "--counterfactual", str(tmp_path / "none.npz"), "--out", out]) == 2
    assert main(["train-critic", "--noise-levels", "0,lots", "--out", out]) == 2
    assert main(["train-critic", "--option-s", "2", "--out", out]) == 2  # without --counterfactual
    assert not (tmp_path / "run" / "rollouts.npz").exists()


def test_pre_event_branch_points_cover_the_window_before_the_first_event():
    from train.counterfactual import pre_event_steps

    ev = np.zeros(50, bool)
    ev[40] = ev[45] = True
    rollouts = [{"index": 3, "event": ev, "shield": True},
                {"index": 4, "event": np.zeros(9, bool), "shield": True},
                {"index": 5, "event": ev, "shield": False}]
    at = pre_event_steps(rollouts, window_s=1.0, stride=2)
    assert at == ((3, 50, (31, 33, 35, 37, 39)), (5, 50, (31, 33, 35, 37, 39)))
    assert pre_event_steps(rollouts, window_s=1.0, stride=1, shield=True) == ((3, 50, tuple(range(30, 40))),)


def test_a_replay_takes_its_sources_number_and_a_diverging_replay_is_refused(tmp_path, monkeypatch):
    import train.critic_rollouts as sc

    def r(index, seed, n=4):
        return {"index": index, "seed": seed, "x": np.zeros((n, OBS_SIZE + 2), np.float32),
                "event": np.zeros(n, bool), "truncated": False, "noise": 0.0, "shield": True,
                "stick_full": (1.0, 1.0)}

    merged = sc.merge_rollouts([r(7, 100)], [r(0, 5), r(1, 100), r(2, -1)])
    assert [m["index"] for m in merged] == [7, 8, 7, 10]

    monkeypatch.setattr(sc, "_worker", lambda args: r(args[0][0], args[0][1], n=6))
    conf = dataclasses.replace(CriticConf(), episodes=3, workers=1)
    plan = sc.episode_plan(conf)
    ok = BranchConf(proposal="unused", at_steps=((1, 6, (2, 3)),))
    got = sc.collect(conf, progress=False, branch=ok)
    assert [g["index"] for g in got] == [1] and len(got[0]["x"]) == 0 and got[0]["seed"] == plan[1][1]
    with pytest.raises(WheelnavError, match="replayed to 6 steps, not 9"):
        sc.collect(conf, progress=False, branch=BranchConf(proposal="unused", at_steps=((1, 9, (2,)),)))


def test_the_fit_learns_what_the_counterfactual_rows_say_and_measures_their_decisions():
    """Behaviour rows carry no risk; the counterfactual rows say a candidate falls exactly when it turns
    right (ω input < -0.2). The fit must learn it from them and the held-out decisions must show it."""
    from train.safety_critic import fit

    rng = np.random.default_rng(11)
    rollouts = []
    for k in range(30):
        obs = rng.uniform(-1, 1, (4, OBS_SIZE)).astype(np.float32)  # four branch points
        cand = np.array([[0.6, -0.5], [0.6, 0.0], [0.3, 0.4], [0.0, 0.0]], np.float32)  # base first
        bx = np.concatenate([np.concatenate([np.repeat(o[None], 4, 0), cand], 1) for o in obs])
        ev = np.zeros(50, bool)
        ev[-1] = k % 3 == 0  # a few behaviour events, so the behaviour group has positives too
        x = rng.uniform(-1, 1, (50, OBS_SIZE + 2)).astype(np.float32)
        rollouts.append({"index": k, "seed": k, "x": x, "event": ev, "truncated": False, "noise": 0.0,
                         "shield": True, "stick_full": (1.0, 1.0), "branch_x": bx,
                         "branch_y": bx[:, OBS_SIZE + 1] < -0.2})
    conf = dataclasses.replace(CriticConf(), epochs=60, batch_size=256, learning_rate=3e-3, workers=1,
                               cf_weight=3.0)
    _, metrics = fit(dataset(rollouts, horizon=1), conf, progress=False)
    assert metrics["cf_holdout_auc"] > 0.95
    d = metrics["cf_decisions"]["0.5"]
    assert d["base_hits"] == d["branch_points"] and d["acted"] >= 0.8 * d["branch_points"]
    assert d["chosen_hits"] == d["base_hits"] - d["acted"]  # wherever it acted, it chose a safe candidate
