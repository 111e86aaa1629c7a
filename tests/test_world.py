"""The sidewalk world: layout geometry vs formulas, pybullet bodies by ray tests, collisions, falls."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
from shapely.geometry import Point

from classic.errors import ConfigError
from classic.navigation.gpx import load_gpx
from wheelenv.chair import Chair
from wheelenv.world.builder import World
from wheelenv.world.conf import (
    CrossingConf,
    HoleConf,
    ObstacleConf,
    SidewalkConf,
    WorldConf,
    den_sidewalk,
)
from wheelenv.world.events import FallDetector, detect_collisions, detect_fall
from wheelenv.world.layout import Layout, WorldError
from wheelenv.world.physics import PhysicsConf, new_client, step_control

SQUARE = Path(__file__).resolve().parents[1] / "wheelnav" / "data" / "thesis_square.gpx"
PC = PhysicsConf()


@pytest.fixture
def client():
    cid = new_client(PC)
    yield cid
    p.disconnect(cid)


def _inward_normal_rays(layout: Layout, s: float):
    x, y, heading = layout.point_at(s)
    return np.array([x, y]), np.array([-math.sin(heading), math.cos(heading)])


def test_square_world_has_the_sidewalk_width_by_ray_down(client):
    route = load_gpx(SQUARE)
    width = 1.8
    layout = Layout(route.xy_m, WorldConf(sidewalk=SidewalkConf(width_m=width, curb_drop_m=0.12)))
    assert layout.closed and layout.length_m == pytest.approx(122.3, abs=0.05)
    world = World(client, layout, visuals=False)
    for s in (10.0, 40.0, 70.0, 100.0):  # middle of each side
        c, n = _inward_normal_rays(layout, s)
        for side in (+1, -1):
            inside = c + side * n * (0.5 * width - 0.01)
            outside = c + side * n * (0.5 * width + 0.01)
            assert world.ground_height(*inside) == pytest.approx(0.12, abs=1e-6)
            assert world.ground_height(*outside) == pytest.approx(0.0, abs=1e-6)
    assert layout.sidewalk.area == pytest.approx(width * layout.length_m, rel=1e-9)  # mitred ring


def test_lateral_position_and_margins_on_a_straight_sidewalk():
    layout = Layout(np.array([[0.0, 0.0], [0.0, 20.0]]), WorldConf(sidewalk=SidewalkConf(width_m=2.0)))
    xs = np.array([-0.3, 0.0, 0.6, 1.4])  # heading north: + left is -x
    lat = layout.lateral_position(xs, np.full(4, 5.0))
    assert lat == pytest.approx(-xs)
    right, left = layout.edge_margins(xs, np.full(4, 5.0))
    assert right == pytest.approx(1.0 - xs)
    assert left == pytest.approx(1.0 + xs)
    assert right[-1] < 0.0
    assert layout.lateral_position(-0.3, 5.0) == pytest.approx(0.3)


def test_lateral_position_signs_at_a_corner_of_the_square():
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]], float)  # CCW: left is inside
    layout = Layout(square)
    s, lat = layout.station(np.array([9.5, 10.5, 11.0]), np.array([0.5, -0.5, 0.5]))
    assert lat == pytest.approx([0.5, -0.5 * math.sqrt(2), -1.0])  # inside: 0.5 from both sides
    assert s == pytest.approx([9.5, 10.0, 10.5])


def test_den_scenarios_give_the_four_edge_combinations(client):
    expected = {1: ("drop", "drop"), 2: ("drop", "flush"), 3: ("flush", "drop"), 4: ("flush", "flush")}
    path = np.array([[0.0, 0.0], [20.0, 0.0]])  # heading east: left is +y
    for n, (right, left) in expected.items():
        sw = den_sidewalk(n)
        assert (sw.right_edge, sw.left_edge) == (right, left)
    with pytest.raises(ConfigError):
        den_sidewalk(5)
    layout = Layout(path, WorldConf(sidewalk=den_sidewalk(2)))
    world = World(client, layout, visuals=False)
    assert world.ground_height(10.0, -0.8) == pytest.approx(0.0, abs=1e-6)  # right: curb drop
    assert world.ground_height(10.0, 0.8) == pytest.approx(0.10, abs=1e-6)  # left: flush verge
    assert world.ground_height(10.0, 0.75 + 3.0 + 0.05) == pytest.approx(0.0, abs=1e-6)


def test_wall_edge_builds_a_wall_and_shadows_gps(client):
    sw = SidewalkConf(left_edge="wall", wall_height_m=5.0, wall_gap_m=0.2)
    layout = Layout(np.array([[0.0, 0.0], [20.0, 0.0]]), WorldConf(sidewalk=sw))
    world = World(client, layout, visuals=False)
    assert world.ground_height(10.0, 0.75 + 0.1) == pytest.approx(0.10, abs=1e-6)  # the gap
    assert world.ground_height(10.0, 0.75 + 0.2 + 0.15) == pytest.approx(5.10, abs=1e-6)  # wall top
    c = layout.conf.shadow
    for y in (-0.5, 0.0, 0.5):
        d = 0.95 - y
        assert layout.shadow_at(10.0, y) == pytest.approx(c.wall_strength * math.exp(-d / c.wall_decay_m))
    assert layout.shadow_at(10.0, -200.0) == pytest.approx(0.0, abs=1e-12)


def test_tree_shadow_is_the_canopy_cone():
    tree = ObstacleConf("tree", 10.0, 0.5)
    layout = Layout(np.array([[0.0, 0.0], [20.0, 0.0]]), WorldConf(obstacles=(tree,)))
    c = layout.conf.shadow
    for d in (0.0, 1.0, 3.0, 5.0):
        want = c.tree_strength * max(0.0, 1.0 - d / c.tree_canopy_radius_m)
        assert layout.shadow_at(10.0 + d, 0.5) == pytest.approx(want)


def test_end_apron_continues_level_ground_past_both_ends_of_an_open_path(client):
    """thesis-line (§3.8.4) was driven on a parking lot: no curb drop where the route starts and ends."""
    xy = np.array([[0.0, 0.0], [10.0, 0.0]])
    sw = dict(width_m=2.0, curb_drop_m=0.10, left_edge="flush", right_edge="drop", verge_width_m=1.0)
    plain = World(client, Layout(xy, WorldConf(sidewalk=SidewalkConf(**sw))), visuals=False)
    assert plain.ground_height(-0.5, 0.0) == pytest.approx(0.0, abs=1e-6)  # the street past the start
    layout = Layout(xy, WorldConf(sidewalk=SidewalkConf(**sw, end_apron_m=3.0)))
    world = World(client, layout, visuals=False)
    for x in (-2.9, -0.5, 10.5, 12.9):  # past the start and the end, on the path's line
        assert world.ground_height(x, 0.0) == pytest.approx(0.10, abs=1e-6)
    assert world.ground_height(-0.5, 1.9) == pytest.approx(0.10, abs=1e-6)  # beside: the flush verge's width
    assert world.ground_height(12.0, -1.1) == pytest.approx(0.0, abs=1e-6)  # the right side has a drop
    assert world.ground_height(-3.1, 0.0) == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ConfigError):
        SidewalkConf(end_apron_m=-1.0)


def test_hole_is_a_negative_obstacle_of_its_depth(client):
    hole = HoleConf(s_m=8.0, lateral_m=0.2, length_m=0.6, width_m=0.4, depth_m=0.06)
    layout = Layout(np.array([[0.0, 0.0], [20.0, 0.0]]), WorldConf(holes=(hole,)))
    world = World(client, layout, visuals=False)
    assert world.ground_height(8.0, 0.2) == pytest.approx(0.04, abs=1e-6)
    assert world.ground_height(8.35, 0.2) == pytest.approx(0.10, abs=1e-6)
    assert bool(layout.in_hole(8.0, 0.2)) and not bool(layout.on_sidewalk(8.0, 0.2))
    with pytest.raises(WorldError):
        Layout(np.array([[0.0, 0.0], [20.0, 0.0]]), WorldConf(holes=(HoleConf(8.0, 0.7),)))


def test_curb_cut_ramp_slopes_down_to_the_crossing(client):
    crossing = CrossingConf(s_m=20.0, street_width_m=6.0, ramp_length_m=1.2)
    layout = Layout(np.array([[0.0, 0.0], [40.0, 0.0]]), WorldConf(crossings=(crossing,)))
    world = World(client, layout, visuals=False)
    for x, want in ((15.0, 0.10), (16.4, 0.05), (17.0, 0.0), (20.0, 0.0), (23.3, 0.025), (24.5, 0.10)):
        assert world.ground_height(x, 0.3) == pytest.approx(want, abs=1e-6)
        assert layout.surface_z(x, 0.3) == pytest.approx(want, abs=1e-9)
    with pytest.raises(WorldError):
        Layout(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]), WorldConf(crossings=(CrossingConf(9.0),)))


def test_chair_drives_down_a_curb_cut_without_a_fall(client):
    crossing = CrossingConf(s_m=20.0, street_width_m=6.0, ramp_length_m=1.2)
    layout = Layout(np.array([[0.0, 0.0], [40.0, 0.0]]), WorldConf(crossings=(crossing,)))
    World(client, layout, visuals=False)
    chair = Chair(client)
    chair.reset(12.0, 0.0, 0.0, layout.curb_top_z_m)
    z = []
    for _ in range(130):
        chair.command(0.8, 0.0)
        step_control(client, PC)
        assert detect_fall(chair, layout) == []
        z.append(chair.pose3d()[0][2] - chair.wheel_radius_m)
    assert chair.pose().x_m > 21.0  # crossed the street
    assert min(z) == pytest.approx(0.0, abs=5e-3)


def _crossing_world(client):
    crossing = CrossingConf(s_m=20.0, street_width_m=6.0, ramp_length_m=1.2)  # street x 17..23, ramps 1.2 m
    layout = Layout(np.array([[0.0, 0.0], [40.0, 0.0]]), WorldConf(crossings=(crossing,)))
    World(client, layout, visuals=False)
    return layout, Chair(client)


def test_ground_z_is_the_extruded_surface(client):
    layout, _ = _crossing_world(client)
    world = World(client, layout, visuals=False)
    for x, y in ((10.0, 0.3), (16.4, 0.3), (20.0, 0.3), (20.0, 6.0), (16.4, 2.0), (30.0, 2.0), (23.6, -0.5)):
        assert layout.ground_z(x, y) == pytest.approx(world.ground_height(x, y), abs=1e-6)
    assert layout.near_curb_cut(20.0, 6.0) and not layout.near_curb_cut(8.0, 0.0)


def test_rolling_out_of_a_crossing_on_the_street_plane_is_not_a_fall(client):
    """In the crossing street, drive 3 m across the sidewalk's line: out of the crossing's rectangle onto
    the same street plane. No wheel drops; the memory-less check calls it a curb fall (the old bug)."""
    layout, chair = _crossing_world(client)
    detector = FallDetector(layout)
    chair.reset(20.0, 3.5, math.pi / 2, 0.0)  # in the street, heading north (out of the crossing)
    stateless = []
    for _ in range(50):
        chair.command(0.8, 0.0)
        step_control(client, PC)
        assert detector(chair) == []
        stateless += detect_fall(chair, layout)
    assert chair.pose().y_m > 5.05 + 0.85  # the whole chair beyond the crossing street's rectangle
    assert {e.kind for e in stateless} == {"curb"}


def test_driving_off_a_ramps_side_is_a_fall(client):
    """Halfway up a curb cut (5 cm under the axle), drive sideways off the ramp onto the street plane:
    a curb fall, measured from the ramp's height there."""
    layout, chair = _crossing_world(client)
    detector = FallDetector(layout)
    chair.reset(23.6, 0.0, math.pi / 2, float(layout.ground_z(23.6, 0.0)))
    events = []
    for _ in range(40):
        chair.command(0.6, 0.0)
        step_control(client, PC)
        events = detector(chair)
        if events:
            break
    assert events and {e.kind for e in events} == {"curb"}
    assert all(0.04 < e.depth_m < 0.10 for e in events)  # from the ramp's height there, not the curb top
    assert chair.pose().y_m < 0.75 + 0.3  # the castors went first, the axle is still above the ramp


def test_the_memory_detector_finds_the_curb_and_hole_falls_the_surface_check_finds(client):
    """Off the sidewalk's edge and into a hole: the same falls, at the same step, as detect_fall."""
    for conf, start, kind in (
        (WorldConf(), (10.0, 0.0, math.pi / 2), "curb"),
        (
            WorldConf(holes=(HoleConf(s_m=12.0, lateral_m=0.0, length_m=0.8, width_m=0.8, depth_m=0.09),)),
            (10.0, 0.0, 0.0),
            "hole",
        ),
    ):
        layout = Layout(np.array([[0.0, 0.0], [40.0, 0.0]]), conf)
        cid = new_client(PC)
        try:
            World(cid, layout, visuals=False)
            chair = Chair(cid)
            chair.reset(*start, layout.curb_top_z_m)
            detector = FallDetector(layout)
            for _ in range(60):
                chair.command(0.8, 0.0)
                step_control(cid, PC)
                mine, theirs = detector(chair), detect_fall(chair, layout)
                assert [(e.kind, e.link) for e in mine] == [(e.kind, e.link) for e in theirs]
                if mine:
                    break
            assert mine and {e.kind for e in mine} == {kind}
        finally:
            p.disconnect(cid)


def test_collision_with_a_pole_is_detected(client):
    layout = Layout(
        np.array([[0.0, 0.0], [20.0, 0.0]]),
        WorldConf(obstacles=(ObstacleConf("bench", 4.0, -0.0), ObstacleConf("pole", 10.0, 0.0))),
    )
    world = World(client, layout, visuals=False)
    assert world.ground_height(10.0, 0.0) == pytest.approx(0.10 + 3.0, abs=1e-6)
    chair = Chair(client)
    chair.reset(6.0, 0.0, 0.0, layout.curb_top_z_m)
    hit = []
    for _ in range(60):
        chair.command(1.0, 0.0)
        step_control(client, PC)
        hit = detect_collisions(chair, world)
        if hit:
            break
    assert hit and {e.kind for e in hit} == {"pole"} and {e.obstacle_index for e in hit} == {1}
    front = chair.pose().x_m + 0.85  # the chassis' front face
    assert front == pytest.approx(10.0 - 0.08, abs=0.05)
    assert all(e.x_m == pytest.approx(10.0 - 0.08, abs=0.02) for e in hit)
    assert detect_fall(chair, layout) == []


def test_bad_world_input_is_a_typed_error():
    with pytest.raises(WorldError):
        Layout(np.array([[0.0, 0.0]]))
    with pytest.raises(WorldError):
        Layout(np.array([[0.0, 0.0], [10.0, 0.0]]), WorldConf(obstacles=(ObstacleConf("pole", 11.0),)))
    with pytest.raises(ConfigError):
        SidewalkConf(width_m=0.8)
    with pytest.raises(ConfigError):
        SidewalkConf(curb_drop_m=0.3)
    with pytest.raises(ConfigError):
        ObstacleConf("car", 1.0)


def _shadow_oracle(layout: Layout, x: float, y: float) -> float:
    """One tree at a time (layout order), then the walls: the shadow model written out per point."""
    c = layout.conf.shadow
    clear = 1.0
    for tx, ty in layout.trees_xy.tolist():
        d = float(np.hypot(x - tx, y - ty))
        clear *= 1.0 - c.tree_strength * min(max(1.0 - d / c.tree_canopy_radius_m, 0.0), 1.0)
    if layout.walls:
        d = min(wall.distance(Point(x, y)) for wall in layout.walls)
        clear *= 1.0 - c.wall_strength * math.exp(-d / c.wall_decay_m)
    return 1.0 - clear


def test_shadow_at_scalar_and_arrays_equal_the_per_tree_model_on_random_points():
    rng = np.random.default_rng(4)
    trees = tuple(
        ObstacleConf("tree", float(s), float(lat))
        for s, lat in zip(rng.uniform(1.0, 39.0, 7), rng.uniform(-0.6, 0.6, 7), strict=True)
    )
    path = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0]])
    for sw in (SidewalkConf(), SidewalkConf(left_edge="wall", right_edge="wall")):
        layout = Layout(path, WorldConf(sidewalk=sw, obstacles=trees))
        xs, ys = rng.uniform(-3.0, 23.0, 60), rng.uniform(-3.0, 23.0, 60)
        want = [_shadow_oracle(layout, x, y) for x, y in zip(xs.tolist(), ys.tolist(), strict=True)]
        assert [layout.shadow_at(x, y) for x, y in zip(xs.tolist(), ys.tolist(), strict=True)] == pytest.approx(
            want, abs=1e-12
        )
        assert layout.shadow_at(xs.reshape(6, 10), ys.reshape(6, 10)) == pytest.approx(
            np.reshape(want, (6, 10)), abs=1e-12
        )
        assert max(want) > 0.3  # some points are under a canopy
