"""classic.controller: the whole classical stack driving a kinematic unicycle around the thesis square.

Sensors are the project's pure-numpy models (wheelenv.sensors: GPS 18 WAAS error model, wheel encoders
with calibration errors and slip); the laser sees flat ground (ScannerGeometry.expected_range_flat).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from classic.config import from_mapping
from classic.controller import ClassicalController, ControllerError
from classic.controller_conf import ControllerConf
from classic.errors import ConfigError
from classic.navigation.gpx import load_gpx
from classic.navigation.navigator import path_arclength
from classic.navigation.route import Route
from classic.perception.scanner import ScannerGeometry
from classic.types import Estimate, Frame, GpsFix, Joystick, LaserScan, Odometry, Pose2D
from wheelenv.sensors.gps import GpsSimulator, gps_preset
from wheelenv.sensors.odometry import OdometryConf, WheelEncoders

ROUTE = load_gpx("wheelnav/data/thesis_square.gpx")
GEOM = ScannerGeometry()
ANGLES = GEOM.angles_rad
FLAT = np.minimum(GEOM.expected_range_flat(ANGLES), GEOM.max_range_m)
DT = 0.1


def start_of(ctl):
    pts = ctl.path_points(ROUTE)
    d = pts[1] - pts[0]
    return pts, Pose2D(float(pts[0, 0]), float(pts[0, 1]), math.atan2(d[1], d[0]))


def drive(conf, seed, steps=2000, stick=None, scan_every=2, ranges=None):
    """Closed loop: controller -> perfect unicycle -> sensors. ``stick(t) -> (fwd, turn)``; ``ranges``: the
    laser ranges, fixed or ``ranges(t)``."""
    ctl = ClassicalController(conf)
    pts, start = start_of(ctl)
    ctl.reset(ROUTE, start)
    gps = GpsSimulator(gps_preset("gps18-waas"), ROUTE.frame, np.random.default_rng(seed))
    enc = WheelEncoders(OdometryConf(), np.random.default_rng(seed + 1000))
    x, y, th, v, w = start.x_m, start.y_m, start.theta_rad, 0.0, 0.0
    fix = scan = None
    log = []
    for k in range(steps):
        t = round((k + 1) * DT, 9)
        odo = enc.measure(t, v, w, DT)
        mid = th + 0.5 * w * DT
        x, y, th = x + v * DT * math.cos(mid), y + v * DT * math.sin(mid), th + w * DT
        fix = gps.sample(t, x, y) or fix
        if k % scan_every == 0:
            r = FLAT if ranges is None else (ranges(t) if callable(ranges) else ranges)
            scan = LaserScan(t, ANGLES, r.copy(), GEOM.max_range_m)
        joy = Joystick(t, *(stick(t) if stick else (0.0, 0.0)))
        cmd = ctl.step(Frame(t, odo, joy, fix, scan))
        v, w = cmd.v_m_s, cmd.omega_rad_s
        log.append((t, x, y, th, v, w, ctl.active, ctl.nav_index))
        if ctl.navigation.nav.done:
            break
    return ctl, pts, log


def cross_track(xy, pts):
    a, b = pts[:-1], pts[1:]
    d = b - a
    l2 = (d**2).sum(1)
    P = xy[:, None, :]
    f = np.clip(((P - a) * d).sum(-1) / l2, 0.0, 1.0)
    return np.hypot(*(a + f[..., None] * d - P).transpose(2, 0, 1)).min(1)


def test_autonomous_square_returns_to_start():
    """§3.8 test 3: back at the start within 0.6 m (mean of 3 receivers), cross-track RMS <= 0.5 m."""
    ends, rmss = [], []
    for seed in range(3):
        ctl, pts, log = drive(ControllerConf(), seed)
        assert ctl.navigation.nav.done
        xy = np.array([(r[1], r[2]) for r in log])
        ends.append(float(np.hypot(*(xy[-1] - pts[0]))))
        rmss.append(float(np.sqrt(np.mean(cross_track(xy, pts) ** 2))))
        assert {r[6] for r in log} <= {"navigator"}
        assert len(ctl.history) == len(log) and ctl.history[-1].t_s == log[-1][0]
    assert np.allclose(pts[0], pts[-1])  # a closed route: the arrival point is the start
    assert np.mean(ends) <= 0.6 and max(ends) <= 0.8, ends
    assert max(rmss) <= 0.5, rmss


def test_semi_autonomous_takeover_then_rejoin_ahead():
    """§C.3: the user drives for a few seconds, lets go, the navigator rejoins at the nearest point ahead."""
    conf = from_mapping(ControllerConf, {"mode": "semi_autonomous"})

    def stick(t):
        return (0.9, 0.15) if 15.0 <= t < 21.0 else (0.0, 0.0)

    ctl, pts, log = drive(conf, seed=4, steps=400, stick=stick)
    active = [r[6] for r in log]
    t = np.array([r[0] for r in log])
    assert set(active[int(np.searchsorted(t, 15.05)) : int(np.searchsorted(t, 20.95))]) == {"joystick"}
    k_release = int(np.searchsorted(t, 21.0 - 1e-9))
    assert active[k_release] == "navigator"
    before = log[int(np.searchsorted(t, 14.95))][7]
    after = log[k_release][7]
    assert after > before
    # the new target is the first point strictly ahead of the chair's (estimated) projection on the path
    est = ctl.history[k_release]
    s = path_arclength(pts)
    a, b = pts[:-1], pts[1:]
    d = b - a
    f = np.clip(((np.array([est.x_m, est.y_m]) - a) * d).sum(1) / (d**2).sum(1), 0.0, 1.0)
    j = int(np.argmin(np.hypot(*(a + f[:, None] * d - [est.x_m, est.y_m]).T)))
    s_proj = s[j] + f[j] * np.hypot(*d[j])
    assert s[after] > s_proj >= s[after - 1] - 1e-6
    # and the chair comes back onto the path afterwards
    xy = np.array([(r[1], r[2]) for r in log[-50:]])
    assert cross_track(xy, pts).max() < 0.5


def test_autonomous_touch_advances_three_points():
    conf = from_mapping(ControllerConf, {"mode": "autonomous"})
    _, _, log = drive(conf, seed=5, steps=120, stick=lambda t: (0.5, 0.0) if 10.0 <= t < 10.5 else (0.0, 0.0))
    i = [r[7] for r in log]
    k = int(np.searchsorted([r[0] for r in log], 10.0 - 1e-9))
    assert i[k] >= i[k - 1] + 3
    assert {r[6] for r in log} == {"navigator"}  # the stick never drives in autonomous mode


def test_missing_or_stale_laser_stops_the_chair():
    ctl = ClassicalController()
    _, start = start_of(ctl)
    ctl.reset(ROUTE, start)
    odo = Odometry(0.1, 0.5, 0.0, 0.1)
    cmd = ctl.step(Frame(0.1, odo, Joystick(0.1, 0.0, 0.0), None, None))
    assert (cmd.v_m_s, cmd.omega_rad_s, ctl.active) == (0.0, 0.0, "no_laser")
    manual = ClassicalController(from_mapping(ControllerConf, {"mode": "manual"}))
    manual.reset(ROUTE, start)
    old = LaserScan(0.0, ANGLES, FLAT.copy(), GEOM.max_range_m)
    ok = manual.step(Frame(0.2, odo, Joystick(0.2, 1.0, 0.0), None, old))
    assert ok.v_m_s == pytest.approx(1.0) and manual.active == "joystick"
    cmd = manual.step(Frame(0.9, Odometry(0.9, 0.5, 0.0, 0.1), Joystick(0.9, 1.0, 0.0), None, old))
    assert (cmd.v_m_s, cmd.omega_rad_s, manual.active) == (0.0, 0.0, "no_laser")
    assert manual.curb is None and manual.margins == (None, None)


def test_pole_ahead_takes_over_from_the_stick():
    """A pole in the scan ahead (beams 80-100° hit it at 1.0 m): the obstacle reflex caps v and turns."""
    ranges = FLAT.copy()
    ranges[80:101] = 1.0
    conf = from_mapping(ControllerConf, {"mode": "manual"})
    ctl, _, log = drive(conf, seed=6, steps=30, stick=lambda t: (1.0, 0.0), ranges=ranges)
    assert ctl.curb.positive and ctl.active == "obstacle"
    assert max(r[4] for r in log) <= conf.arbiter.near_speed_m_s + 1e-12
    assert all(abs(r[5]) == conf.arbiter.reflex_omega_rad_s for r in log)


def test_frontal_drop_stops_the_chair_before_the_edge_and_lets_it_turn_away():
    """The scan line crosses an edge across the path (the street beyond an outer corner, 12 cm down): one
    scan reads it as pitch, the FrontalDropDetector flags it; the chair stops before the edge (its front
    at least the stop clearance short of it) and may turn in place until it sees its own level again."""
    street = np.minimum(GEOM.expected_range_flat(ANGLES, 0.12), GEOM.max_range_m)
    t_edge, t_turn = 3.0, 7.0

    def ranges(t):
        return street if t_edge <= t < t_turn + 1.0 else FLAT

    def stick(t):
        return (1.0, 0.0) if t < t_turn else (0.0, -1.0)

    conf = from_mapping(ControllerConf, {"mode": "manual"})
    ctl = ClassicalController(conf)
    assert not ctl.perception.detector.detect(LaserScan(0.0, ANGLES, street.copy(), GEOM.max_range_m)).negative
    ctl, _, log = drive(conf, seed=8, steps=100, stick=stick, ranges=ranges)
    t = np.array([r[0] for r in log])
    xy = np.array([(r[1], r[2]) for r in log])
    # the first scan showing the street (a scan every 2 ticks) is the first "obstacle" tick
    k_edge = next(k for k, r in enumerate(log) if r[6] == "obstacle")
    assert t_edge <= t[k_edge] <= t_edge + 0.2
    # the edge lies at most the look-ahead beyond where the axle was when the scan line crossed it
    look = ctl.perception.frontal_detector.look_ahead_m
    travelled = np.hypot(*(xy[int(np.searchsorted(t, t_turn - 1e-9))] - xy[k_edge]))
    # (measured by the odometry: 1% for its wheel-radius calibration error, 0.3% std)
    assert travelled <= 1.01 * (look - conf.arbiter.front_overhang_m - conf.arbiter.stop_clearance_m)
    assert all(r[6] == "obstacle" for r in log[k_edge : int(np.searchsorted(t, t_turn))])
    assert log[int(np.searchsorted(t, t_turn - 1e-9)) - 1][4] < 0.01  # (nearly) stopped at the bound
    # turning in place (the stick's turn kept, v = 0) until the scan sees the chair's level again
    turning = log[int(np.searchsorted(t, t_turn + 0.2)) : int(np.searchsorted(t, t_turn + 0.9))]
    assert all(r[4] == 0.0 and r[5] < -0.5 for r in turning)
    assert not ctl.perception.frontal.active and ctl.active == "joystick"


def test_obstacle_beyond_a_frontal_drop_edge_is_planned_with_unknown_margins(monkeypatch):
    """Issue 5 regression: at an outer corner the frontal view has no Den1/Den2 (margins unknown); a pole
    in the corridor then reached the planner with math.inf margins, which raised PlanError out of
    step(). Now the planner takes inf as "no known edge" and the chair still stops at the edge."""
    import classic.navigation.stage as controller

    calls = []

    def spy(*args, **kwargs):
        out = avoid(*args, **kwargs)
        calls.append((args[4], args[5], out))
        return out

    avoid = controller.avoid_far_obstacle
    monkeypatch.setattr(controller, "avoid_far_obstacle", spy)
    street = np.minimum(GEOM.expected_range_flat(ANGLES, 0.12), GEOM.max_range_m)
    pole = street.copy()
    pole[85:96] = 1.0  # 0.26 m above the street level: kept by frontal_view as a real obstacle

    def ranges(t):
        return FLAT if t < 3.0 else (street if t < 3.6 else pole)

    conf = from_mapping(ControllerConf, {"mode": "manual"})
    ctl, _, log = drive(conf, seed=8, steps=80, stick=lambda t: (1.0, 0.0), ranges=ranges)
    assert ctl.perception.frontal.active and ctl.curb.positive and ctl.margins == (None, None)
    assert calls and all(r == math.inf and g == math.inf for r, g, _ in calls)
    assert ctl.navigation.plan_fault is None and ctl.navigation.plan_faults == 0
    k_edge = next(k for k, r in enumerate(log) if r[6] == "obstacle")
    assert all(r[6] == "obstacle" for r in log[k_edge:]) and log[-1][4] < 0.01  # held at the edge


def test_planner_trouble_keeps_the_route_instead_of_raising(monkeypatch, caplog):
    """A planner that raises (any WheelnavError) must not crash the chair: step() keeps the route, i.e.
    commands exactly what the controller with detours off commands, warns once and reports the fault."""
    import classic.navigation.stage as controller
    from classic.navigation.planner import PlanError

    def broken(*args, **kwargs):
        raise PlanError("injected fault")

    ranges = FLAT.copy()
    ranges[80:101] = 1.0  # a pole ahead, in the corridor, on every scan
    base = {"mode": "semi_autonomous"}
    _, _, ref = drive(from_mapping(ControllerConf, {**base, "detour": False}), seed=6, steps=40, ranges=ranges)
    monkeypatch.setattr(controller, "avoid_far_obstacle", broken)
    with caplog.at_level("WARNING", logger="classic.controller"):
        ctl, _, log = drive(from_mapping(ControllerConf, base), seed=6, steps=40, ranges=ranges)
    assert log == ref
    assert ctl.navigation.plan_fault == "PlanError: injected fault" and ctl.navigation.plan_faults == 40
    assert sum("detour planning failed" in r.getMessage() for r in caplog.records) == 1
    assert ctl.active == "obstacle"  # the arbiter's reflex still handles the pole


LINE = Route.from_local(np.array([[0.0, 0.0], [0.0, 30.0]]), 45.5, -73.6, "line")


def hole_scan(t, x, y, hole=(6.0, 6.6, -0.3, 0.3, 0.10)):
    """The tilted laser of a chair at (x, y) heading +y over flat ground with a hole (world y0..y1,
    x0..x1, depth, m): its beams landing in the hole read the deeper floor."""
    flat = GEOM.expected_range_flat(ANGLES)
    pts = GEOM.points_body(ANGLES, flat)  # body x forward = world +y, body y left = world -x
    wy, wx = y + pts[:, 0], x - pts[:, 1]
    y0, y1, x0, x1, depth = hole
    inside = (wy >= y0) & (wy <= y1) & (wx >= x0) & (wx <= x1)
    r = np.where(inside, GEOM.expected_range_flat(ANGLES, depth), flat)
    return LaserScan(t, ANGLES, np.minimum(r, GEOM.max_range_m), GEOM.max_range_m)


def test_remembered_hole_still_holds_the_chair_after_30_s():
    """Issue 5 regression: a 0.6 m hole passes under the scan line (the scan beyond it is flat again), the
    chair stops 1 m (axle) short of it on the remembered drop; with the stick held forward for 30 s more
    the memory must not expire (it used to after drop_memory_s = 5 s and the chair drove into it)."""
    conf = from_mapping(ControllerConf, {"mode": "manual", "path": "route"})
    ctl = ClassicalController(conf)
    x, y, v = 0.0, 1.0, 0.0
    ctl.reset(LINE, Pose2D(x, y, math.pi / 2), 0.0)
    rows = []
    for k in range(1, 451):  # 45 s of full stick ahead
        t = round(0.1 * k, 9)
        cmd = ctl.step(Frame(t, Odometry(t, v, 0.0, 0.1), Joystick(t, 1.0, 0.0), None, hole_scan(t, x, y)))
        v = cmd.v_m_s
        y += v * 0.1
        rows.append((t, y, v, ctl.active))
    front = conf.arbiter.front_overhang_m
    assert max(r[1] for r in rows) + front <= 6.0  # the chair's front never reaches the hole's edge
    late = [r for r in rows if r[0] >= 15.0]
    # it did come up to the hole: stopped about stop_distance_m (1.0 m) short of it (the edge seen ~0.1 m
    # into the hole, where the first beams land on its floor)
    assert late[0][1] > 6.0 - 1.0 - 0.1
    assert all(r[3] == "obstacle" and r[2] < 1e-3 for r in late)  # 30 s later still held
    np.testing.assert_array_equal(hole_scan(45.0, x, y).ranges_m, FLAT)  # the hole is no longer seen


def test_drop_memory_expires_by_displacement_and_drop_hazards_is_its_body_frame_view(monkeypatch):
    """The hole is seen once from a standing chair, then flat scans: kept for 60 s standing still; the
    chair then circles 4.4 m (radius 0.4 m): still kept, it never left the place it saw the hole from;
    then it drives straight: kept until it is drop_memory_travel_m (4 m) from that place, forgotten
    after. drop_hazards() is the body-frame view of remembered_drops (rotation oracle) and exactly what
    step() gives the arbiter."""
    import classic.controller as controller

    given = []

    def spy(*args, **kwargs):
        given.append(kwargs["extra_hazards"])
        return arbitrate(*args, **kwargs)

    arbitrate = controller.arbitrate
    monkeypatch.setattr(controller, "arbitrate", spy)
    conf = from_mapping(ControllerConf, {"mode": "manual", "path": "route"})
    ctl = ClassicalController(conf)
    ctl.reset(LINE, Pose2D(0.0, 4.0, math.pi / 2), 0.0)

    def tick(t, v, w, scan):
        ctl.step(Frame(t, Odometry(t, v, w, 0.1), Joystick(t, 0.0, 0.0), None, scan))

    tick(0.1, 0.0, 0.0, hole_scan(0.1, 0.0, 4.0))
    seen = ctl.remembered_drops
    assert len(seen) >= 3 and ctl.status.remembered_drops == len(seen)
    in_hole = (seen[:, 1] >= 6.0 - 1e-9) & (seen[:, 1] <= 6.6 + 0.05) & (np.abs(seen[:, 0]) <= 0.3 + 1e-9)
    assert np.all(in_hole)
    for k in range(2, 602):  # 60 s standing, flat scans (the hole no longer seen)
        t = round(0.1 * k, 9)
        tick(t, 0.0, 0.0, LaserScan(t, ANGLES, FLAT.copy(), GEOM.max_range_m))
    np.testing.assert_array_equal(ctl.remembered_drops, seen)
    pose = ctl.pose
    hz = ctl.drop_hazards()
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    d = seen - (pose.x_m, pose.y_m)
    body = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    body = body[(body[:, 0] > 0) & (np.hypot(*body.T) <= conf.drop_memory_m)]
    np.testing.assert_allclose([(h.x_m, h.y_m) for h in hz], body, atol=1e-9)
    assert all(h.kind == "negative" and h.lateral_min_m == h.lateral_max_m == h.y_m for h in hz)
    assert ctl.drop_hazards() == hz and ctl.active == "idle"  # stick released: stop, no reflex motion
    assert given[-1] == ctl.drop_hazards(ahead_only=False) == hz  # every point is ahead here
    travelled, k = 0.0, 602
    while travelled < 4.4:  # circle at 0.5 m/s, radius 0.4 m: 4.4 m driven, never 0.8 m away
        t = round(0.1 * k, 9)
        tick(t, 0.5, 1.25, LaserScan(t, ANGLES, FLAT.copy(), GEOM.max_range_m))
        travelled += 0.05
        k += 1
        assert len(ctl.remembered_drops) == len(seen), travelled
    start, seen_odo = np.array([0.0, 4.0]), ctl.perception.drops.xy.copy()  # where the chair saw them; odometry frame
    moved, checked = 0.0, 0
    while moved < 4.2:  # then straight on, the hole within drop_memory_m all along
        t = round(0.1 * k, 9)
        tick(t, 0.5, 0.0, LaserScan(t, ANGLES, FLAT.copy(), GEOM.max_range_m))
        k += 1
        odo = ctl.odometry_pose
        moved = float(np.hypot(odo.x_m - start[0], odo.y_m - start[1]))
        near = np.hypot(*(seen_odo - (odo.x_m, odo.y_m)).T).max() <= conf.drop_memory_m
        if moved <= 3.95 and near:
            assert len(ctl.remembered_drops) == len(seen), moved
            checked += 1
    assert checked > 30 and len(ctl.remembered_drops) == 0 and ctl.drop_hazards() == ()
    with pytest.raises(ConfigError):
        ControllerConf(drop_cell_m=0.0)
    with pytest.raises(ConfigError):
        from_mapping(ControllerConf, {"drop_memory_s": 5.0})  # replaced by drop_memory_travel_m


def test_sidewalk_edge_drops_are_forgotten_after_edge_memory_s_holes_are_not():
    """A curb line (ground does not resume: edge=True, seen on every scan while in view) is remembered
    only edge_memory_s (5 s) after last seen, even standing still (kept for ever, such points held a chair
    beside a curb in the obstacle reflex for minutes in the city evaluation); a hole seen in the same
    scan is kept."""
    ctl = ClassicalController(from_mapping(ControllerConf, {"mode": "manual", "path": "route"}))
    ctl.reset(LINE, Pose2D(0.0, 4.0, math.pi / 2), 0.0)
    curb = hole_scan(0.1, 0.0, 4.0, hole=(-100.0, 100.0, 0.6, 100.0, 0.12)).ranges_m  # street on the right
    hole = hole_scan(0.1, 0.0, 4.0).ranges_m
    both = np.where(np.abs(hole - FLAT) > 1e-9, hole, curb)
    first = LaserScan(0.1, ANGLES, both, GEOM.max_range_m)
    ctl.step(Frame(0.1, Odometry(0.1, 0.0, 0.0, 0.1), None, None, first))
    kinds = {o.edge for o in ctl.curb.negative}
    assert kinds == {True, False}
    seen = ctl.remembered_drops
    on_curb = seen[:, 0] > 0.55  # world +x = the chair's right
    assert on_curb.any() and (~on_curb).any()
    for k in range(2, 53):  # 5.1 s more, standing, flat scans
        t = round(0.1 * k, 9)
        scan = LaserScan(t, ANGLES, FLAT.copy(), GEOM.max_range_m)
        ctl.step(Frame(t, Odometry(t, 0.0, 0.0, 0.1), None, None, scan))
        if t <= 5.1 - 1e-9:
            assert len(ctl.remembered_drops) == len(seen), t
    np.testing.assert_array_equal(ctl.remembered_drops, seen[~on_curb])


def test_same_frames_same_commands_bit_for_bit():
    conf = from_mapping(ControllerConf, {"mode": "semi_autonomous"})

    def stick(t):
        return (0.7, -0.2) if 5.0 <= t < 7.0 else (0.0, 0.0)

    runs = [drive(conf, seed=7, steps=150, stick=stick)[2] for _ in range(2)]
    assert runs[0] == runs[1]


def test_gps_fix_is_fused_once_and_errors():
    ctl = ClassicalController()
    _, start = start_of(ctl)
    with pytest.raises(ControllerError):
        ctl.step(Frame(0.1, Odometry(0.1, 0.0, 0.0, 0.1), Joystick(0.1, 0.0, 0.0)))
    ctl.reset(ROUTE, start)
    calls = []
    orig = ctl.localization.localizer.update_gps
    ctl.localization.localizer.update_gps = lambda fix: calls.append(fix) or orig(fix)
    gps = GpsSimulator(gps_preset("gps18-waas"), ROUTE.frame, np.random.default_rng(0))
    fix = gps.sample(0.0, start.x_m, start.y_m)
    scan = LaserScan(0.0, ANGLES, FLAT.copy(), GEOM.max_range_m)
    for k in range(1, 6):  # the same fix is repeated in five frames
        t = k * DT
        ctl.step(Frame(t, Odometry(t, 0.0, 0.0, DT), Joystick(t, 0.0, 0.0), fix, scan))
    assert len(calls) == 1
    assert ctl.autonomy_command.source == "navigator"  # the first fix anchored the bias: no more waiting
    with pytest.raises(ConfigError):
        from_mapping(ControllerConf, {"mode": "auto"})
    with pytest.raises(ConfigError):
        from_mapping(ControllerConf, {"arbiter": {"deadbnd": 0.1}})


class _JumpyLocalizer:
    """A localizer double: exact unicycle prediction; each GPS fix pulls the estimate 0.1 m east (a GPS
    correction), the way the EKF's pose moved ~0.3 m in 3 s on city seed 16."""

    def __init__(self, pose):
        self.pose = pose

    def predict(self, odo):
        p, dth = self.pose, odo.omega_rad_s * odo.dt_s
        mid = p.theta_rad + 0.5 * dth
        d = odo.v_m_s * odo.dt_s
        self.pose = Pose2D(p.x_m + d * math.cos(mid), p.y_m + d * math.sin(mid), p.theta_rad + dth)

    def update_gps(self, fix):
        self.pose = Pose2D(self.pose.x_m + 0.1, self.pose.y_m, self.pose.theta_rad + 0.01)
        return True

    def gps_offset_m(self, fix):
        return None  # the Localizer interface: this double cannot say (no kidnapping detection)

    def estimate(self):
        return Estimate(0.0, self.pose, np.eye(3) * 0.01)


def test_a_gps_correction_does_not_move_a_remembered_hole_relative_to_the_chair():
    """City seed 16 regression: the hole is seen, then the chair creeps forward while GPS corrections pull
    the estimate 0.6 m east (and 0.06 rad) in 6 fixes; the hole's body-frame view (drop_hazards) must move
    only by the chair's own motion (it moved by the estimate's jumps when the drops were kept in the
    estimate's world frame), and remembered_drops (the estimate's world frame) is that view placed at the
    current estimate (rigid-motion oracle)."""
    conf = from_mapping(ControllerConf, {"mode": "manual", "path": "route"})
    ctl = ClassicalController(conf)
    ctl.reset(LINE, Pose2D(0.0, 4.0, math.pi / 2), 0.0)
    ctl.localization.localizer = _JumpyLocalizer(Pose2D(0.0, 4.0, math.pi / 2))
    hole = hole_scan(0.1, 0.0, 4.0)
    ctl.step(Frame(0.1, Odometry(0.1, 0.0, 0.0, 0.1), Joystick(0.1, 0.0, 0.0), None, hole))
    before = np.array([(h.x_m, h.y_m) for h in ctl.drop_hazards()])
    assert len(before) >= 3
    fixes = 0
    for k in range(2, 62):  # 6 s creeping at 0.1 m/s (0.6 m), a fix every second
        t = round(0.1 * k, 9)
        fix = GpsFix(t, utc_s=t, lat_deg=45.5, lon_deg=-73.6, quality=2) if k % 10 == 0 else None
        fixes += fix is not None
        ctl.step(
            Frame(
                t,
                Odometry(t, 0.1, 0.0, 0.1),
                Joystick(t, 0.0, 0.0),
                fix,
                LaserScan(t, ANGLES, FLAT.copy(), GEOM.max_range_m),
            )
        )
    assert fixes == 6
    pose = ctl.pose
    assert pose.x_m > 0.55 and abs(pose.theta_rad - (math.pi / 2 + 0.06)) < 1e-9  # the estimate jumped
    after = np.array([(h.x_m, h.y_m) for h in ctl.drop_hazards()])
    np.testing.assert_allclose(after, before - (0.6, 0.0), atol=1e-9)  # only the chair's 0.6 m forward
    c, s = math.cos(pose.theta_rad), math.sin(pose.theta_rad)
    world = np.column_stack(
        [pose.x_m + c * after[:, 0] - s * after[:, 1], pose.y_m + s * after[:, 0] + c * after[:, 1]]
    )
    np.testing.assert_allclose(ctl.remembered_drops, world, atol=1e-9)
    odo = ctl.odometry_pose  # the prediction steps alone: 0.6 m along +y from the start
    np.testing.assert_allclose((odo.x_m, odo.y_m, odo.theta_rad), (0.0, 4.6, math.pi / 2), atol=1e-9)


def test_reversing_into_a_remembered_hole_behind_is_refused_and_the_default_view_is_ahead_only(monkeypatch):
    """The hole is seen ahead, the chair turns in place (odometry 180°) and reverses toward it with full
    stick: the remembered points now behind the axle reach the arbiter (drop_hazards(ahead_only=False)),
    whose swept guard stops the chair before its rear reaches the hole; drop_hazards() (the observation's
    view, the default) still lists only the points ahead (none here)."""
    import classic.controller as controller

    given = []
    arbitrate = controller.arbitrate

    def spy(*args, **kwargs):
        given.append(kwargs["extra_hazards"])
        return arbitrate(*args, **kwargs)

    monkeypatch.setattr(controller, "arbitrate", spy)
    conf = from_mapping(ControllerConf, {"mode": "manual", "path": "route"})
    ctl = ClassicalController(conf)
    x, y, th = 0.0, 4.0, math.pi / 2
    ctl.reset(LINE, Pose2D(x, y, th), 0.0)

    def flat(t):
        return LaserScan(t, ANGLES, FLAT.copy(), GEOM.max_range_m)

    ctl.step(Frame(0.1, Odometry(0.1, 0.0, 0.0, 0.1), Joystick(0.1, 0.0, 0.0), None, hole_scan(0.1, x, y)))
    n, edge_y = len(ctl.remembered_drops), float(ctl.remembered_drops[:, 1].min())
    assert 6.0 <= edge_y <= 6.25  # the scan line lands inside the hole (its near edge at 6.0)
    for k in range(2, 12):  # 10 ticks at π rad/s: the odometry turns the chair to face -y
        t = round(0.1 * k, 9)
        ctl.step(Frame(t, Odometry(t, 0.0, math.pi, 0.1), Joystick(t, 0.0, 0.0), None, flat(t)))
    th = ctl.odometry_pose.theta_rad
    assert abs(math.cos(th)) < 1e-9 and math.sin(th) < 0.0
    assert ctl.drop_hazards() == ()  # the default (observation) view: ahead only
    behind = ctl.drop_hazards(ahead_only=False)
    assert len(behind) == n and all(h.x_m < -1.3 for h in behind)
    v, rows = 0.0, []
    for k in range(12, 312):  # 30 s of full reverse stick toward the hole (world +y)
        t = round(0.1 * k, 9)
        cmd = ctl.step(Frame(t, Odometry(t, v, 0.0, 0.1), Joystick(t, -1.0, 0.0), None, flat(t)))
        assert given[-1] == ctl.drop_hazards(ahead_only=False)
        v = cmd.v_m_s
        y -= v * 0.1  # heading -y: reversing moves +y
        rows.append((y, v))
    rear = conf.arbiter.rear_overhang_m
    far = max(r[0] for r in rows)
    assert far + rear <= edge_y  # the rear never reaches the remembered edge
    assert rows[0][1] < 0.0 and far + rear > edge_y - 0.5  # it did reverse up to the hole
    assert abs(rows[-1][1]) < 1e-9  # and is held there
