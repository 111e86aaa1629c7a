"""wheelnav evaluate --episodes-out FILE --resume: an evaluation stopped after k episodes and resumed writes
the same file and report as an uninterrupted run, and runs only the episodes the checkpoint lacks."""

from __future__ import annotations

import pytest

import train.evaluation.evaluate as ev
from classic.errors import ConfigError
from train.evaluation.checkpoint import checkpoint_path
from train.evaluation.evaluate import EvalSpec, evaluate
from train.evaluation.records import write_episodes

SPEC = EvalSpec(
    controllers=("manual", "classical"),
    scenarios=("thesis-corridor",),
    users=("tremor",),
    episodes=2,
    seed=3,
    workers=1,
)


class SimulatedInterruptError(Exception):
    pass


def test_stopped_after_two_episodes_and_resumed_gives_the_uninterrupted_file(tmp_path, monkeypatch):
    whole = tmp_path / "whole.jsonl"
    report, _ = evaluate(SPEC, progress=False, checkpoint=whole)
    write_episodes(_, whole)

    part = tmp_path / "part.jsonl"
    real = ev.run_episode
    ran: list[tuple[str, int]] = []

    def stops_after_two(job, metric=None):
        if len(ran) == 2:
            raise SimulatedInterruptError  # as a Ctrl-C in the third episode
        ran.append((job.controller, job.seed))
        return real(job, metric)

    monkeypatch.setattr(ev, "run_episode", stops_after_two)
    with pytest.raises(SimulatedInterruptError):
        evaluate(SPEC, progress=False, checkpoint=part)
    assert len(checkpoint_path(part).read_text().splitlines()) == 2
    with checkpoint_path(part).open("a") as fh:
        fh.write('{"job": ["manual", "thesis-corr')  # a line cut short by the interruption

    ran.clear()
    monkeypatch.setattr(
        ev, "run_episode", lambda job, metric=None: (ran.append((job.controller, job.seed)), real(job, metric))[1]
    )
    resumed, results = evaluate(SPEC, progress=False, checkpoint=part, resume=True)
    write_episodes(results, part)
    assert ran == [("classical", 3), ("classical", 4)]  # only the two the checkpoint lacked
    assert part.read_text() == whole.read_text()
    assert resumed == report

    ran.clear()  # everything done: a second resume runs nothing and reports the same
    again, _ = evaluate(SPEC, progress=False, checkpoint=part, resume=True)
    assert ran == [] and again == report


def test_resume_needs_an_episodes_file():
    with pytest.raises(ConfigError, match="--episodes-out"):
        evaluate(SPEC, progress=False, resume=True)


def test_ray_address_without_the_ray_backend_is_a_one_line_error(capsys):
    from wheelnav.cli import main

    assert main(["evaluate", "--ray-address", "auto", "--episodes", "1"]) != 0
    assert "--ray-address needs --backend ray" in capsys.readouterr().err


def test_checkpoint_keeps_non_finite_values(tmp_path):
    import math

    from train.evaluation.checkpoint import CheckpointWriter, load_done
    from train.evaluation.evaluate import make_jobs

    jobs = make_jobs(SPEC)
    writer = CheckpointWriter(tmp_path / "e.jsonl", resume=False)
    writer.write(jobs[1], {"index": 1, "jerk_rms_m_s3": math.nan, "min_gap": math.inf, "start_xy_m": (1.0, 2.0)})
    writer.close()
    done = load_done(tmp_path / "e.jsonl", jobs)
    assert list(done) == [1] and math.isnan(done[1]["jerk_rms_m_s3"]) and done[1]["min_gap"] == math.inf
