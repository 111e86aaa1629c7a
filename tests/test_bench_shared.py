"""wheelnav bench shared: the figures it reports, a stage breakdown that adds up to the tick, and the
product code left untouched (every wrapped function restored after the run)."""

from __future__ import annotations

import argparse
import json

import pytest

import classic.controller as controller
import policies.contract as contract
from classic.errors import ConfigError
from classic.perception.stage import Perception
from train.benchmarks import shared
from wheelnav.cli import main


def test_short_run_reports_every_stage_and_restores_the_wrapped_functions(capsys):
    before = (Perception.update, controller.arbitrate, contract.arbitrate)
    assert main(["bench", "shared", "--steps", "40", "--repeats", "1", "--scenario", "thesis-line", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert {"shared_steps_per_s", "sidewalk_steps_per_s", "stages_us", "rss_mb"} <= set(r)
    assert set(r["stages_us"]) == {*shared.STAGES, "other"}
    assert all(r["stages_us"][s] > 0.0 for s in ("physics", "laser", "curb_detection", "arbiter_guard"))
    # the stages do not nest (a nested timed call counts once): the rest of the tick is not negative
    assert r["stages_us"]["other"] > -1.0 and r["stages_cpu_us"]["other"] > -1.0
    assert r["stack_median_us"] > 0.0
    assert (Perception.update, controller.arbitrate, contract.arbitrate) == before


def test_bad_action_is_a_one_line_error():
    with pytest.raises(ConfigError, match="--action"):
        shared.measure(argparse.Namespace(scenario="city", steps=20, repeats=1, seed=0, action="2,0,0"))
