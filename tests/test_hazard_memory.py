"""classic.perception.hazard_memory and the controller's memory of raised obstacles for the swept guard.

The scene test ray-casts the tilted laser against a bin (an axis-aligned box on flat ground), so the bin
leaves the scan exactly when the real laser would lose it: once it is beside the seat.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from classic.arbitration.footprint import box_signed_distance, footprint_boxes
from classic.config import from_mapping
from classic.controller import ClassicalController
from classic.controller_conf import ControllerConf
from classic.errors import ConfigError
from classic.navigation.route import Route
from classic.perception.hazard_memory import HazardMemory, MemoryConf
from classic.perception.scanner import ScannerGeometry
from classic.types import Frame, Joystick, LaserScan, Odometry, Pose2D
from policies.contract import SharedAutonomy, SharedConf

GEOM = ScannerGeometry()
ANGLES = GEOM.angles_rad
LINE = Route.from_local(np.array([[0.0, 0.0], [0.0, 30.0]]), 45.5, -73.6, "line")


# ------------------------------------------------------------------------------------------ HazardMemory
def test_memory_forgets_by_displacement_by_age_and_behind_beyond_range():
    mem = HazardMemory(MemoryConf(travel_m=2.0, range_m=3.0, max_age_s=10.0, edge_max_age_s=1.0))
    here = Pose2D(0.0, 0.0, 0.0)
    mem.update(np.array([[1.0, 0.5], [1.0, -0.5]]), np.array([False, True]), here, 0.0)
    assert len(mem) == 2
    mem.update(np.empty((0, 2)), np.empty(0, bool), here, 0.9)
    assert len(mem) == 2  # the edge point is 0.9 s old: kept
    mem.update(np.empty((0, 2)), np.empty(0, bool), here, 1.1)
    np.testing.assert_array_equal(mem.xy, [[1.0, 0.5]])  # the edge point is 1.1 s old: forgotten
    mem.update(np.empty((0, 2)), np.empty(0, bool), Pose2D(-1.9, 0.0, 0.0), 9.9)
    assert len(mem) == 1  # 1.9 m from where it was seen, 9.9 s old: kept
    mem.update(np.empty((0, 2)), np.empty(0, bool), here, 10.1)
    assert len(mem) == 0  # 10.1 s: forgotten by age
    mem.update(np.array([[1.0, 0.0]]), np.array([False]), here, 10.1)
    mem.update(np.empty((0, 2)), np.empty(0, bool), Pose2D(-2.01, 0.0, 0.0), 10.2)
    assert len(mem) == 0  # 2.01 m from where it was seen: forgotten
    mem.update(np.array([[1.0, 0.0]]), np.array([False]), here, 0.0)
    mem.update(np.empty((0, 2)), np.empty(0, bool), Pose2D(5.0, 0.0, 0.0), 0.0)
    assert len(mem) == 0  # 4 m away and behind: forgotten


def test_rocking_in_place_does_not_forget_the_hole_ahead():
    """City seed 119: an impaired user's stick rocked the chair back and forth before a hole for 112 s,
    4 m of driving in all; forgetting by distance driven dropped the hole still 1 m ahead."""
    mem = HazardMemory(MemoryConf(travel_m=4.0, range_m=4.0))
    mem.update(np.array([[1.2, 0.1], [1.3, -0.1]]), np.array([False, False]), Pose2D(0.0, 0.0, 0.0), 0.0)
    for k in range(1, 400):  # 0.1 m forward, 0.1 m back, with a little turning: 40 m driven
        x = 0.1 * (k % 2)
        mem.update(np.empty((0, 2)), np.empty(0, bool), Pose2D(x, 0.0, 0.05 * (-1) ** k), 0.1 * k)
    assert len(mem) == 2
    bx, _ = mem.body(Pose2D(0.0, 0.0, 0.0))
    np.testing.assert_allclose(sorted(bx), [1.2, 1.3])


def test_memory_merges_a_cell_keeps_its_latest_stamp_and_the_nearest_beyond_max_points():
    mem = HazardMemory(MemoryConf(cell_m=0.1, max_points=2, travel_m=1.0))
    here = Pose2D(0.0, 0.0, 0.0)
    mem.update(np.array([[1.01, 0.01]]), np.array([False]), here, 0.0)
    # the same cell, seen again from 0.5 m further on (body x 0.55 is odometry x 1.05)
    mem.update(np.array([[0.55, 0.05]]), np.array([False]), Pose2D(0.5, 0.0, 0.0), 1.0)
    np.testing.assert_allclose(mem.xy, [[1.05, 0.05]])
    mem.update(np.empty((0, 2)), np.empty(0, bool), Pose2D(1.4, 0.0, 0.0), 2.0)
    assert len(mem) == 1  # re-seen from x = 0.5 m: 0.9 m from there, kept
    mem.update(np.array([[1.6, 0.0], [0.6, 0.0]]), np.array([False, False]), Pose2D(1.4, 0.0, 0.0), 2.0)
    np.testing.assert_allclose(mem.xy, [[1.05, 0.05], [2.0, 0.0]])  # the nearest two, in order


def test_memory_keeps_points_in_its_frame_and_body_is_their_view_from_a_pose():
    mem = HazardMemory()
    mem.update(np.array([[2.0, 1.0]]), np.array([False]), Pose2D(1.0, 1.0, math.pi / 2), 0.0)
    np.testing.assert_allclose(mem.xy, [[0.0, 3.0]], atol=1e-12)  # body (2, 1) of a chair facing +y
    bx, by = mem.body(Pose2D(0.0, 0.0, math.pi))
    np.testing.assert_allclose([bx[0], by[0]], [0.0, -3.0], atol=1e-12)


def test_the_side_of_a_remembered_drop_turns_with_the_chair():
    """A drop seen on the right keeps its direction in the odometry frame: still on the right after a
    small turn, unknown (ahead or behind) after a quarter turn, on the left after a half turn; a hole's
    point and a point given no side have none."""
    mem = HazardMemory()
    here = Pose2D(2.0, 1.0, 0.3)
    mem.update(np.array([[1.5, -0.4], [1.5, 0.4]]), np.array([True, False]), here, 0.0, drop_side=np.array([-1, 0]))
    mem.update(np.array([[1.0, 1.0]]), np.array([True]), here, 0.0)
    for turn, side in ((0.0, -1), (0.5, -1), (math.pi / 2, 0), (-math.pi / 2, 0), (math.pi, 1)):
        np.testing.assert_array_equal(mem.drop_sides(Pose2D(2.5, 1.2, 0.3 + turn)), [side, 0, 0])
    assert mem.drop_sides(here).dtype.kind == "i"


@pytest.mark.parametrize(
    "field, value",
    [("travel_m", -1.0), ("max_age_s", math.nan), ("cell_m", 0.0), ("cell_m", math.inf), ("max_points", 0)],
)
def test_memory_conf_rejects_bad_values(field, value):
    with pytest.raises(ConfigError, match=field):
        MemoryConf(**{field: value})


def test_controller_conf_validates_the_obstacle_memory():
    with pytest.raises(ConfigError, match="obstacle_memory_s"):
        ControllerConf(obstacle_memory_s=-1.0)


# ------------------------------------------------------------------------------------------ the scene
BIN = (-0.95, -0.55, 1.0, 1.4, 0.3)
"""A low planter (world x0, x1, y0, y1, height m) left of a chair driving north along x = 0: 0.2 m clear
of the seat's 0.35 m half-width (outside the reflexes' corridor, 0.45 m), and lower than the laser's mount
(0.45 m), so the scan sees it only while it is at least ~0.4 m ahead of the mount."""


def box_scan(t: float, pose: Pose2D, box=BIN) -> LaserScan:
    """The tilted laser of a chair at ``pose`` over flat ground with one box (world x0, x1, y0, y1, height):
    each beam's range to the nearer of the ground and the box (slab method)."""
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    d = GEOM.directions_body(ANGLES)
    dw = np.column_stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1], d[:, 2]])
    o = np.array([pose.x_m + c * GEOM.forward_m, pose.y_m + s * GEOM.forward_m, GEOM.height_m])
    lo, hi = np.array([box[0], box[2], 0.0]), np.array([box[1], box[3], box[4]])
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (lo - o) / dw, (hi - o) / dw
    near = np.nanmax(np.minimum(t0, t1), axis=1)
    far = np.nanmin(np.maximum(t0, t1), axis=1)
    hit = (near <= far) & (near > 0.0)
    r = np.where(hit, np.minimum(near, GEOM.expected_range_flat(ANGLES)), GEOM.expected_range_flat(ANGLES))
    return LaserScan(t, ANGLES, np.minimum(r, GEOM.max_range_m), GEOM.max_range_m)


def bin_clearance_m(pose: Pose2D, conf, box=BIN) -> float:
    """Smallest signed distance (m) from the bin's outline (5 cm samples) to the chair's body footprint."""
    x0, x1, y0, y1, _ = box
    u = np.linspace(0.0, 1.0, 9)
    ring = np.concatenate(
        [np.column_stack([x0 + (x1 - x0) * u, np.full(9, y)]) for y in (y0, y1)]
        + [np.column_stack([np.full(9, x), y0 + (y1 - y0) * u]) for x in (x0, x1)]
    )
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    dx, dy = ring[:, 0] - pose.x_m, ring[:, 1] - pose.y_m
    bx, by = c * dx + s * dy, -s * dx + c * dy
    body, _ = footprint_boxes(conf.arbiter)
    return float(min(box_signed_distance(bx, by, b).min() for b in body))


def pass_the_bin_then_turn_left(memory: bool, shared: bool = False):
    """Perfect odometry: full stick ahead until the bin is beside the seat (the chair's axle at y = 0.9),
    then full stick left for 4 s; the classical stack in manual mode, or (``shared``) the contract's
    SharedAutonomy with α = 0 (the user drives) and its shield. Returns (controller, poses of the turn,
    commands of the turn, whether the scan saw the bin on the turn's first tick)."""
    mode = "semi_autonomous" if shared else "manual"
    conf = from_mapping(ControllerConf, {"mode": mode, "path": "route", "obstacle_memory": memory})
    if shared:
        core = SharedAutonomy(SharedConf(controller=conf))
        ctl = core.ctl

        def step(frame):
            core.observe(frame)
            return core.command([-1.0, 0.0, 0.0])
    else:
        core = ctl = ClassicalController(conf)
        step = ctl.step
    pose = Pose2D(0.0, -2.0, math.pi / 2)
    core.reset(LINE, pose, 0.0)
    v = w = 0.0
    poses, cmds, seen = [], [], []
    for k in range(1, 400):
        t = round(0.1 * k, 9)
        mid = pose.theta_rad + 0.5 * w * 0.1
        pose = Pose2D(pose.x_m + v * 0.1 * math.cos(mid), pose.y_m + v * 0.1 * math.sin(mid), pose.theta_rad + w * 0.1)
        turning = pose.y_m >= 0.9 or poses
        stick = (0.0, 1.0) if turning else (1.0, 0.0)
        cmd = step(Frame(t, Odometry(t, v, w, 0.1), Joystick(t, *stick), None, box_scan(t, pose)))
        v, w = cmd.v_m_s, cmd.omega_rad_s
        if turning:
            poses.append(pose)
            cmds.append(cmd)
            seen.append(bool(ctl.curb.positive))
            if len(poses) == 40:
                break
    return ctl, poses, cmds, seen[0]


def test_the_bin_beside_the_seat_is_out_of_the_scan_and_a_turn_in_place_without_memory_hits_it():
    """The premise (city seeds 17, 35: the chassis hit a tree the laser no longer saw during a turn in
    place): without the memory, the swept guard knows nothing of the bin and the turn drives into it."""
    ctl, poses, cmds, seen = pass_the_bin_then_turn_left(memory=False)
    assert not seen  # the bin beside the seat is not in the scan
    assert cmds[0].omega_rad_s == ctl.conf.arbiter.omega_full_rad_s and cmds[0].source == "joystick"
    assert min(bin_clearance_m(p, ctl.conf) for p in poses) < 0.0  # contact


def test_the_remembered_bin_stops_the_turn_in_place_before_the_chassis_reaches_it():
    """With the memory, the bin's hit points from the approach stay in the odometry frame; the swept
    guard cuts the turn: the chair keeps a clearance from the bin and still turns as far as it may."""
    ctl, poses, cmds, seen = pass_the_bin_then_turn_left(memory=True)
    assert not seen and not ctl.curb.positive and ctl.status.remembered_obstacles > 0
    assert all(h.kind == "positive" for h in ctl.guard_hazards) and ctl.guard_hazards
    clearance = min(bin_clearance_m(p, ctl.conf) for p in poses)
    assert clearance > 0.03  # the remembered hit points are the bin's face: about the guard's 5 cm
    turned = poses[-1].theta_rad - poses[0].theta_rad
    assert 0.05 < turned < 1.0  # it turned some, then was held
    assert cmds[-1].omega_rad_s == 0.0 and ctl.active == "obstacle"


@pytest.mark.parametrize("memory", [False, True])
def test_the_shield_of_the_contract_checks_the_turn_against_the_same_memory(memory):
    """Through SharedAutonomy (α = 0, the user's full-left stick, shield on): the shield's swept guard gets
    the controller's remembered obstacles (ctl.guard_hazards), so the turn is held exactly as the
    classical stack holds it; without the memory it drives into the planter."""
    ctl, poses, _, seen = pass_the_bin_then_turn_left(memory=memory, shared=True)
    assert not seen
    clearance = min(bin_clearance_m(p, ctl.conf) for p in poses)
    assert clearance > 0.03 if memory else clearance < 0.0


def test_latest_per_cell_matches_the_two_column_unique_it_replaces():
    from classic.perception.hazard_memory import latest_per_cell

    rng = np.random.default_rng(4)
    for n, spread in ((1, 1.0), (50, 0.2), (600, 3.0), (600, 400.0)):
        xy = rng.uniform(-spread, spread, (n, 2))
        xy[n // 2 :] = xy[: n - n // 2] + rng.normal(0.0, 0.01, (n - n // 2, 2))  # many points share a cell
        cells = np.floor(xy / 0.05).astype(np.int64)
        _, last = np.unique(cells[::-1], axis=0, return_index=True)
        np.testing.assert_array_equal(latest_per_cell(xy, 0.05), np.sort(n - 1 - last))
