"""``wheelnav route``: table and JSON output against the library, user mistakes -> one line + exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from classic.navigation.gpx import load_gpx
from wheelnav.cli import main

DATA = Path(__file__).resolve().parents[1] / "wheelnav" / "data"
SQUARE = DATA / "thesis_square.gpx"
LINE = DATA / "thesis_line.gpx"


def _json(capsys, *argv) -> dict:
    assert main(["route", *map(str, argv), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_json_closed_square_exact_keys_and_values(capsys):
    out = _json(capsys, SQUARE)
    assert set(out) == {"total_length_m", "points", "segments"}
    assert out["total_length_m"] == pytest.approx(122.3, abs=0.05)
    assert all(set(p) == {"lat", "lon", "x_m", "y_m"} for p in out["points"])
    assert all(set(s) == {"length_m", "bearing_deg", "turn_deg"} for s in out["segments"])
    r = load_gpx(SQUARE)
    np.testing.assert_array_equal([p["lat"] for p in out["points"]], r.lat_deg)
    np.testing.assert_allclose([[p["x_m"], p["y_m"]] for p in out["points"]], r.xy_m)
    assert [s["length_m"] for s in out["segments"]] == pytest.approx([30.575] * 4, abs=0.01)
    # closed: the first segment's turn is the turn at the start (from the last side), all right turns
    assert [s["turn_deg"] for s in out["segments"]] == pytest.approx([90.0] * 4, abs=0.01)


def test_json_open_line_first_turn_null_and_uturn(capsys):
    out = _json(capsys, LINE)
    turns = [s["turn_deg"] for s in out["segments"]]
    assert turns[0] is None and abs(turns[1]) == pytest.approx(180.0)  # ±180 up to round-off
    assert out["total_length_m"] == pytest.approx(90.28, abs=0.05)


def test_json_offset_and_spacing(capsys):
    out = _json(capsys, SQUARE, "--side", "left", "--offset", "2")
    assert [s["length_m"] for s in out["segments"]] == pytest.approx([30.575 + 4.0] * 4, abs=1e-5)
    out = _json(capsys, SQUARE, "--offset", "2")  # default side: right = inside of this square
    assert out["total_length_m"] == pytest.approx(122.3 - 16.0, abs=0.05)
    out = _json(capsys, LINE, "--spacing", "10")
    steps = [s["length_m"] for s in out["segments"]]
    assert len(steps) == 10 and max(steps) <= 10.0 and sum(steps) == pytest.approx(90.28, abs=0.05)


def test_table_output(capsys):
    assert main(["route", str(SQUARE)]) == 0
    text = capsys.readouterr().out
    assert "5 points, closed" in text and "total length 122.30 m" in text
    assert text.count("+90.0") == 4


def test_table_says_duplicates_dropped(capsys, tmp_path):
    gpx = (
        '<gpx version="1.1"><rte><rtept lat="45.5" lon="-73.6"/><rtept lat="45.5" lon="-73.6"/>'
        '<rtept lat="45.501" lon="-73.6"/></rte></gpx>'
    )
    (tmp_path / "d.gpx").write_text(gpx)
    assert main(["route", str(tmp_path / "d.gpx"), "--kind", "route"]) == 0
    assert "dropped 1 consecutive duplicate point" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("content", "extra", "message"),
    [
        (None, [], "no such file"),
        ("<kml/>", [], "not a GPX file"),
        (
            '<?xml version="1.0"?><!DOCTYPE gpx [<!ENTITY a "aaaa"><!ENTITY b "&a;&a;&a;&a;">]><gpx>&b;</gpx>',
            [],
            "unsafe XML",
        ),
        (
            '<gpx version="1.1"><rte><rtept lat="45" lon="-73"/><rtept lat="45.1" lon="-73"/></rte></gpx>',
            ["--side", "left"],
            "--side needs --offset",
        ),
        (
            '<gpx version="1.1"><rte><rtept lat="45" lon="-73"/><rtept lat="45.1" lon="-73"/></rte></gpx>',
            ["--spacing", "-1"],
            "spacing must be",
        ),
    ],
)
def test_user_mistakes_one_line_exit_2(capsys, tmp_path, content, extra, message):
    path = tmp_path / "x.gpx"
    if content is not None:
        path.write_text(content)
    assert main(["route", str(path), *extra]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wheelnav route: error:") and message in lines[0]
