"""The slip benchmark: the pybullet chair's wheels track steady turns, jerky commands slip (small run)."""

from __future__ import annotations

import json

import pytest

from wheelnav.cli import main


def run_cli(monkeypatch, argv):
    monkeypatch.setattr("sys.argv", ["wheelnav", *argv])  # bench.py registers options from sys.argv
    return main(argv)


def test_steady_turns_do_not_slip_jerky_commands_do_and_the_run_is_deterministic(monkeypatch, capsys):
    assert run_cli(monkeypatch, ["bench", "slip", "--ticks", "60", "--json"]) == 0
    first = json.loads(capsys.readouterr().out)
    assert run_cli(monkeypatch, ["bench", "slip", "--ticks", "60", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == first
    assert first["turn in place 0.5 rad/s"]["true_turn_rad"] == pytest.approx(0.5 * 6.0, rel=0.1)
    for steady in ("turn in place 0.5 rad/s", "arc 0.6 m/s, 0.3 rad/s"):
        assert first[steady]["slip_pct"] < 1.0
    assert first["random every tick"]["slip_pct"] > 3.0 * first["arc 0.6 m/s, 0.3 rad/s"]["slip_pct"]
    assert run_cli(monkeypatch, ["bench", "slip", "--ticks", "20"]) == 0
    assert "| random every tick |" in capsys.readouterr().out
