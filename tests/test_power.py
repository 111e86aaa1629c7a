"""train.evaluation.power / wheelnav power: the vectorised interval is evaluate's, the odds follow the binomial where
they can be computed by hand, only fall as the candidate keeps more of the reference's events, and bad
records are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import binom

from classic.errors import ConfigError
from train.evaluation.metrics import bootstrap_ci, per_km
from train.evaluation.power import PowerConf, event_rows, pass_probability, per_km_ci
from wheelnav.cli import main


def records(events, distance_m=100.0, controller="classical"):
    return [
        {
            "controller": controller,
            "scenario": "city",
            "user": "tremor",
            "seed": i,
            "falls": e,
            "collisions": 0,
            "success": e == 0,
            "distance_m": distance_m,
            "error": None,
        }
        for i, e in enumerate(events)
    ]


def test_the_vectorised_interval_is_the_one_evaluate_reports():
    rng = np.random.default_rng(3)
    rows = np.stack([rng.poisson(0.1, 150).astype(float), rng.uniform(20.0, 300.0, 150)], axis=1)
    expected = bootstrap_ci(rows, per_km, np.random.default_rng(11), n_boot=500)
    idx = np.random.default_rng(11).integers(0, len(rows), size=(500, len(rows)))
    got = per_km_ci(rows[:, 0], rows[:, 1] / 1000.0, idx, 0.95)
    assert got == pytest.approx(expected, rel=1e-12)


def test_equal_episodes_with_one_event_each_give_the_binomial_odds():
    # every reference episode: one event in 100 m, so its interval has no width (10 per km exactly), and
    # a candidate keeping each event with probability r passes when Binomial(n, r) <= n / 2 (its
    # interval's top stays below 10 per km whenever it holds fewer than all n events)
    n = 200
    conf = PowerConf(ratios=(0.55, 0.5, 0.3), episodes=(n,), trials=400, n_boot=300)
    result = pass_probability(event_rows(records([1] * 50)), conf)
    assert result["reference_per_km"] == pytest.approx(10.0)
    assert result["reference_per_km_ci"] == pytest.approx([10.0, 10.0])
    odds = result["pass_probability"][n]
    for ratio in (0.55, 0.5, 0.3):
        exact = binom.cdf(n // 2, n, ratio)  # 0.09, 0.53, 1.00
        assert odds[ratio] == pytest.approx(exact, abs=0.08), ratio


def test_the_odds_only_fall_as_the_candidate_keeps_more_events_and_repeat_by_seed():
    events = [0] * 170 + [1] * 24 + [2] * 5 + [3]  # rare events clustered on a few episodes, as the stack's
    rows = event_rows(records(events, distance_m=120.0))
    conf = PowerConf(ratios=(0.0, 0.1, 0.2, 0.3, 0.5, 0.8, 1.0), episodes=(100, 300), trials=60, n_boot=400)
    result = pass_probability(rows, conf)
    for n, odds in result["pass_probability"].items():
        values = [odds[r] for r in conf.ratios]
        assert values == sorted(values, reverse=True), (n, values)
        assert values[-1] <= 0.05  # all kept: half the events only by the luck of two independent draws
        assert values[0] > 0.9  # none kept: fails only when the reference's interval reaches 0
    assert pass_probability(rows, conf) == result


def test_bad_records_and_grids_are_refused():
    good = records([0, 1, 0])
    with pytest.raises(ConfigError, match="errored"):
        event_rows([*good, {**good[0], "seed": 9, "error": "boom"}])
    with pytest.raises(ConfigError, match="no distance"):
        event_rows(records([1, 0], distance_m=0.0))
    with pytest.raises(ConfigError, match="no reference"):
        event_rows([])
    for bad in ({"ratios": (1.5,)}, {"ratios": ()}, {"episodes": (0,)}, {"trials": 0}, {"level": 1.0}):
        with pytest.raises(ConfigError):
            PowerConf(**bad)


def test_the_command_prints_the_table_and_json(tmp_path, capsys):
    path = tmp_path / "ep.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in records([0] * 40 + [1] * 10)))
    assert main(["power", str(path), "--ratios", "0.5,0", "--episodes", "50", "--trials", "5"]) == 0
    out = capsys.readouterr().out
    assert "10 events in 50 episodes" in out and "| 0.5 |" in out and "| 0 |" in out
    assert main(["power", str(path), "--episodes", "50", "--trials", "5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["reference_events"] == 10
    assert main(["power", str(path), "--reference", "learned"]) == 2
    assert "no episodes of controller 'learned'" in capsys.readouterr().err
