"""The chair's last line of defence in the simulated loop (wheelenv.last_line): deploy's own limiter and
supervisor between the controller and the simulated motors, on by default, off only on request."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from classic.errors import ConfigError
from classic.types import Command
from deploy.limiter import CommandLimiter, LimiterConf
from train.evaluation.paired import NO_LAST_LINE, load_episodes
from wheelenv.env import EnvConf, SidewalkEnv
from wheelenv.last_line import LastLineConf

DT = 0.1


def _bang_bang(n: int, seed: int = 3) -> list[Command]:
    """Full ahead / full reverse / hard turns switching every few ticks: what no chair may execute."""
    rng = np.random.default_rng(seed)
    out, v, w = [], 0.0, 0.0
    for k in range(n):
        if k % 5 == 0:
            v, w = float(rng.choice([1.0, -0.3, 0.0, 1.0])), float(rng.choice([-1.0, 0.0, 1.0]))
        out.append(Command(v, w, "test"))
    return out


@pytest.fixture(scope="module")
def square():
    env = SidewalkEnv("thesis-square", "cooperative")
    yield env
    env.close()


def _drive(env, commands):
    sent, decisions, infos = [], [], []
    for cmd in commands:
        decisions.append(env.last_line.decision)
        _obs, _r, term, trunc, info = env.step_command(cmd)
        sent.append(env.last_line.sent)
        infos.append(info)
        if term or trunc:
            break
    return sent, decisions, infos


def test_on_by_default_and_the_stream_equals_deploys_limiter_under_the_same_decisions(square):
    assert EnvConf().last_line.enabled
    square.reset(seed=1)
    commands = _bang_bang(120)
    sent, decisions, infos = _drive(square, commands)
    assert all(i["last_line"] for i in infos)
    assert {d.state for d in decisions} == {"run"}
    deploy = CommandLimiter(LimiterConf())
    for cmd, s in zip(commands, sent, strict=False):
        expected = deploy.step(cmd)
        assert (s.v_m_s, s.omega_rad_s) == (expected.v_m_s, expected.omega_rad_s)
    assert any(s.v_m_s != c.v_m_s for s, c in zip(sent, commands, strict=False))


def test_jerk_of_the_sent_commands_and_of_the_true_speed_stays_within_the_limit(square):
    lim = LimiterConf()
    square.reset(seed=2)
    sent, _d, infos = _drive(square, _bang_bang(150))
    v = np.array([s.v_m_s for s in sent])
    jerk = np.diff(v, 2) / DT**2
    assert np.max(np.abs(jerk)) <= lim.jerk_max_m_s3 + 1e-9
    true_v = np.array([i["v_m_s"] for i in infos])
    true_jerk = np.diff(true_v, 2) / DT**2
    rms_on = float(np.sqrt(np.mean(true_jerk**2)))
    assert rms_on <= lim.jerk_max_m_s3
    # and without the last line the same stream is far rougher (the test can fail)
    off = SidewalkEnv("thesis-square", "cooperative", conf=EnvConf(last_line=LastLineConf(enabled=False)))
    try:
        off.reset(seed=2)
        infos_off = []
        for cmd in _bang_bang(150):
            infos_off.append(off.step_command(cmd)[-1])
        assert not infos_off[-1]["last_line"] and "safety_state" not in infos_off[-1]
        tv = np.array([i["v_m_s"] for i in infos_off])
        rms_off = float(np.sqrt(np.mean((np.diff(tv, 2) / DT**2) ** 2)))
    finally:
        off.close()
    assert rms_off > 2.0 * rms_on


def _freeze_laser_after(env, t_freeze_s: float) -> None:
    """From ``t_freeze_s`` on, the laser keeps returning its last scan with its old time stamp."""
    real = env.laser.scan
    held = {}

    def scan(t_s, *args, **kwargs):
        if t_s < t_freeze_s or "scan" not in held:
            held["scan"] = real(t_s, *args, **kwargs)
        return held["scan"]

    env.laser.scan = scan


def test_a_stale_laser_in_simulation_meets_the_supervisors_emergency_stop(square):
    square.reset(seed=0)
    _freeze_laser_after(square, 6.0)
    infos = []
    for _ in range(100):  # full ahead for 10 s; the laser goes stale at 6 s
        infos.append(square.step_command(Command(1.0, 0.0, "test"))[-1])
    before = [i for i in infos if i["t_s"] < 6.0]
    assert before[-1]["safety_state"] in ("run", "degraded") and before[-1]["command_v_m_s"] > 0.3
    stopped = [i for i in infos if i["safety_state"] == "stop"]
    assert stopped, "the stale laser was not noticed"
    first = stopped[0]
    assert first["t_s"] <= 6.0 + 0.2 + 2 * DT + 1e-9  # stale past laser_max_age_s, next tick
    assert any("laser stale" in r for r in first["safety_reasons"])
    # the limiter brakes at the emergency deceleration (1.5 m/s²), never reversing; the simulated
    # motor controller follows at its own ramp (ChairConf.max_accel_m_s2); then held at rest
    for key, decel in (
        ("sent_v_m_s", LimiterConf().emergency_decel_m_s2),
        ("command_v_m_s", square.conf.chair.max_accel_m_s2),
    ):
        v0 = before[-1][key]
        at_rest = [i for i in stopped if i[key] == 0.0]
        assert at_rest and at_rest[0]["t_s"] - first["t_s"] <= v0 / decel + DT + 1e-9, key
        assert all(i[key] >= 0.0 for i in stopped)
    assert infos[-1]["command_v_m_s"] == 0.0 and infos[-1]["safety_state"] == "stop"


def test_a_down_device_stops_and_the_chair_stays_held_until_the_stick_is_neutral(square):
    square.reset(seed=0)
    for _ in range(40):
        square.step_command(Command(0.8, 0.0, "test"))
    square.last_line.health_ok = {"gps": True, "laser": True, "drive": False}
    info = square.step_command(Command(0.8, 0.0, "test"))[-1]
    info = square.step_command(Command(0.8, 0.0, "test"))[-1]
    assert info["safety_state"] == "stop" and "motor controller" in info["safety_reasons"][0]
    square.last_line.health_ok = {"gps": True, "laser": True, "drive": True}
    for _ in range(20):
        info = square.step_command(Command(0.8, 0.0, "test"))[-1]
    # the simulated user holds the stick: the fault has cleared but motion does not resume
    assert info["safety_state"] == "hold" and info["command_v_m_s"] == 0.0


def test_off_only_on_request_and_the_records_say_so(tmp_path):
    with pytest.raises(ConfigError, match="dt_s"):
        EnvConf(last_line=LastLineConf(limiter=dataclasses.replace(LimiterConf(), dt_s=0.05)))
    rec = {"controller": "classical", "scenario": "city", "user": "u", "seed": 0, "falls": 0}
    rec |= {"collisions": 0, "success": True}
    path = tmp_path / "e.jsonl"
    path.write_text(json.dumps({**rec, "last_line": True}) + "\n" + json.dumps({**rec, "last_line": False}) + "\n")
    names = sorted(r["controller"] for r in load_episodes([path]))
    assert names == ["classical", f"classical{NO_LAST_LINE}"]
