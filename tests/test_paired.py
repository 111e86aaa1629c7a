"""train.evaluation.paired / wheelnav compare: episodes paired by (scenario, user, seed), the exact sign test against
binomial tails computed by hand and scipy, bad files refused with their line."""

from __future__ import annotations

import json

import pytest
from scipy.stats import binomtest

from classic.errors import ConfigError
from train.evaluation.paired import compare, compare_all, load_episodes, sign_test_p, summarise_records
from wheelnav.cli import main


def record(controller, seed, falls=0, collisions=0, success=True, scenario="city", user="tremor", **extra):
    return {
        "controller": controller,
        "scenario": scenario,
        "user": user,
        "seed": seed,
        "falls": falls,
        "collisions": collisions,
        "success": success,
        "error": None,
        **extra,
    }


def write(path, records):
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


def test_sign_test_matches_the_binomial_tails():
    assert sign_test_p(0, 0) == 1.0
    assert sign_test_p(3, 3) == 1.0
    assert sign_test_p(5, 0) == pytest.approx(2 / 32)  # 2 * (1/2)^5
    assert sign_test_p(0, 5) == sign_test_p(5, 0)
    for gained, lost in ((37, 6), (14, 5), (8, 7), (10, 18), (16, 3), (1, 0)):
        expected = binomtest(min(gained, lost), gained + lost, 0.5).pvalue
        assert sign_test_p(gained, lost) == pytest.approx(expected, rel=1e-12), (gained, lost)


def test_episodes_pair_by_scenario_user_and_seed_across_files(tmp_path):
    # reference: events on seeds 0 and 1; other: events on seeds 1, 2 and 3 -> gained 2 (2, 3), lost 1 (0)
    ref = [record("classical", s, falls=int(s in (0, 1)), success=s != 1) for s in range(6)]
    oth = [record("learned", s, collisions=int(s in (1, 2, 3)), success=s not in (1, 4)) for s in range(6)]
    oth.append(record("learned", 99))  # no partner: left out
    oth.append(record("learned", 0, scenario="thesis-square", falls=3))  # another episode, no partner
    a, b = write(tmp_path / "a.jsonl", ref), write(tmp_path / "b.jsonl", oth)
    records = load_episodes([a, b])
    c = compare(records, "classical", "learned")
    assert c.episodes == 6
    assert (c.events.gained, c.events.lost) == (2, 1)
    assert c.events.p == pytest.approx(binomtest(1, 3, 0.5).pvalue)
    assert (c.event_rate_reference, c.event_rate_other) == (2 / 6, 3 / 6)
    assert (c.success.gained, c.success.lost) == (0, 1)  # seed 4 lost its success
    assert [x.other for x in compare_all(records, "classical")] == ["learned"]


def test_errored_episodes_are_left_out_of_the_pairing():
    records = [
        record("classical", 0),
        record("learned", 0, falls=1, error="pybullet died"),
        record("classical", 1),
        record("learned", 1, falls=1),
    ]
    c = compare(records, "classical", "learned")
    assert c.episodes == 1 and c.events.gained == 1


def test_bad_files_and_names_are_clear_errors(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_episodes([tmp_path / "missing.jsonl"])
    bad = tmp_path / "bad.jsonl"
    bad.write_text(json.dumps(record("classical", 0)) + "\n{not json\n")
    with pytest.raises(ConfigError, match=r"bad.jsonl:2: not JSON"):
        load_episodes([bad])
    bad.write_text(json.dumps({"controller": "classical", "seed": 0}) + "\n")
    with pytest.raises(ConfigError, match=r"bad.jsonl:1: an episode record needs"):
        load_episodes([bad])
    twice = write(tmp_path / "twice.jsonl", [record("classical", 0)])
    with pytest.raises(ConfigError, match="already read"):
        load_episodes([twice, twice])
    records = [record("classical", 0), record("learned", 1)]
    with pytest.raises(ConfigError, match="share no episode"):
        compare(records, "classical", "learned")
    with pytest.raises(ConfigError, match="no episodes of controller 'blend'"):
        compare_all(records, "blend")


def test_compare_command_prints_a_table_and_json(tmp_path, capsys):
    path = write(
        tmp_path / "e.jsonl",
        [record("classical", s) for s in range(5)] + [record("blend", s, falls=1) for s in range(5)],
    )
    assert main(["compare", str(path)]) == 0
    out = capsys.readouterr().out
    assert "| blend | classical | 5 |" in out and "+5 / -0" in out
    assert main(["compare", str(path), "--reference", "blend", "--json"]) == 0
    (c,) = json.loads(capsys.readouterr().out)
    assert (c["other"], c["events"]["lost"], c["events"]["p"]) == ("classical", 5, pytest.approx(1 / 16))
    assert main(["compare", str(path), "--reference", "learned"]) == 2  # a clear one-line error


def test_spells_are_paired_by_episode_and_absent_counts_are_not_invented():
    # learned takes over in more spells on seeds 0-6, as many on 7, fewer on 8
    spells = {"classical": [2] * 9, "learned": [3, 4, 3, 5, 3, 3, 9, 2, 1]}
    recs = [record(c, s, intervention_spells=spells[c][s]) for c in spells for s in range(9)]
    (c,) = compare_all(recs, "classical")
    assert (c.spells.gained, c.spells.lost) == (7, 1)
    assert c.spells.p == pytest.approx(sign_test_p(7, 1)) and c.spells.p < 0.08
    old = [record(c, s) for c in ("classical", "learned") for s in range(3)]  # records before spells
    assert compare_all(old, "classical")[0].spells is None


def test_summary_merges_runs_split_by_seed(tmp_path):
    # one controller evaluated as two runs (seeds 0-3 and 4-7): 2 falls + 1 collision over 8 x 500 m
    def rec(seed, **kw):
        return record(
            "blend",
            seed,
            distance_m=500.0,
            agreement=0.5,
            overridden=0.25,
            interventions=2,
            intervention_spells=1,
            time_s=60.0,
            min_clearance_m=0.2,
            final_error_m=0.3,
            **kw,
        )

    first = write(tmp_path / "0-3.jsonl", [rec(0, falls=1), rec(1), rec(2, success=False), rec(3)])
    second = write(tmp_path / "4-7.jsonl", [rec(4, collisions=1), rec(5, falls=1), rec(6), rec(7)])
    (m,) = summarise_records(load_episodes([first, second])).values()
    assert (m["episodes"], m["falls"], m["collisions"]) == (8, 2, 1)
    assert m["distance_km"] == pytest.approx(4.0)
    assert m["falls_collisions_per_km"] == pytest.approx(3 / 4.0)
    assert m["fall_or_collision_rate"] == pytest.approx(3 / 8) and m["success"] == pytest.approx(7 / 8)
    assert m["intervention_spells_per_km"] == pytest.approx(2.0)
    lo, hi = m["falls_collisions_per_km_ci"]
    assert lo <= 0.75 <= hi
    errored = write(tmp_path / "err.jsonl", [rec(8, falls=1, error="pybullet died")])
    (again,) = summarise_records(load_episodes([first, second, errored])).values()
    assert again["episodes"] == 8 and again["falls"] == 2  # an errored episode is left out, as in pairing


def test_summary_row_does_not_depend_on_the_other_records_read(tmp_path):
    # the same blend records read alone, after another controller's, or in another order: the same row
    def rec(name, seed):
        return record(
            name,
            seed,
            falls=int(seed % 3 == 0),
            distance_m=100.0 + seed,
            agreement=0.5,
            overridden=0.2,
            interventions=1,
            time_s=30.0,
            min_clearance_m=0.3,
            final_error_m=0.2,
        )

    blend = write(tmp_path / "blend.jsonl", [rec("blend", s) for s in range(12)])
    other = write(tmp_path / "other.jsonl", [rec("classical", s) for s in range(12)])
    alone = summarise_records(load_episodes([blend]))["blend"]
    after = summarise_records(load_episodes([other, blend]))["blend"]
    before = summarise_records(load_episodes([blend, other]))["blend"]
    assert alone == after == before


def test_compare_summary_prints_each_controllers_row(tmp_path, capsys):
    recs = [
        record(
            c,
            s,
            falls=int(c == "blend"),
            distance_m=1000.0,
            agreement=1.0,
            overridden=0.0,
            interventions=0,
            time_s=10.0,
            min_clearance_m=0.5,
            final_error_m=0.1,
        )
        for c in ("classical", "blend")
        for s in range(4)
    ]
    path = write(tmp_path / "e.jsonl", recs)
    assert main(["compare", str(path), "--summary"]) == 0
    out = capsys.readouterr().out
    assert "| blend | 4 | 4.00 | 4 | 0 | 1.00 [1.00, 1.00] |" in out and "| blend | classical | 4 |" in out
    assert main(["compare", str(path), "--summary", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["summary"]["classical"]["falls"] == 0 and data["comparisons"][0]["events"]["gained"] == 4
