"""The memory-frame benchmark: the classical stack with its drop memory's frame from the odometry (as it
ships), the true heading or the true pose (small runs; the figures come from the benchmark command)."""

from __future__ import annotations

import json
import math

import pytest

from classic.errors import ConfigError
from train.benchmarks import memory_frame
from wheelnav.cli import main


def run_cli(monkeypatch, argv):
    monkeypatch.setattr("sys.argv", ["wheelnav", *argv])  # bench.py registers options from sys.argv
    return main(argv)


def test_the_odometry_frame_is_the_stack_as_it_ships():
    """The benchmark's ``odometry`` episode is the classical stack's, tick for tick (here 60 ticks)."""
    from train.evaluate import _env, make_controller_policy

    env = _env("city", "heldout")
    policy = make_controller_policy("classical", env)
    env.reset(seed=3)
    policy.reset(env.route, env.start_pose, env.t_s)
    x, y, distance = env.start_pose.x_m, env.start_pose.y_m, 0.0
    for _ in range(60):
        *_, info = env.step_command(policy.step(env.frame))
        distance += math.hypot(info["x_m"] - x, info["y_m"] - y)
        x, y = info["x_m"], info["y_m"]
    mine = memory_frame.run_episode("odometry", 3, max_steps=60)
    assert mine["distance_m"] == distance and mine["time_s"] == info["t_s"] and distance > 0.5
    pose = memory_frame.run_episode("pose", 3, max_steps=60)
    assert pose == memory_frame.run_episode("pose", 3, max_steps=60)  # deterministic


def test_align_frame_moves_only_what_the_oracle_knows():
    from classic.controller import ClassicalController

    ctl = ClassicalController()
    ctl._odo = (1.0, 2.0, 0.3)
    memory_frame.align_frame(ctl, "odometry", (5.0, 6.0, -1.0))
    assert ctl._odo == (1.0, 2.0, 0.3)
    memory_frame.align_frame(ctl, "heading", (5.0, 6.0, -1.0))
    assert ctl._odo == (1.0, 2.0, -1.0)
    memory_frame.align_frame(ctl, "pose", (5.0, 6.0, -1.5))
    assert ctl._odo == (5.0, 6.0, -1.5)
    with pytest.raises(ConfigError, match="memory frame"):
        memory_frame.align_frame(ctl, "gyro", (0.0, 0.0, 0.0))


def test_summarise_counts_events_per_km_by_frame_and_kind():
    eps = [{"frame": "heading", "seed": s, "events": ev, "success": not ev,
            "fall": bool(ev) and ev[0][0] == "f", "collision": bool(ev) and ev[0][0] == "c", "time_s": 100.0,
            "distance_m": 500.0}
           for s, ev in enumerate([[], ["fall:hole:right_wheel"], ["collision:wall:seat"], []])]
    out = memory_frame.summarise(eps)["heading"]
    assert (out["episodes"], out["km"], out["events"]) == (4, 2.0, 2)
    assert out["events_per_km"] == 1.0 and out["success"] == 0.5
    assert out["by_kind"] == {"collision:wall": 1, "fall:hole": 1} and out["seeds_with_event"] == [1, 2]
    lo, hi = out["events_per_km_ci"]
    assert 0.0 <= lo <= 1.0 <= hi <= 2.0 and math.isfinite(hi)
    assert "| heading | 4 | 2.00 | 2 | collision:wall 1, fall:hole 1 | 1.00 [" in memory_frame.format_table(
        memory_frame.summarise(eps))


def test_the_command_runs_and_refuses_an_unknown_frame(monkeypatch, capsys, tmp_path):
    out = tmp_path / "eps.jsonl"
    argv = ["bench", "memory-frame", "--frames", "pose", "--episodes", "1", "--max-steps", "20",
            "--workers", "1", "--json", "--episodes-out", str(out)]
    assert run_cli(monkeypatch, argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert list(result) == ["pose"] and result["pose"]["episodes"] == 1
    assert [json.loads(line)["frame"] for line in out.read_text().splitlines()] == ["pose"]
    assert run_cli(monkeypatch, ["bench", "memory-frame", "--frames", "gyro", "--episodes", "1"]) == 2
    assert "--frames: unknown ['gyro']" in capsys.readouterr().err
