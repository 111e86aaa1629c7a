"""Scenarios: the thesis tests as configs (lengths, edges), the seeded city generator, GPX files, errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from classic.errors import ConfigError
from classic.navigation.gpx import load_gpx
from wheelenv.scenarios import CityConf, list_scenarios, load_scenario, scenario_conf

DATA = Path(__file__).resolve().parents[1] / "wheelnav" / "data"


def _length(xy) -> float:
    return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))


def test_bundled_scenarios_are_listed_and_load():
    assert set(list_scenarios()) >= {"thesis-square", "thesis-line", "thesis-corridor", "thesis-wall", "city"}
    for name in list_scenarios():
        conf = scenario_conf(name)
        assert conf.name == name and conf.thesis  # every scenario says where in the thesis it comes from


def test_thesis_square_is_the_closed_122_3_m_square_with_the_lawn_inside():
    s = load_scenario("thesis-square")
    assert s.layout.closed
    assert s.layout.length_m == pytest.approx(122.3, abs=0.05)
    assert _length(s.path_xy) == pytest.approx(load_gpx(DATA / "thesis_square.gpx").total_length_m, abs=1e-3)
    x, y = s.path_xy[:, 0], s.path_xy[:, 1]
    assert 0.5 * np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]) < 0  # clockwise: the right side is inside
    assert (s.layout.right_edge_type, s.layout.left_edge_type) == ("flush", "drop")
    # the user drives from start_s_m to end_margin_m before the end, never across the start
    assert _length(s.user_path_xy) == pytest.approx(122.3 - 1.0 - 1.2, abs=0.05)
    assert s.layout.shadow_at(*s.layout.point_at(12.0)[:2]) > 0.0  # under a tree's canopy


def test_thesis_line_goes_out_45_14_m_and_back():
    s = load_scenario("thesis-line")
    assert _length(s.path_xy) == pytest.approx(45.14, abs=0.01)  # the world: the outbound leg only
    assert _length(s.user_path_xy) == pytest.approx(45.14 - 2.2, abs=0.01)
    assert np.allclose(s.return_path_xy, s.user_path_xy[::-1])
    assert s.length_m == pytest.approx(2 * (45.14 - 2.2), abs=0.02)
    assert (s.layout.right_edge_type, s.layout.left_edge_type) == ("flush", "flush")


def test_corridor_has_drops_both_sides_and_obstacles_and_wall_scenario_a_wall():
    c = load_scenario("thesis-corridor").layout
    assert (c.right_edge_type, c.left_edge_type) == ("drop", "drop")
    assert len(c.obstacles) >= 2 and len(c.holes) >= 1
    w = load_scenario("thesis-wall").layout
    assert w.left_edge_type == "wall" and w.right_edge_type == "drop" and w.walls


def test_city_same_seed_same_world_other_seed_other_world():
    a = load_scenario("city", np.random.default_rng(7))
    b = load_scenario("city", np.random.default_rng(7))
    c = load_scenario("city", np.random.default_rng(8))
    assert np.array_equal(a.path_xy, b.path_xy) and a.conf.world == b.conf.world
    assert a.conf.world != c.conf.world or not np.array_equal(a.path_xy, c.path_xy)
    assert a.layout.sidewalk.symmetric_difference(c.layout.sidewalk).area > 1.0


def test_city_generator_respects_its_ranges_over_many_seeds():
    cc = CityConf()
    dens, loops, crossings = set(), 0, 0
    for seed in range(40):
        s = load_scenario("city", np.random.default_rng(seed))
        lay, sw = s.layout, s.conf.world.sidewalk
        assert cc.width_m[0] <= sw.width_m <= cc.width_m[1]
        assert cc.curb_drop_m[0] <= sw.curb_drop_m <= cc.curb_drop_m[1]
        dens.add((sw.right_edge == "drop", sw.left_edge == "drop"))
        loops += lay.closed
        crossings += len(s.conf.world.crossings)
        assert len(lay.ramps) == 2 * len(s.conf.world.crossings)  # a curb cut each side of every street
        half = 0.5 * sw.width_m
        for o in lay.obstacles:  # each obstacle leaves the clear passage free on the sidewalk
            xy = np.asarray(o.footprint.exterior.coords)
            _s, lat = lay.station(xy[:, 0], xy[:, 1])
            free = max(half - lat.max(), lat.min() + half)
            assert free >= cc.clear_passage_m - 1e-6
        for h in lay.holes:
            assert lay.sidewalk_full.contains(h.polygon) and h.depth_m <= sw.curb_drop_m + 1e-12
        assert shapely.contains_xy(lay.sidewalk_full, *s.user_path_xy[0])
    assert dens == {(True, True), (True, False), (False, True), (False, False)}  # the four §C.4.6 cases
    assert 0 < loops < 40 and crossings > 0


def test_any_gpx_file_is_a_scenario(tmp_path):
    gpx = tmp_path / "walk.gpx"
    gpx.write_text(
        '<?xml version="1.0"?><gpx version="1.1" creator="t" xmlns="http://www.topografix.com/GPX/1/1">'
        '<rte><rtept lat="45.5000" lon="-73.6000"/><rtept lat="45.5003" lon="-73.6000"/>'
        '<rtept lat="45.5003" lon="-73.5996"/></rte></gpx>',
        encoding="utf-8",
    )
    s = load_scenario(gpx)
    route = load_gpx(gpx)
    assert s.name == "walk" and _length(s.path_xy) == pytest.approx(route.total_length_m, abs=1e-3)
    assert s.layout.length_m == pytest.approx(route.total_length_m, abs=1e-3)
    assert math.isclose(s.time_limit_s, 30.0 + 2.5 * s.length_m / 0.9)


def test_out_and_back_gpx_file_is_detected():
    s = load_scenario(DATA / "thesis_line.gpx")
    assert s.return_path_xy is not None
    assert _length(s.path_xy) == pytest.approx(45.14, abs=0.01)


def test_bad_scenarios_are_typed_errors(tmp_path):
    with pytest.raises(ConfigError, match="unknown scenario"):
        scenario_conf("thesis-moon")
    with pytest.raises(ConfigError, match="rng"):
        load_scenario("city")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nroute: {source: straight, length_m: 10}\nwidth: 2\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="width"):
        scenario_conf(bad)
    bad.write_text("name: x\nroute: {source: straight, length_m: 2.5}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="too short"):
        load_scenario(bad)
    with pytest.raises(ConfigError):
        CityConf(width_m=(3.0, 1.2))


def test_scenario_controller_settings_per_thesis_test_and_validated():
    """§3.8.4: R = 1.5 m on the line, 1 m on the square; §C.4.7: wall following on the wall; the rest of
    the stack's conf as given; a misspelt key or a bad value is a clear error."""
    from classic.controller_conf import ControllerConf

    base = ControllerConf()
    line = scenario_conf("thesis-line").controller_settings(base)
    assert line.nav.point_radius_m == 1.5 and line.nav.cruise_m_s == base.nav.cruise_m_s
    assert scenario_conf("thesis-square").controller_settings(base).nav.point_radius_m == 1.0
    wall = scenario_conf("thesis-wall").controller_settings(base)
    assert wall.wall_follow and not scenario_conf("thesis-corridor").controller_settings(base).wall_follow
    from classic.config import from_mapping
    from wheelenv.scenarios import ScenarioConf

    for bad, words in (
        ({"nav": {"point_radius": 1.5}}, "unknown key"),
        ({"nav": {"point_radius_m": "big"}}, "expected a number"),
        ({"mode": "manual"}, "mode"),
        ({"wall_follow": "yes"}, "true or false"),
    ):
        with pytest.raises(ConfigError, match=words):
            from_mapping(ScenarioConf, {"name": "x", "controller": bad})
