"""Simulated users who see the sidewalk: perception, the local driver, users from files, drivable worlds."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from classic.errors import ConfigError
from classic.types import Pose2D
from wheelenv.users import (
    Goal,
    InattentionConf,
    LowVisionConf,
    MisjudgeConf,
    PerceptionConf,
    SimulatedUser,
    UserConf,
    users_from_file,
)
from wheelenv.users.driver import (
    DriverConf,
)
from wheelenv.users.perception import FLUSH, UPRIGHT, Edges, Perception, SeenWorld
from wheelenv.world.conf import HoleConf, ObstacleConf, SidewalkConf, WorldConf
from wheelenv.world.layout import Layout

DT = 0.1
PATH = np.array([[0.0, 0.0], [40.0, 0.0]])


def square(cx: float, cy: float, half: float = 0.2) -> np.ndarray:
    return np.array([[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half], [cx - half, cy + half]])


def world(*centres, kinds=None, half_width=1.0) -> SeenWorld:
    kinds = kinds or [UPRIGHT] * len(centres)
    return SeenWorld([square(x, y) for x, y in centres], kinds, PATH, Edges(-half_width, half_width))


def notice_times(perception: Perception, poses, attentive=None) -> np.ndarray:
    """The first time each hazard is noticed along ``poses`` (x, y, heading) at 10 Hz (inf: never)."""
    first = np.full(len(perception.world), math.inf)
    for k, (x, y, th) in enumerate(poses):
        noticed = perception.update(k * DT, x, y, th, True if attentive is None else attentive[k])
        first[noticed & ~np.isfinite(first)] = k * DT
    return first


# -- perception ------------------------------------------------------------------------------------
def test_field_of_view_range_and_reaction_time():
    # ahead at 8 m, behind at 3 m, 60 deg left at 5 m, ahead at 14 m (beyond 10 m), a hole ahead at 6 m
    w = world((8.0, 0.0), (-3.0, 0.0), (2.5, 4.33), (14.0, 0.0), (6.0, 0.5), kinds=[0, 0, 0, 0, FLUSH])
    p = Perception(
        PerceptionConf(fov_deg=100.0, upright_range_m=10.0, flush_range_m=4.0, reaction_s=0.7), np.random.default_rng(0)
    )
    p.reset(w)
    first = notice_times(p, [(0.0, 0.0, 0.0)] * 30)
    assert first[0] == pytest.approx(0.7)  # seen at once, noticed after the reaction time
    assert first[2] == pytest.approx(0.7)  # 60 deg off the heading: within ±100 deg
    assert not np.isfinite(first[1])  # behind: out of view
    assert not np.isfinite(first[3])  # 14 m: out of range
    assert not np.isfinite(first[4])  # a flush hole 6 m away: beyond its 4 m range
    # driving toward them at 1 m/s: seen when the footprint's bounding circle (r = 0.28 m) comes in range
    p.reset(w)
    first = notice_times(p, [(k * 0.1, 0.0, 0.0) for k in range(100)])
    r = 0.2 * math.sqrt(2.0)
    assert first[3] == pytest.approx(math.ceil((14.0 - r - 10.0) * 10) / 10 + 0.7)
    assert first[4] == pytest.approx(math.ceil((6.0 - math.sqrt((4.0 + r) ** 2 - 0.25)) * 10) / 10 + 0.7)


def test_low_vision_shortens_range_delays_and_misses_holes():
    centres = [(6.0 + 0.5 * i, 0.0) for i in range(200)]
    w = world(*centres, kinds=[FLUSH] * 200)
    lv = LowVisionConf(range_factor=0.5, extra_reaction_s=0.8, miss_flush_prob=0.3, miss_edge_prob=0.0)
    p = Perception(PerceptionConf(), np.random.default_rng(3), lv)
    p.reset(w)
    assert p.reaction_s == pytest.approx(1.5)
    assert p.missed.mean() == pytest.approx(0.3, abs=0.1)
    first = notice_times(p, [(0.0, 0.0, 0.0)] * 20)
    assert not np.isfinite(first).any()  # 2 m range: the nearest hole (5.8 m) is not seen
    p2 = Perception(PerceptionConf(), np.random.default_rng(3), lv)
    p2.reset(w)
    assert np.array_equal(p.missed, p2.missed)  # same seed, same misses


def test_inattention_spell_notices_nothing_new():
    w = world((5.0, 0.0))
    p = Perception(PerceptionConf(reaction_s=0.5), np.random.default_rng(0))
    p.reset(w)
    attentive = [False] * 20 + [True] * 20
    first = notice_times(p, [(0.0, 0.0, 0.0)] * 40, attentive)
    assert first[0] == pytest.approx(2.0 + 0.5)  # seen only once the spell ends
    # the user's inattention impairment feeds it: nothing is first seen on a tick after a spell's tick
    conf = UserConf("i", inattention=InattentionConf(mean_attentive_s=2.0, mean_spell_s=2.0))
    user = SimulatedUser(conf, np.random.default_rng(4))
    long = np.array([[0.0, 0.0], [200.0, 0.0]])
    hazards = SeenWorld([square(12.0 + 0.25 * i, 3.0) for i in range(400)], [0] * 400, long, Edges(-5.0, 5.0))
    user.reset(long, Goal((200.0, 0.0)), 0.0, hazards)
    in_spell = []
    for k in range(900):
        in_spell.append(user._inattention.active)  # the state perception reads at tick k
        user.act(k * DT, Pose2D(0.1 * k, 0.0, 0.0), 1.0)
    seen_ticks = np.round(user.perception.seen_at[np.isfinite(user.perception.seen_at)] / DT).astype(int)
    assert 0.3 < np.mean(in_spell) < 0.7 and len(seen_ticks) > 100
    assert not np.any(np.array(in_spell)[seen_ticks])


# -- the driver, on a kinematic unicycle -------------------------------------------------------------
def drive(conf: UserConf, layout: Layout, goal_x: float, steps=900, seed=0):
    """Drive a unicycle under the user's stick (v = forward m/s, ω = turn rad/s); the trajectory, the user."""
    user = SimulatedUser(conf, np.random.default_rng(seed))
    path = layout.path_xy
    user.reset(path, Goal((goal_x, 0.0)), 0.0, layout)
    x, y, th, v = float(path[0, 0]), 0.0, 0.0, 0.0
    xs = []
    for k in range(steps):
        js = user.act(k * DT, Pose2D(x, y, th), v)
        v, w = js.forward, js.turn
        x += v * DT * math.cos(th + 0.5 * w * DT)
        y += v * DT * math.sin(th + 0.5 * w * DT)
        th += w * DT
        xs.append((x, y, th, v))
        if user.arrived or user.blocked:
            break
    return np.array(xs), user


def layout_with(obstacles=(), holes=(), width=2.4, length=30.0) -> Layout:
    sw = SidewalkConf(width_m=width, curb_drop_m=0.12, right_edge="drop", left_edge="drop")
    return Layout(np.array([[0.0, 0.0], [length, 0.0]]), WorldConf(sidewalk=sw, obstacles=obstacles, holes=holes))


def clearance_to(traj: np.ndarray, cx: float, cy: float, r: float, half_width: float = 0.36) -> float:
    """Least gap (m) between a disc (centre, radius) and the chair's side (a segment across the axle)."""
    gaps = []
    for x, y, th, _ in traj:
        rel = np.array([cx - x, cy - y])
        along = rel @ [math.cos(th), math.sin(th)]
        if -0.3 <= along <= 0.8:  # beside the chair's body
            gaps.append(abs(rel @ [-math.sin(th), math.cos(th)]) - half_width - r)
    return min(gaps) if gaps else math.inf


def test_steers_round_a_bin_with_its_clearance():
    bin_ = ObstacleConf("bin", s_m=10.0, lateral_m=0.5)  # radius 0.3 m, left of the middle of 2.4 m
    lay = layout_with(obstacles=(bin_,))
    traj, user = drive(UserConf("c"), lay, 25.0)
    assert user.arrived
    gap = clearance_to(traj, 10.0, 0.5, 0.3)
    assert 0.2 <= gap <= 0.45  # the 0.3 m kept clearance (a pursued path, not a rail)
    assert np.all(np.abs(traj[:, 1]) < 1.2 - 0.36)  # stayed on the sidewalk
    near = traj[(traj[:, 0] > 9.2) & (traj[:, 0] < 10.6), 3]
    assert near.max() < 0.9 * 0.9  # slower beside it than the 0.9 m/s cruise
    # a misjudging user keeps less
    traj_m, _ = drive(UserConf("m", misjudge=MisjudgeConf(-0.2)), lay, 25.0)
    assert clearance_to(traj_m, 10.0, 0.5, 0.3) < gap - 0.1


def test_without_seeing_it_the_user_drives_into_it():
    bin_ = ObstacleConf("bin", s_m=10.0, lateral_m=0.0)
    lay = layout_with(obstacles=(bin_,))
    blind = UserConf("blind", perception=PerceptionConf(upright_range_m=0.01, flush_range_m=0.01))
    traj, _ = drive(blind, lay, 25.0, steps=200)
    assert clearance_to(traj, 10.0, 0.0, 0.3) < 0.0  # through the bin: nothing noticed, nothing avoided


def test_stops_before_a_hole_across_the_sidewalk_backs_off_and_gives_up():
    hole = HoleConf(s_m=10.0, lateral_m=0.0, length_m=0.6, width_m=1.1, depth_m=0.1)
    lay = layout_with(holes=(hole,), width=1.2)
    traj, user = drive(UserConf("c"), lay, 25.0, steps=1200)
    assert user.blocked and not user.arrived
    assert traj[:, 0].max() < 10.0 - 0.3 - 0.8  # the axle stopped ~1.2 m before the hole's edge
    assert np.any(traj[:, 3] < -0.1)  # backed off
    assert user.driver.attempt == user.driver.conf.attempts + 1  # tried again, then gave up
    js = user.act(len(traj) * DT, Pose2D(*traj[-1, :3]), 0.0)
    assert (js.forward, js.turn) == (0.0, 0.0)  # given up: the stick released


def test_backs_off_and_tries_the_other_side_when_stuck():
    lay = layout_with(obstacles=(ObstacleConf("bin", s_m=10.0, lateral_m=0.3),))
    user = SimulatedUser(UserConf("c"), np.random.default_rng(0))
    user.reset(lay.path_xy, Goal((25.0, 0.0)), 0.0, lay)
    sticks = []
    for k in range(200):  # the chair is held where it stands (wedged): no headway however they push
        js = user.act(k * DT, Pose2D(7.0, -0.2, 0.0), 0.0)
        sticks.append(js.forward)
    assert min(sticks) < 0.0  # after stuck_s it waited, then backed off
    assert user.driver.side == 1.0  # the next try from the other (left) side
    assert not user.blocked  # a held chair is not a closed way


def test_backing_off_stops_short_of_a_noticed_bench_behind():
    lay = layout_with(obstacles=(ObstacleConf("bin", s_m=10.0, lateral_m=0.3), ObstacleConf("bench", s_m=4.6)))
    user = SimulatedUser(UserConf("c"), np.random.default_rng(0))
    user.reset(lay.path_xy, Goal((25.0, 0.0)), 0.0, lay)
    user.perception.noticed_at[:] = 0.0  # both seen on the way here
    x, sticks = 7.0, []
    for k in range(300):  # wedged until it backs off; then it moves back under its stick
        js = user.act(k * DT, Pose2D(x, 0.0, 0.0), 0.0)
        sticks.append(js.forward)
        x += min(js.forward, 0.0) * DT
    bench_end = max(lay.obstacles[1].footprint.exterior.xy[0])
    assert min(sticks) < 0.0  # it did back off
    assert x - DriverConf().rear_m >= bench_end  # and stopped before the bench, not into it


def test_backing_off_stops_short_of_the_curb_behind():
    # the chair stands turned across the sidewalk, its back to the left curb (cooperative city seed 4222:
    # it backed off the far curb after a stop at a corner)
    lay = layout_with(obstacles=(ObstacleConf("bin", s_m=10.0, lateral_m=0.0),), width=2.4)
    user = SimulatedUser(UserConf("c"), np.random.default_rng(0))
    user.reset(lay.path_xy, Goal((25.0, 0.0)), 0.0, lay)
    user.act(0.0, Pose2D(9.0, 0.0, -math.pi / 2), 0.0)
    drv = user.driver
    drv.state, drv._since, drv._back_from = "back", 0.0, 9.0  # it has waited and starts to back off
    y, sticks = 0.0, []
    for k in range(1, 100):
        js = user.act(k * DT, Pose2D(9.0, y, -math.pi / 2), 0.0)  # facing the right curb
        sticks.append(js.forward)
        y -= min(js.forward, 0.0) * DT  # backing moves it left (+y)
    assert min(sticks) < 0.0  # it did back off
    assert y + DriverConf().rear_m <= 1.2 + 1e-9  # its back not past the left edge at +1.2 m


def body_gap(traj: np.ndarray, footprint) -> float:
    """Least gap (m) between the chair's body (0.9 m ahead of the axle, 0.6 m behind, 0.72 m wide) and a
    footprint along ``traj``."""
    from shapely import affinity
    from shapely.geometry import Polygon

    chair = Polygon([(-0.6, -0.36), (0.9, -0.36), (0.9, 0.36), (-0.6, 0.36)])
    return min(
        affinity.translate(affinity.rotate(chair, th, origin=(0, 0), use_radians=True), x, y).distance(footprint)
        for x, y, th, _ in traj
    )


def test_a_chicane_is_swerved_through_before_the_front_reaches_the_second_obstacle():
    # cooperative city seed 4248: a tree on the left, then 3.1 m on a bench on the right (two groups);
    # the chair passed the tree on the right and clipped the bench shifting back at the cruise lookahead
    tree = ObstacleConf("tree", s_m=10.0, lateral_m=0.57)
    bench = ObstacleConf("bench", s_m=10.2 + 3.1 + 0.9, lateral_m=-0.38)
    lay = layout_with(obstacles=(tree, bench), width=2.4)
    traj, user = drive(UserConf("c"), lay, 25.0)
    assert user.arrived
    assert body_gap(traj, lay.obstacles[0].footprint) >= 0.2
    assert body_gap(traj, lay.obstacles[1].footprint) >= 0.2  # 0.07 m at the cruise lookahead


def test_a_turn_on_the_spot_goes_the_way_clear_of_a_bin():
    # cooperative city seed 4255: past its stop goal beside a bin, the user turned back the short way
    # and swung the chair's front into the bin
    lay = layout_with(obstacles=(ObstacleConf("bin", s_m=11.0, lateral_m=-0.5),))
    user = SimulatedUser(UserConf("c"), np.random.default_rng(0))
    user.reset(lay.path_xy, Goal((9.6, -0.3), kind="stop"), 0.0, lay)
    pose = Pose2D(10.3, 0.3, 0.0)
    noticed = user.perception.update(0.0, pose.x_m, pose.y_m, pose.theta_rad)  # seen now, noticed 0.7 s on
    assert user.driver.turn_on_spot(1.0, pose, 0.0, -0.8, noticed) == -0.8  # not yet noticed: the short way
    noticed = user.perception.update(1.0, pose.x_m, pose.y_m, pose.theta_rad)
    assert user.driver.turn_on_spot(1.0, pose, 0.0, -0.8, noticed) == 0.8  # right swings the front into it
    assert user.driver.turn_on_spot(1.0, pose, 0.0, 0.8, noticed) == 0.8
    assert user.driver.turn_on_spot(1.0, pose, 0.5, -0.8, noticed) == -0.8  # driving on: not a turn on the spot
    x, y, th, v, traj = 10.3, 0.3, 0.0, 0.0, []
    for k in range(10, 300):
        js = user.act(k * DT, Pose2D(x, y, th), v)
        v, w = js.forward, js.turn
        x, y, th = x + v * DT * math.cos(th), y + v * DT * math.sin(th), th + w * DT
        traj.append((x, y, th, v))
        if user.arrived:
            break
    assert user.arrived
    assert body_gap(np.array(traj), lay.obstacles[0].footprint) > 0.0


def test_a_held_turn_on_the_spot_is_tried_the_other_way_round():
    # cooperative city seed 4323: turning round on a 3 m sidewalk, the stack held the turn (its scan line
    # met the curb ahead) and the user pushed the same way for 250 s
    lay = layout_with()
    user = SimulatedUser(UserConf("c"), np.random.default_rng(0))
    user.reset(lay.path_xy, Goal((2.0, 0.0), kind="stop"), 0.0, lay)  # behind the chair: it turns round
    pose, turns = Pose2D(8.0, 0.0, 0.0), []
    for k in range(200):  # held where it stands: the heading never changes
        js = user.act(k * DT, pose, 0.0)
        turns.append(js.turn)
    first = math.copysign(1.0, turns[0])
    stuck_ticks = round(DriverConf().stuck_s / DT)
    assert all(math.copysign(1.0, t) == first for t in turns[:stuck_ticks])
    assert math.copysign(1.0, turns[stuck_ticks + 1]) == -first  # then the other way round
    assert math.copysign(1.0, turns[2 * stuck_ticks + 2]) == first  # and back, still held


def test_same_seed_same_episode():
    from wheelenv.env import SidewalkEnv
    from wheelenv.shared_control import make_policy

    def run(seed):
        env = SidewalkEnv("city", "heldout")
        policy = make_policy("manual", env)
        env.reset(seed=seed)
        policy.reset(env.route, env.start_pose, env.t_s)
        out = []
        for _ in range(150):
            _, _, te, tr, info = env.step_command(policy.step(env.frame))
            out.append((info["x_m"], info["y_m"], info["intent_forward"], info["user/avoiding"]))
            if te or tr:
                break
        env.close()
        return out, info["user"]

    a, b = run(5), run(5)
    assert a == b
    assert run(6)[0] != a[0]


# -- users from files -------------------------------------------------------------------------------
USERS_YAML = """\
- impaired
- name: my-user
  tremor: {amplitude: 0.35}
  lag: {delay_s: 1.2}
  drift: {turn_bias: -0.25}
  inattention: {mean_attentive_s: 7.0, mean_spell_s: 3.0}
  low_vision: {range_factor: 0.4}
  perception: {fov_deg: 80.0}
"""


def test_users_file_entries(tmp_path):
    f = tmp_path / "users.yaml"
    f.write_text(USERS_YAML)
    users = users_from_file(f)
    assert users[0].name == "impaired"
    mine = users[1]
    assert mine.name == "my-user" and mine.tremor.amplitude == 0.35 and mine.lag.delay_s == 1.2
    assert mine.low_vision.range_factor == 0.4 and mine.perception.fov_deg == 80.0
    assert mine.inattention.mean_spell_s == 3.0 and mine.spasm is None
    for bad, needle in (
        ("- name: x\n  tremor: {amplitud: 0.3}\n", "amplitud"),
        ("- name: x\n  lag: {delay_s: -1}\n", "delay_s"),
        ("- nobody\n", "nobody"),
        ("{}\n", "list"),
    ):
        f.write_text(bad)
        with pytest.raises(ConfigError, match=needle):
            users_from_file(f)


def test_evaluate_users_file_cycles_entries_and_names_records(tmp_path):
    f = tmp_path / "users.yaml"
    f.write_text("- cooperative\n- name: shaky\n  tremor: {amplitude: 0.2}\n")
    out = tmp_path / "ep.jsonl"
    cmd = [sys.executable, "-m", "wheelnav", "evaluate", "--controllers", "manual", "--scenarios", "thesis-line"]
    cmd += ["--users", str(f), "--episodes", "3", "--workers", "1", "--no-progress", "--episodes-out", str(out)]
    subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=300)
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["user"] for r in records] == ["cooperative", "shaky", "cooperative"]
    assert all(r["end_reason"] in ("goal", "fall", "collision", "blocked", "timeout") for r in records)
    f.write_text("- name: shaky\n  tremor: {amplitude: 0.2, colour: red}\n")
    bad = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2
    lines = [line for line in bad.stderr.strip().splitlines() if not line.startswith("pybullet build time")]
    assert len(lines) == 1 and "colour" in lines[0]


# -- drivable worlds --------------------------------------------------------------------------------
def test_every_city_world_leaves_a_free_passage():
    from wheelenv.scenarios import load_scenario
    from wheelenv.world.passage import narrowest_passage

    redraws = 0
    for seed in range(60):
        scen = load_scenario("city", np.random.default_rng(seed))
        width, _ = narrowest_passage(scen.layout)
        assert width >= scen.conf.city.min_passage_m
        redraws += scen.redraws
    assert redraws > 0  # the check does reject worlds (else it tests nothing)


def test_the_ground_covers_the_sidewalk_where_the_overlay_of_its_parts_fails():
    # cooperative city seed 4589: GEOS's union of the sidewalk and the flush verge beside it came out as
    # the verge alone, and the chair spawned over missing ground fell at t = 0.1 s (manual and classical)
    from classic.types import Command
    from wheelenv.env import SidewalkEnv

    env = SidewalkEnv("city", "cooperative")
    env.reset(seed=4589)
    lay = env.layout
    assert lay.raised.area == pytest.approx(lay.sidewalk_full.union(lay.verges, grid_size=1e-9).area, rel=1e-9)
    events = set()
    for _ in range(10):
        _o, _r, _term, _trunc, info = env.step_command(Command(0.0, 0.0))
        events.update(info["events"])
    env.close()
    assert not events


def test_narrowest_passage_sees_a_hole_beside_a_bin():
    from wheelenv.world.passage import narrowest_passage

    lay = layout_with(
        obstacles=(ObstacleConf("bin", s_m=10.0, lateral_m=0.8),),
        holes=(HoleConf(s_m=11.0, lateral_m=-0.6, length_m=0.5, width_m=0.5, depth_m=0.1),),
    )
    width, s = narrowest_passage(lay)
    assert width == pytest.approx((0.8 - 0.3) - (-0.6 + 0.25), abs=1e-6)
    assert 9.0 <= s <= 12.0


def test_a_goal_against_a_bench_moves_along_the_sidewalk_to_where_the_chair_fits():
    import shapely

    from wheelenv.goal_placement import GOAL_CLEARANCE_M, reachable_goal
    from wheelenv.users import Goal

    lay = layout_with(obstacles=(ObstacleConf("bench", s_m=15.0, lateral_m=-0.5),))
    bench = lay.obstacles[0].footprint
    stop = Goal((float(bench.bounds[0]) - 0.16, -0.3), kind="stop")  # 0.16 m before the bench (seed 4005)
    moved = reachable_goal(stop, lay)
    assert bench.distance(shapely.Point(moved.xy_m)) >= GOAL_CLEARANCE_M - 1e-9
    assert moved.xy_m[1] == pytest.approx(-0.3) and moved.kind == "stop"  # same side of the path
    assert abs(moved.xy_m[0] - stop.xy_m[0]) <= 4.0  # the nearest station that fits, not anywhere
    # a change of mind's later goal is placed the same way; the route's own end and a clear goal stay
    change = Goal((30.0, 0.0), change_at_s=5.0, then=stop)
    assert reachable_goal(change, lay).then == moved and reachable_goal(change, lay).xy_m == (30.0, 0.0)
    clear = Goal((5.0, 0.0), kind="stop")
    assert reachable_goal(clear, lay) is clear
    assert reachable_goal(Goal(stop.xy_m), lay).xy_m == stop.xy_m


def test_city_goals_lie_where_the_chair_can_reach_them():
    import shapely

    from wheelenv.env import SidewalkEnv
    from wheelenv.goal_placement import GOAL_CLEARANCE_M

    env = SidewalkEnv("city", "cooperative")
    try:
        checked = 0
        for seed in range(40):
            env.reset(seed=seed)
            lay = env.layout
            shapes = [o.footprint for o in lay.obstacles] + [h.polygon for h in lay.holes]
            goal = env.user._root_goal
            while goal is not None:
                if goal.kind != "end" and shapes:
                    gap = shapely.union_all(shapes).distance(shapely.Point(goal.xy_m))
                    assert gap >= GOAL_CLEARANCE_M - 1e-9, (seed, goal)
                    checked += 1
                goal = goal.then
        assert checked >= 5  # doors and stops were drawn (else this tests nothing)
    finally:
        env.close()


def test_cooperative_manual_reaches_the_goal_in_city_worlds():
    from train.evaluation.evaluate import EvalSpec, evaluate

    spec = EvalSpec(controllers=("manual",), scenarios=("city",), episodes=24, seed=500, workers=1, n_boot=10)
    _, results = evaluate(spec, progress=False)
    reasons = [r["end_reason"] for r in results]
    assert reasons.count("goal") >= 23, reasons
    assert not any(r["falls"] or r["collisions"] for r in results)


# -- why an episode ended -----------------------------------------------------------------------------
def test_end_reason_and_what_held_the_chair():
    from train.evaluation.metrics import EpisodeMeter, MetricConf
    from wheelenv.env import end_reason

    assert end_reason(True, False, False, False, False) == "goal"
    assert end_reason(False, True, True, False, False) == "fall"
    assert end_reason(False, False, True, False, False) == "collision"
    assert end_reason(False, False, False, True, False) == "blocked"
    assert end_reason(False, False, False, False, True) == "timeout"
    assert end_reason(False, False, False, False, False) is None

    def info(v, reason=None):
        return {"x_m": 0.0, "y_m": 0.0, "lateral_m": 0.0, "v_m_s": v, "omega_rad_s": 0.0, "t_s": 1.0}, reason

    def run(steps):
        meter = EpisodeMeter(MetricConf(), ("drop", "drop"), 1.0)
        meter.start(info(0.0)[0])
        for v, stick, command, shield in steps:
            meter.step(info(v)[0], stick, command, {"shield": shield})
        last = dict(info(0.0)[0], goal_xy_m=(5.0, 0.0), reached_goal=False, fall=False, collision=False)
        return meter.result(dict(last, end_reason="timeout"))

    moving = (0.5, (0.5, 0.0), (0.5, 0.0), False)
    assert run([moving, (0.0, (0.5, 0.0), (0.0, 0.0), True)])["held_by"] == "shield"
    assert run([(0.0, (0.5, 0.0), (0.0, 0.0), False)])["held_by"] == "controller"
    assert run([(0.0, (0.5, 0.0), (0.5, 0.0), False)])["held_by"] == "stuck"
    assert run([(0.0, (0.5, 0.0), (0.0, 0.0), True), (0.0, (0.0, 0.0), (0.0, 0.0), False)])["held_by"] == "user"
    assert run([moving])["held_by"] == "none"
    assert run([moving])["end_reason"] == "timeout"
