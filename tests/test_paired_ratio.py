"""train.evaluation.paired_ratio / power_paired: the paired ratio of falls + collisions per km against values
computed by hand, its interval bootstrapped over seeds with the pairing kept, and the paired power model."""

from __future__ import annotations

import json

import numpy as np
import pytest

from classic.errors import ConfigError
from train.evaluation.paired_ratio import exact_ratio_interval, paired_ratio, paired_ratios, ratio_of_sums, ratio_table
from train.evaluation.power import PowerConf, event_rows
from train.evaluation.power_paired import episodes_needed, paired_pass_probability
from wheelnav.cli import main


def record(controller, seed, events=0, km=1.0, scenario="city", error=None):
    return {
        "controller": controller,
        "scenario": scenario,
        "user": "tremor",
        "seed": seed,
        "falls": events,
        "collisions": 0,
        "success": True,
        "distance_m": 1000.0 * km,
        "error": error,
    }


def test_the_ratio_is_the_ratio_of_rates_per_km_by_hand():
    # reference: 2 events in 3 km (2/3 per km); other: 1 event in 4 km (1/4 per km): R = 0.375
    recs = [record("classical", 0, 1), record("classical", 1, 1), record("classical", 2, 0)]
    recs += [record("learned", 0, 0), record("learned", 1, 1), record("learned", 2, 0, km=2.0)]
    r = paired_ratio(recs, "classical", "learned")
    assert r.ratio == pytest.approx(0.375)
    assert (r.events_reference, r.events_other, r.km_reference, r.km_other) == (2, 1, 3.0, 4.0)
    assert (r.events.gained, r.events.lost) == (0, 1) and r.events.p == 1.0
    assert r.ratio_ci[0] <= r.ratio <= r.ratio_ci[1]


def test_the_interval_keeps_the_pairing():
    # the same events on the same seeds: every resample of seeds gives R = 1 exactly; an unpaired
    # bootstrap (each controller's episodes resampled on its own) would not
    rng = np.random.default_rng(3)
    events = rng.integers(0, 3, size=60)
    recs = [record(c, s, int(e), km=0.5 + s % 3) for c in ("classical", "learned") for s, e in enumerate(events)]
    r = paired_ratio(recs, "classical", "learned", n_boot=500)
    assert r.ratio == pytest.approx(1.0) and r.ratio_ci == pytest.approx((1.0, 1.0))


def test_episodes_of_one_seed_are_resampled_together_and_errors_left_out():
    recs = [
        record(c, s, 1 if c == "classical" else 0, scenario=sc)
        for c in ("classical", "learned")
        for sc in ("city", "city-dense")
        for s in range(5)
    ]
    recs.append(record("learned", 9, 3, error="boom"))
    r = paired_ratio(recs, "classical", "learned", n_boot=200)
    assert (r.episodes, r.seeds) == (10, 5) and r.ratio == 0.0 and r.ratio_ci == (0.0, 0.0)
    assert (r.events.gained, r.events.lost) == (0, 10)


def test_no_reference_event_is_no_ratio_not_a_number_invented():
    assert np.isinf(ratio_of_sums(np.array([0.0]), np.array([1.0]), np.array([1.0]), np.array([1.0])))
    assert np.isnan(ratio_of_sums(np.array([0.0]), np.array([1.0]), np.array([0.0]), np.array([1.0])))
    recs = [record(c, s) for c in ("classical", "learned") for s in range(4)]
    r = paired_ratio(recs, "classical", "learned", n_boot=50)
    assert r.ratio is None and r.undefined_resamples == 50
    with pytest.raises(ConfigError, match="share no episode"):
        paired_ratio([record("classical", 0), record("learned", 1)], "classical", "learned")
    with pytest.raises(ConfigError, match="no episodes of controller 'blend'"):
        paired_ratios(recs, "blend")


def test_one_event_is_no_certainty_the_exact_interval_stays_wide():
    # 0 events against the reference's 1 on 100 seeds: the resamples that hold the event give 0, the rest
    # none, so the percentile bootstrap says [0, 0]; the table says too few events, the exact interval
    # (Clopper-Pearson on the other's share of n = 1 event: [0, 0.975]) maps to R in [0, 39] at equal km
    recs = [record("classical", s, int(s == 7)) for s in range(100)] + [record("learned", s) for s in range(100)]
    r = paired_ratio(recs, "classical", "learned", n_boot=400)
    assert r.ratio == 0.0 and r.ratio_ci == (0.0, 0.0) and r.undefined_resamples > 0.3 * 400
    assert r.ratio_ci_exact == pytest.approx((0.0, 39.0))
    assert "0.00 (too few events: " in ratio_table([r]) and "| [0.00, 39.00] |" in ratio_table([r])
    lo, hi = exact_ratio_interval(1, 2.0, 1, 1.0)  # p in [0.0126, 0.9874] of n = 2, km ratio 2
    assert lo == pytest.approx(2 * 0.01258 / (1 - 0.01258), rel=1e-3) and hi == pytest.approx(
        2 * 0.98742 / 0.01258, rel=1e-3
    )
    assert exact_ratio_interval(0, 1.0, 0, 1.0) == (0.0, np.inf)
    rng = np.random.default_rng(1)
    for _ in range(50):  # the interval holds the point estimate
        er, eo, kr, ko = *rng.integers(1, 30, 2), *rng.uniform(0.5, 5.0, 2)
        lo, hi = exact_ratio_interval(int(er), kr, int(eo), ko)
        assert lo <= (eo / ko) / (er / kr) <= hi


def test_many_events_the_table_shows_the_bootstrap_interval():
    recs = [record("classical", s, 1) for s in range(40)] + [record("learned", s, s % 2) for s in range(40)]
    (r,) = paired_ratios(recs, "classical")
    table = ratio_table([r])
    assert "too few events" not in table and f"0.50 [{r.ratio_ci[0]:.2f}, {r.ratio_ci[1]:.2f}]" in table
    assert r.ratio_ci_exact[0] < r.ratio_ci[0] <= 0.5 <= r.ratio_ci[1] < r.ratio_ci_exact[1]  # unpaired: wider


def test_compare_prints_the_ratio_and_says_when_records_lack_distance(tmp_path, capsys):
    path = tmp_path / "e.jsonl"
    recs = [record("classical", s, 1) for s in range(6)] + [record("learned", s, s % 2) for s in range(6)]
    path.write_text("".join(json.dumps(r) + "\n" for r in recs))
    assert main(["compare", str(path)]) == 0
    assert "| learned | classical | 6 (6) | 3 vs 6 | 6.0 vs 6.0 | 0.50 [" in capsys.readouterr().out
    assert main(["compare", str(path), "--json"]) == 0
    (c,) = json.loads(capsys.readouterr().out)
    assert c["ratio"]["ratio"] == pytest.approx(0.5)
    for r in recs:
        del r["distance_m"]
    path.write_text("".join(json.dumps(r) + "\n" for r in recs))
    assert main(["compare", str(path)]) == 0
    assert "ratio: the records lack distance_m" in capsys.readouterr().out


def reference_rows(n=200, seed=0):
    rng = np.random.default_rng(seed)
    recs = [
        record("classical", s, int(rng.random() < 0.3) * int(rng.integers(1, 3)), km=rng.uniform(0.05, 0.3))
        for s in range(n)
    ]
    return event_rows(recs)


def test_paired_power_is_certain_at_the_extremes_and_falls_with_the_ratio():
    rows = reference_rows()
    conf = PowerConf(ratios=(0.0, 0.2, 0.5, 1.0), episodes=(200,), trials=20, n_boot=300)
    res = paired_pass_probability(rows, conf, churn=0.3)
    p = res["pass_probability"][200]
    assert p[0.0] == 1.0 and p[1.0] == 0.0
    assert p[0.0] >= p[0.2] >= p[0.5] >= p[1.0]
    assert res["upper_below_1_probability"][200][1.0] <= 0.1  # a candidate as bad as the stack: rarely
    assert episodes_needed(res, 0.0) == 200 and episodes_needed(res, 1.0) is None
    with pytest.raises(ConfigError, match="churn"):
        paired_pass_probability(rows, conf, churn=1.5)


def test_pairing_helps_a_candidate_that_avoids_the_stacks_own_events():
    rows = reference_rows(seed=1)
    conf = PowerConf(ratios=(0.4,), episodes=(100,), trials=40, n_boot=300)
    kind = paired_pass_probability(rows, conf, churn=0.0)["upper_below_1_probability"][100][0.4]
    unrelated = paired_pass_probability(rows, conf, churn=1.0)["upper_below_1_probability"][100][0.4]
    assert kind > unrelated


def test_power_command_runs_the_paired_test_by_default(tmp_path, capsys):
    path = tmp_path / "ep.jsonl"
    path.write_text("".join(json.dumps(record("classical", s, int(s % 5 == 0))) + "\n" for s in range(50)))
    assert main(["power", str(path), "--ratios", "0.5,0", "--episodes", "50", "--trials", "5"]) == 0
    out = capsys.readouterr().out
    assert "paired ratio per km" in out and "| 0 | 1.00 (1.00) |" in out and "episodes needed" in out
