"""The curbs benchmark: scoring against known answers, JSON shape, figures and determinism (small run)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from classic.perception.curbs import CurbDetector
from classic.perception.scanner import ScannerGeometry
from classic.types import LaserScan
from train.benchmarks.curbs import score_scan
from wheelenv.sensors.laser import LaserConf, beam_angles, expected_range_flat
from wheelnav.cli import main

GEOM = ScannerGeometry()


def run_cli(monkeypatch, argv):
    monkeypatch.setattr("sys.argv", ["wheelnav", *argv])  # bench.py registers options from sys.argv
    return main(argv)


def _flat_obs(drop_beams=()):
    r = GEOM.expected_range_flat(GEOM.angles_rad)
    r = np.where(r < GEOM.max_range_m, r, GEOM.max_range_m)
    for i in drop_beams:
        r[i] = float(GEOM.expected_range_flat(GEOM.angles_rad[i], 0.10))
    return CurbDetector(GEOM).detect(LaserScan(0.0, GEOM.angles_rad, r, GEOM.max_range_m))


def test_scoring_counts_hits_misses_and_false_alarms():
    observable = np.ones(181, dtype=bool)
    truth = np.zeros(181)
    truth[100:104] = -0.10  # a 10 cm hole the scan shows
    hit = score_scan(_flat_obs(range(100, 104)), truth, observable)
    assert [e[:2] for e in hit["events"]] == [(pytest.approx(0.10), True)] and hit["false_alarms"] == 0
    missed = score_scan(_flat_obs(), truth, observable)
    assert [e[:2] for e in missed["events"]] == [(pytest.approx(0.10), False)]
    false = score_scan(_flat_obs(range(60, 63)), np.zeros(181), observable)
    assert false["events"] == [] and false["false_alarms"] == 1 and false["fa_runs"] == [(60, 62)]
    shallow = np.zeros(181)
    shallow[100:104] = -0.04  # below the 5 cm drop-off size: not an event, not a false alarm either
    s = score_scan(_flat_obs(range(100, 104)), shallow, observable)
    assert s["events"] == [] and s["false_alarms"] == 0
    assert score_scan(_flat_obs(), truth, np.zeros(181, dtype=bool))["events"] == []  # unobservable


def test_geometry_of_the_simulated_laser():
    conf = LaserConf(tilt_rad=math.radians(12.0))
    geom = conf.scanner_geometry()
    ang = beam_angles(conf)
    np.testing.assert_allclose(geom.angles_rad, ang)
    np.testing.assert_allclose(
        np.minimum(geom.expected_range_flat(ang), conf.max_range_m), expected_range_flat(conf, ang)
    )


def test_bench_json_figures_and_determinism(capsys, monkeypatch):
    argv = ["bench", "curbs", "--json", "--scans", "50", "--seed", "3", "--scans-per-world", "25"]
    assert run_cli(monkeypatch, argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"scans", "detection_rate", "missed", "false_alarm_rate", "edge_error_m"} <= set(out)
    assert out["scans"] == 50 and out["worlds"] == 2 and out["dropoffs"] > 20
    assert out["detection_rate"] >= 0.95 and out["missed"] <= 1
    assert out["false_alarm_rate"] <= 0.05
    assert out["edge_error_m"]["p95"] <= 0.05 and out["edges_scored"] > 10
    assert run_cli(monkeypatch, argv) == 0
    again = json.loads(capsys.readouterr().out)
    for key in ("detection_rate", "missed", "false_alarm_rate", "edge_error_m", "dropoffs"):
        assert again[key] == out[key]


def test_bench_rejects_bad_arguments(capsys, monkeypatch):
    assert run_cli(monkeypatch, ["bench", "curbs", "--scans", "0"]) == 2
    assert "scans" in capsys.readouterr().err
