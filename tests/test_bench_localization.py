"""The localization benchmark: JSON shape and that the improved EKF beats raw GPS (2 seeds, short route)."""

from __future__ import annotations

import json
import math

import pytest

from classic.errors import ConfigError
from wheelnav.cli import main

KEYS = {"rms_m", "p95_m", "final_m", "max_m", "nees", "step_us", "filter_us"}
METHODS = {"improved_ekf", "thesis_ekf", "raw_gps", "bias_subtracted_gps", "odometry"}


@pytest.fixture(scope="module")
def short_route(tmp_path_factory):
    """A 20 m L-shaped route near the thesis' square."""
    from classic.navigation.route import Route

    route = Route.from_local([[0.0, 0.0], [12.0, 0.0], [12.0, 8.0]], 45.50231, -73.62751, "short")
    path = tmp_path_factory.mktemp("route") / "short.gpx"
    lines = [
        '<?xml version="1.0"?>',
        '<gpx version="1.1" creator="test" xmlns="http://www.topografix.com/GPX/1/1">',
        "<rte><name>short</name>",
    ]
    lines += [
        f'<rtept lat="{lat:.9f}" lon="{lon:.9f}"/>' for lat, lon in zip(route.lat_deg, route.lon_deg, strict=True)
    ]
    lines += ["</rte></gpx>"]
    path.write_text("\n".join(lines))
    return path


def run_cli(argv):
    return main(argv)  # the bench's options come from argv, whatever sys.argv holds


def test_bench_json_keys_and_improved_beats_raw_gps(short_route, capsys, tmp_path):
    rc = run_cli(
        [
            "bench",
            "localization",
            "--route",
            str(short_route),
            "--seeds",
            "2",
            "--park-s",
            "3",
            "--json",
            "--plots",
            str(tmp_path / "plots"),
        ]
    )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"route", "gps", "seeds", "methods"}
    assert out["seeds"] == 2 and out["gps"] == "gps18-waas"
    assert set(out["methods"]) == METHODS
    for name, m in out["methods"].items():
        assert set(m) == KEYS, name
        assert m["rms_m"] <= m["p95_m"] * 1.5 + 1e-9 and m["p95_m"] <= m["max_m"] + 1e-9
        assert all(math.isfinite(m[k]) for k in KEYS - {"nees"})
    assert out["methods"]["raw_gps"]["nees"] is None
    assert out["methods"]["improved_ekf"]["nees"] > 0
    imp, raw = out["methods"]["improved_ekf"], out["methods"]["raw_gps"]
    assert imp["rms_m"] < raw["rms_m"]
    pngs = sorted(p.name for p in (tmp_path / "plots").glob("*.png"))
    assert pngs == [
        "K_improved_ekf.png",
        "K_thesis_ekf.png",
        "P_improved_ekf.png",
        "P_thesis_ekf.png",
        "errors.png",
        "trajectories.png",
    ]


def test_bench_bad_input_is_a_config_error(capsys):
    assert run_cli(["bench", "localization", "--gps", "nosuch", "--seeds", "1"]) == 2
    assert "nosuch" in capsys.readouterr().err
    from train.benchmarks.localization import summarize

    with pytest.raises(ConfigError):
        import argparse

        from train.benchmarks.localization import measure

        measure(argparse.Namespace(route="thesis-line", gps="urban", seeds=0, speed=0.8, park_s=1.0, plots=None))
    assert callable(summarize)
