"""train.evaluation.aggregate / wheelnav aggregate: rliable's estimators against values computed by hand."""

from __future__ import annotations

import json

import numpy as np
import pytest

from classic.errors import ConfigError
from train.evaluation.aggregate import (
    iqm,
    median_run,
    probability_of_improvement,
    probability_of_improvement_ci,
    stratified_bootstrap_ci,
)
from wheelnav.cli import main


def test_iqm_is_the_mean_of_the_middle_half():
    # 8 scores -50, 1, 2, 3, 4, 5, 6, 100: a quarter (2) cut from each end -> mean of 2, 3, 4, 5
    assert iqm([[1.0, 100.0], [3.0, 4.0], [5.0, 6.0], [-50.0, 2.0]]) == pytest.approx(3.5)
    # 5 runs, one task: int(0.25 * 5) = 1 cut from each end -> mean of 2, 3, 10
    assert iqm([1.0, 2.0, 3.0, 10.0, 99.0]) == pytest.approx(5.0)
    with pytest.raises(ConfigError):
        iqm([[np.nan]])


def test_probability_of_improvement_by_hand():
    # x = (3, 1), y = (2, 2): pairs 3>2, 3>2, 1<2, 1<2 -> 1/2; ties count half: x = (2, 2) -> 1/2
    assert probability_of_improvement([[3.0], [1.0]], [[2.0], [2.0]]) == pytest.approx(0.5)
    assert probability_of_improvement([[2.0], [2.0]], [[2.0], [2.0]]) == pytest.approx(0.5)
    # two tasks: task 0 all better (1), task 1 x = (1, 5) against y = (2, 3, 4): 3 of 6 pairs -> 1/2; mean 0.75
    x = [[9.0, 1.0], [9.0, 5.0]]
    y = [[0.0, 2.0], [0.0, 3.0], [0.0, 4.0]]
    assert probability_of_improvement(x, y) == pytest.approx(0.75)
    lo, hi = probability_of_improvement_ci(x, y, np.random.default_rng(0), reps=500)
    assert 0.5 <= lo <= 0.75 <= hi <= 1.0
    with pytest.raises(ConfigError, match="tasks"):
        probability_of_improvement([[1.0, 2.0]], [[1.0]])


def test_the_stratified_bootstrap_resamples_runs_within_each_task():
    # task 0 constant 1, task 1 constant 3: any within-task resample has mean 2; resampling across
    # tasks would not
    scores = np.array([[1.0, 3.0]] * 6)
    assert stratified_bootstrap_ci(scores, np.mean, np.random.default_rng(1), reps=300) == pytest.approx((2.0, 2.0))
    a = np.random.default_rng(2).normal(size=(10, 3))
    lo, hi = stratified_bootstrap_ci(a, iqm, np.random.default_rng(3), reps=500)
    assert lo < iqm(a) < hi


def test_the_median_run_is_shipped_not_the_best():
    assert median_run({"s0": 0.3, "s1": 0.9, "s2": 0.5, "s3": 0.1, "s4": 0.7}) == "s2"
    assert median_run({"a": 1.0, "b": 2.0, "c": 3.0, "d": 4.0}) == "b"  # even: the lower middle
    assert median_run({"b": 1.0, "a": 1.0, "c": 1.0}) == "b"  # ties by name: a, b, c
    with pytest.raises(ConfigError):
        median_run({"a": float("nan")})


def test_the_command_scores_each_seed_by_its_paired_ratio(tmp_path, capsys):
    def rec(controller, seed, events, scenario):
        return {
            "controller": controller,
            "scenario": scenario,
            "user": "u",
            "seed": seed,
            "falls": events,
            "collisions": 0,
            "success": True,
            "distance_m": 1000.0,
            "error": None,
        }

    # classical: 1 event on every episode; seed k of the recipe: an event on the first k+1 of 10
    recs = [rec("classical", s, 1, sc) for sc in ("city", "city-dense") for s in range(10)]
    for k in range(5):
        recs += [rec(f"learned@seed{k}.zip", s, int(s <= k), sc) for sc in ("city", "city-dense") for s in range(10)]
    path = tmp_path / "e.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in recs))
    assert main(["aggregate", str(path), "--json", "--reps", "200"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ratio_by_run"]["learned@seed0.zip"] == pytest.approx([0.1, 0.1])
    assert out["iqm"] == pytest.approx(0.3) and out["median_run"] == "learned@seed2.zip"
    assert main(["aggregate", str(path), "--runs", "learned@seed[01]*", "--versus", "learned@seed[34]*"]) == 0
    assert "probability of improvement over 2 runs: 1.00" in capsys.readouterr().out
    assert main(["aggregate", str(path), "--runs", "nothing*"]) == 2
