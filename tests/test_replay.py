"""Replay: a scripted session of the runtime on the emulated chair (tests/test_runtime.py's fakes) is
logged to MCAP; ``deploy.runtime.replay`` / ``wheelnav replay`` re-run the classical controller on it and
reproduce every logged command bit for bit; a different controller is detected as different."""

from __future__ import annotations

import dataclasses
import json

import pytest
from test_runtime import config, make_chair

from classic.controller import ClassicalController
from deploy import runtime as rt_mod
from deploy.log import LogWriter, read_log
from deploy.runtime import SimClock, make_controller, replay
from wheelnav.cli import main


def scripted_session(path, mode="semi_autonomous"):
    conf = config(mode)
    conf = dataclasses.replace(conf, log=dataclasses.replace(conf.log, fsync=False))
    clock = SimClock(50.0)
    rt, world, clock = make_chair(
        conf, controller=make_controller(conf.controller), log_writer=LogWriter(path, conf.log), clock=clock
    )
    rt.run(3.0)  # start-up, navigator drives
    world.stick = (0.7, 0.3)  # the user takes over
    rt.run(2.0)
    world.stick = (0.0, 0.0)  # release: the navigator rejoins
    rt.run(2.0)
    world.cut["gps"] = True  # GPS lost: degraded speed
    rt.run(2.0)
    world.cut["gps"] = False
    world.cut["laser_data"] = True  # laser lost: emergency braking
    rt.run(1.0)
    world.cut["laser_data"] = False
    rt.run(1.0)
    rt.devices.estop.down = True  # e-stop
    rt.run(0.5)
    rt.devices.estop.down = False
    rt.run(1.5)
    rt.shutdown()
    return rt


@pytest.fixture(scope="module")
def session_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "session.mcap"
    rt = scripted_session(path)
    return path, rt


def test_classical_replay_reproduces_every_command_bit_for_bit(session_log):
    path, rt = session_log
    contents = read_log(path)
    states = {m.data["decision"]["state"] for m in contents.topic("/tick")}
    assert {"startup", "run", "degraded", "stop", "estop"} <= states  # the script exercised them
    moving = [m for m in contents.topic("/tick") if m.data["sent"]["v_m_s"] > 0.1]
    assert len(moving) > 30
    result = replay(contents)
    assert result.ticks == rt.ticks == len(contents.topic("/frame"))
    assert result.raw_mismatches == 0 and result.sent_mismatches == 0
    assert result.max_abs_dv_m_s == 0.0 and result.max_abs_domega_rad_s == 0.0


def test_a_different_controller_is_detected(session_log, monkeypatch):
    path, _ = session_log

    def slower(choice):
        arb = dataclasses.replace(choice.classical.arbiter, v_full_m_s=0.9)  # the stick means 10 % less
        return ClassicalController(dataclasses.replace(choice.classical, arbiter=arb))

    monkeypatch.setattr(rt_mod, "slower", slower, raising=False)
    monkeypatch.setitem(rt_mod.CONTROLLERS, "slower", "deploy.runtime:slower")
    result = replay(read_log(path), controller="slower")
    assert result.raw_mismatches > 0 and result.first_mismatch is not None


def test_cli_replay_json_and_strict(session_log, capsys):
    path, rt = session_log
    assert main(["replay", str(path), "--json", "--strict"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ticks"] == rt.ticks and out["raw_mismatches"] == 0 and out["controller"] == "classical"
    assert main(["replay", str(path)]) == 0
    assert "bit for bit" in capsys.readouterr().out
    assert main(["replay", str(path.parent / "missing.mcap")]) == 2


def test_truncated_log_replays_up_to_the_cut(session_log, tmp_path):
    path, _ = session_log
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    contents = read_log(cut)
    result = replay(contents)
    assert result.truncated and 0 < result.ticks < len(read_log(path).topic("/tick"))
    assert result.raw_mismatches == 0 and result.sent_mismatches == 0
