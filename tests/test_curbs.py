"""classic.perception.curbs against an analytic ray caster of a piecewise-planar sidewalk (test-only oracle).

The caster below works in the sidewalk frame (X along the sidewalk, Y left, Z up, sidewalk top at
Z = 0, edges the lines Y = right_y and Y = left_y); the chair stands at (0, lateral) with yaw / pitch /
roll about its axle centre. Ground truth for Den1/Den2 is where the scan plane, the sidewalk plane
and the edge's vertical plane meet, expressed in the chair's body frame.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from heightfield import cast_field, rotation

from classic.config import from_mapping
from classic.errors import ConfigError
from classic.perception.conf import CurbConf
from classic.perception.curb_margins import (
    CurbTracker,
    FrontalDropDetector,
    allowed_margin_m,
    frontal_view,
    margin_command,
)
from classic.perception.curbs import CurbDetector, CurbError, _median, _runs
from classic.perception.edge_kernel import _has_run
from classic.perception.ground_fit import GroundFit, _ground_from_line, _main_run, _tls_line
from classic.perception.scanner import ScannerGeometry
from classic.types import LaserScan

GEOM = ScannerGeometry()


@dataclasses.dataclass
class Sidewalk:
    right_y: float = -0.75
    left_y: float = 0.75
    right: str = "drop"  # drop / flush / wall
    left: str = "drop"
    drop_m: float = 0.10
    holes: tuple = ()  # (x0, x1, y0, y1, depth)
    poles: tuple = ()  # (x, y, radius)


def _pose(lateral, yaw, pitch, roll, geom=GEOM):
    R = rotation(yaw, pitch, roll)
    origin = np.array([0.0, lateral, 0.0])
    mount = origin + R @ np.array([geom.forward_m, 0.0, geom.height_m])
    return R, origin, mount


def cast(sw: Sidewalk, lateral=0.0, yaw=0.0, pitch=0.0, roll=0.0, geom=GEOM):
    """Exact first-hit ranges of the geometry's beams (inf for no hit)."""
    R, _, o = _pose(lateral, yaw, pitch, roll, geom)
    d = geom.directions_body(geom.angles_rad) @ R.T
    best = np.full(len(d), np.inf)

    def consider(t, ok):
        ok = ok & (t > 1e-9) & np.isfinite(t)
        best[ok] = np.minimum(best[ok], t[ok])

    with np.errstate(divide="ignore", invalid="ignore"):

        def horizontal(z0, region):
            t = (z0 - o[2]) / d[:, 2]
            p = o + t[:, None] * d
            consider(t, region(p[:, 0], p[:, 1]))

        def vertical_y(y0, zlo, zhi, xr=(-np.inf, np.inf)):
            t = (y0 - o[1]) / d[:, 1]
            p = o + t[:, None] * d
            consider(t, (p[:, 2] >= zlo) & (p[:, 2] <= zhi) & (p[:, 0] >= xr[0]) & (p[:, 0] <= xr[1]))

        def vertical_x(x0, zlo, zhi, yr):
            t = (x0 - o[0]) / d[:, 0]
            p = o + t[:, None] * d
            consider(t, (p[:, 2] >= zlo) & (p[:, 2] <= zhi) & (p[:, 1] >= yr[0]) & (p[:, 1] <= yr[1]))

        lo = sw.right_y if sw.right != "flush" else -np.inf
        hi = sw.left_y if sw.left != "flush" else np.inf

        def top(x, y):
            inside = (y >= lo) & (y <= hi)
            for x0, x1, y0, y1, _ in sw.holes:
                inside &= ~((x > x0) & (x < x1) & (y > y0) & (y < y1))
            return inside

        horizontal(0.0, top)
        if sw.right == "drop":
            horizontal(-sw.drop_m, lambda x, y: y < sw.right_y)
            vertical_y(sw.right_y, -sw.drop_m, 0.0)
        if sw.left == "drop":
            horizontal(-sw.drop_m, lambda x, y: y > sw.left_y)
            vertical_y(sw.left_y, -sw.drop_m, 0.0)
        if sw.right == "wall":
            vertical_y(sw.right_y, 0.0, 10.0)
        if sw.left == "wall":
            vertical_y(sw.left_y, 0.0, 10.0)
        for x0, x1, y0, y1, depth in sw.holes:
            box = (x0, x1, y0, y1)
            horizontal(-depth, lambda x, y, a=box: (x > a[0]) & (x < a[1]) & (y > a[2]) & (y < a[3]))
            vertical_x(x0, -depth, 0.0, (y0, y1))
            vertical_x(x1, -depth, 0.0, (y0, y1))
            vertical_y(y0, -depth, 0.0, (x0, x1))
            vertical_y(y1, -depth, 0.0, (x0, x1))
        for px, py, rad in sw.poles:
            a = d[:, 0] ** 2 + d[:, 1] ** 2
            b = 2 * (d[:, 0] * (o[0] - px) + d[:, 1] * (o[1] - py))
            c = (o[0] - px) ** 2 + (o[1] - py) ** 2 - rad**2
            disc = b * b - 4 * a * c
            t = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
            consider(t, (disc >= 0) & (o[2] + t * d[:, 2] >= 0.0))
    return best


def scan_of(ranges, rng=None, noise=0.0, geom=GEOM, t_s=0.0):
    r = ranges.copy()
    if noise:
        r = r + rng.normal(0.0, noise, size=r.shape)
    r = np.where(np.isfinite(r) & (r < geom.max_range_m), r, geom.max_range_m)
    return LaserScan(t_s, geom.angles_rad, r, geom.max_range_m)


def true_edge_y(edge_y, lateral=0.0, yaw=0.0, pitch=0.0, roll=0.0, geom=GEOM):
    """Body-frame y where the scan plane, the sidewalk plane Z = 0 and the plane Y = edge_y meet."""
    R, origin, mount = _pose(lateral, yaw, pitch, roll, geom)
    a = geom.tilt_rad
    e_u = R @ np.array([math.cos(a), 0.0, -math.sin(a)])
    e_v = R @ np.array([0.0, 1.0, 0.0])
    n = np.cross(e_u, e_v)
    A = np.array([n, [0, 0, 1.0], [0, 1.0, 0]])
    p = np.linalg.solve(A, [n @ mount, 0.0, edge_y])
    return float((R.T @ (p - origin))[1])


def detect(sw, conf=None, **pose):
    rng = pose.pop("rng", None)
    noise = pose.pop("noise", 0.0)
    return CurbDetector(GEOM, conf).detect(scan_of(cast(sw, **pose), rng, noise))


# --- geometry -------------------------------------------------------------------------------------


def test_geometry_reproduces_the_thesis_figures_and_the_simulated_laser():
    ang = np.radians([89.0, 90.0, 60.0, 30.0])
    assert GEOM.reference_range_m == pytest.approx(1.80)
    np.testing.assert_allclose(GEOM.expected_range_flat(np.radians(90.0)), 1.80)
    np.testing.assert_allclose(GEOM.expected_range_flat(np.radians(90.0), 0.10), 2.20)  # §C.2.6
    np.testing.assert_allclose(GEOM.range_jump_for_drop(np.radians(90.0), 0.10), 0.40)
    pts = GEOM.points_body(ang, GEOM.expected_range_flat(ang))
    np.testing.assert_allclose(pts[:, 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(pts[:, 1], GEOM.ground_lateral_m(ang), atol=1e-12)
    np.testing.assert_allclose(pts[:, 0], GEOM.forward_m + GEOM.height_m / math.tan(GEOM.tilt_rad))
    from wheelenv.sensors import laser

    lc = laser.LaserConf()
    la = laser.beam_angles(lc)
    np.testing.assert_allclose(la, GEOM.angles_rad)
    np.testing.assert_allclose(laser.beam_directions_body(lc, la), GEOM.directions_body(la))
    flat = np.minimum(GEOM.expected_range_flat(la, 0.1), lc.max_range_m)
    np.testing.assert_allclose(laser.expected_range_flat(lc, la, 0.1), flat)


def test_ten_cm_drop_is_the_analytic_range_jump():
    obs = detect(Sidewalk(right_y=-0.6, left_y=0.9))
    truth = cast(Sidewalk(right_y=-0.6, left_y=0.9))
    road = GEOM.expected_range_flat(GEOM.angles_rad, 0.10)
    on_road = np.isclose(truth, road) & (truth < GEOM.max_range_m)
    assert on_road.sum() > 40
    # §C.2.3: every beam beyond the edge reads R + ΔR with ΔR = Δz / (sin α sin φ)
    jump = truth - GEOM.expected_range_flat(GEOM.angles_rad)
    np.testing.assert_allclose(jump[on_road], GEOM.range_jump_for_drop(GEOM.angles_rad[on_road], 0.10))
    np.testing.assert_allclose(obs.heights_m[on_road], -0.10, atol=1e-9)
    right = [o for o in obs.negative if o.last_beam < 90]
    assert len(right) == 1 and right[0].edge
    o = right[0]
    in_run = on_road & (np.arange(181) >= o.first_beam) & (np.arange(181) <= o.last_beam)
    assert in_run.sum() == on_road[:90].sum()
    assert o.range_jump_m == pytest.approx(jump[in_run].max(), abs=1e-9)
    assert o.height_m == pytest.approx(-0.10, abs=1e-9)
    assert obs.den1.drop_m == pytest.approx(0.10, abs=1e-6)


# --- edges ----------------------------------------------------------------------------------------


def _random_sidewalk(rng):
    width = rng.uniform(1.2, 3.0)
    free = width - 2 * (GEOM.half_width_m + 0.05)
    c = rng.uniform(-free / 2, free / 2)  # the chair's offset from the centreline
    sw = Sidewalk(right_y=-width / 2, left_y=width / 2, drop_m=rng.uniform(0.05, 0.25))
    pose = dict(
        lateral=c,
        yaw=math.radians(rng.uniform(-8, 8)),
        pitch=math.radians(rng.uniform(-2, 2)),
        roll=math.radians(rng.uniform(-3, 3)),
    )
    return sw, pose


def _edge_errors(rng, noise, n):
    errs, missed = [], 0
    for _ in range(n):
        sw, pose = _random_sidewalk(rng)
        obs = detect(sw, rng=rng, noise=noise, **pose)
        for den, y_edge, sign in ((obs.den1, sw.right_y, -1), (obs.den2, sw.left_y, 1)):
            y_true = true_edge_y(y_edge, **pose)
            phi = 90.0 + math.degrees(math.atan2(y_true, GEOM.reference_range_m))
            # Den1 is searched over 0-90°, Den2 at least over the ROI; beyond 35-145° the ground
            # points of neighbouring beams lie > 10 cm apart, so the edge is only known to +-5 cm there
            must = phi >= 20.0 if sign < 0 else phi <= 120.0
            if den.source == "measured" and 35.0 <= phi <= 145.0:
                errs.append(den.y_m - y_true)
            elif den.source != "measured" and must:
                missed += 1
    return np.abs(np.array(errs)), missed


def test_den_edges_within_5_cm_at_zero_noise():
    errs, missed = _edge_errors(np.random.default_rng(1), 0.0, 120)
    assert missed == 0 and len(errs) > 150
    assert errs.max() <= 0.05


def test_den_edges_p95_within_5_cm_with_1_cm_noise():
    errs, missed = _edge_errors(np.random.default_rng(2), 0.01, 150)
    assert missed == 0 and len(errs) > 200
    assert np.percentile(errs, 95) <= 0.05


def test_margins_equal_the_geometric_margins():
    for c in (-0.2, 0.0, 0.3):
        sw = Sidewalk(right_y=-0.8, left_y=0.9)
        obs = detect(sw, lateral=c)
        assert obs.scenario == 1
        assert obs.mrdd_m == pytest.approx(-obs.den1.y_m - GEOM.half_width_m)
        assert obs.mrdg_m == pytest.approx(obs.den2.y_m - GEOM.half_width_m)
        assert obs.mrdd_m == pytest.approx((c - sw.right_y) - GEOM.half_width_m, abs=0.025)
        assert obs.mrdg_m == pytest.approx((sw.left_y - c) - GEOM.half_width_m, abs=0.025)


# --- false alarms, obstacles ---------------------------------------------------------------------


def test_no_false_alarm_on_flat_ground_with_noise_and_tilt():
    rng = np.random.default_rng(3)
    flat = Sidewalk(right="flush", left="flush")
    for _ in range(150):
        pose = dict(
            pitch=math.radians(rng.uniform(-3, 3)), roll=math.radians(rng.uniform(-4, 4)), yaw=rng.uniform(-1, 1)
        )
        obs = detect(flat, rng=rng, noise=0.02, **pose)
        assert obs.negative == () and obs.positive == ()
        assert obs.scenario == 4 and obs.nearest_ahead_m is None
        assert obs.ground.source == "fit"
        # the ground line in the scan plane is observable: u cos ψ + v sin ψ = D
        R, _, mount = _pose(0.0, **pose)
        n = R.T @ np.array([0.0, 0.0, 1.0])
        a, b = -(n @ [math.cos(GEOM.tilt_rad), 0, -math.sin(GEOM.tilt_rad)]), -n[1]
        assert obs.ground.psi_rad == pytest.approx(math.atan2(b, a), abs=0.005)
        assert obs.ground.dist_m == pytest.approx(mount[2] / math.hypot(a, b), abs=0.005)
        # the attitude assumes the mount stays 0.45 m up (rotating about the axle moves it ~2 cm)
        assert obs.ground.pitch_rad == pytest.approx(pose["pitch"], abs=math.radians(1.0))
        assert obs.ground.roll_rad == pytest.approx(pose["roll"], abs=math.radians(0.5))


def test_pole_is_a_positive_obstacle_and_hole_a_negative_one():
    x_line = GEOM.forward_m + GEOM.reference_range_m * math.cos(GEOM.tilt_rad)
    # a pole 0.4 m inside the ground line: the beams meet it ~0.4 tan α = 10 cm up
    sw = Sidewalk(
        right_y=-1.0,
        left_y=1.0,
        poles=((x_line - 0.4, 0.3, 0.08),),
        holes=((x_line - 0.3, x_line + 0.5, -0.6, -0.3, 0.08),),
    )
    obs = detect(sw)
    truth = cast(sw)
    assert obs.scenario == 1
    pole = [o for o in obs.positive if not o.edge]
    assert len(pole) == 1
    p = pole[0]
    idx = np.arange(p.first_beam, p.last_beam + 1)
    # §C.2.4: a jump down against the ground ranges, and the hit is the pole's near face
    assert np.all(truth[idx] < GEOM.expected_range_flat(GEOM.angles_rad[idx]))
    assert math.hypot(p.x_m - (x_line - 0.4), p.y_m - 0.3) == pytest.approx(0.08, abs=1e-6)
    assert p.height_m == pytest.approx(0.4 * math.tan(GEOM.tilt_rad), abs=0.03)
    assert np.abs(obs.heights_m[np.isfinite(obs.heights_m)]).min() < 1e-9  # ground fit unbiased
    assert obs.nearest_ahead_m == pytest.approx(x_line - 0.4 - 0.08, abs=0.005)  # the pole's front
    hole = [o for o in obs.negative if not o.edge]
    assert len(hole) == 1
    assert -0.6 - 0.04 <= hole[0].lateral_min_m <= hole[0].lateral_max_m <= -0.3 + 0.04
    assert hole[0].height_m == pytest.approx(-0.08, abs=1e-6)
    assert obs.den1.y_m == pytest.approx(-1.0, abs=0.03) and obs.den2.y_m == pytest.approx(1.0, abs=0.03)


@pytest.mark.parametrize("side", [-1, 1])
def test_an_edge_seen_at_an_angle_says_which_side_its_drop_lies_on(side):
    """A curb 0.3 m to the side at the axle, closing in at 10° (a chair heading obliquely toward it): on
    the scan line the edge lies just across the chair's axis, on the safe side, and the centre of the
    drop's extent far out on the street. ``drop_side`` is the side of the walk that ended on it, the side
    its lower level lies on; a hole or a pole has none."""
    t = math.tan(math.radians(10.0))
    zf = lambda X, Y: np.where(side * Y > 0.3 - X * t, -0.12, 0.0)  # noqa: E731
    r = cast_field(zf, 0.0)
    obs = CurbDetector(GEOM).detect(scan_of(r))
    (edge,) = obs.negative
    assert edge.edge and edge.drop_side == side
    inner = edge.lateral_max_m if side < 0 else edge.lateral_min_m  # the boundary nearest the axis
    assert -side * inner > 0.0  # across the axis, on the side of the sidewalk
    assert inner == pytest.approx(-side * (2.19 * t - 0.3), abs=0.05)
    sw = Sidewalk(right_y=-1.0, left_y=1.0, poles=((1.8, 0.3, 0.08),), holes=((1.9, 2.7, -0.6, -0.3, 0.08),))
    obs = detect(sw)
    assert all(o.drop_side == 0 for o in (*obs.positive, *obs.negative) if not o.edge)
    assert {o.drop_side for o in obs.negative if o.edge} == {-1, 1}


# --- scenarios and tracker -------------------------------------------------------------------------


@pytest.mark.parametrize("absent", ["flush", "wall"])
def test_four_scenarios(absent):
    y_def1 = abs(float(GEOM.ground_lateral_m(math.radians(65.0))))
    y_def2 = float(GEOM.ground_lateral_m(math.radians(120.0)))
    for scenario, (right, left) in {
        1: ("drop", "drop"),
        2: ("drop", absent),
        3: (absent, "drop"),
        4: (absent, absent),
    }.items():
        sw = Sidewalk(right_y=-0.7, left_y=0.8, right=right, left=left)
        obs = detect(sw, rng=np.random.default_rng(scenario), noise=0.01)
        assert obs.scenario == scenario
        assert (obs.den1.source == "measured") == (right == "drop")
        assert (obs.den2.source == "measured") == (left == "drop")
        if right != "drop":
            assert obs.den1.source == ("provisional" if left == "drop" else "estimated")
            # §B.4 default (65°), but never beyond the wall the scan saw
            expect = 0.7 if absent == "wall" else y_def1
            assert obs.den1.y_m == pytest.approx(-expect, abs=0.03)
        if left != "drop":
            assert obs.den2.source == "estimated"
            assert obs.den2.y_m == pytest.approx(0.8 if absent == "wall" else y_def2, abs=0.03)


def test_den2_search_extends_30_degrees_past_den1():
    # chair hugging the right curb of a wide sidewalk: Den2 lies outside the ROI but within the
    # mirror of Den1's angle + 30°, so it is measured (scenario 1); a farther one is not.
    obs = detect(Sidewalk(right_y=-0.45, left_y=1.6))
    phi1 = math.degrees(GEOM.angles_rad[obs.den1.beam])
    assert obs.scenario == 1 and not obs.den2.in_roi and obs.den2.beam <= 180 - phi1 + 30
    far = detect(Sidewalk(right_y=-0.45, left_y=2.6))
    assert far.scenario == 2 and far.den2.source == "estimated"
    assert any(o.edge and o.first_beam > 90 for o in far.negative)  # still seen as a drop


def test_tracker_carries_width_and_decays_to_the_default():
    conf = CurbConf()
    det, tr = CurbDetector(GEOM, conf), CurbTracker(GEOM, conf)
    both = Sidewalk(right_y=-0.7, left_y=0.9)
    o1 = tr.update(det.detect(scan_of(cast(both), t_s=0.0)))
    assert o1.scenario == 1 and tr.width_m == pytest.approx(1.6, abs=0.04)
    width = tr.width_m
    # scenario 3 (right curb becomes flush): Den1 = Den2 - width
    s3 = det.detect(scan_of(cast(dataclasses.replace(both, right="flush"), lateral=0.1), t_s=1.0))
    o3 = tr.update(s3)
    assert o3.scenario == 3 and o3.den1.source == "provisional"
    assert o3.den1.y_m == pytest.approx(s3.den2.y_m - width)
    assert o3.mrdd_m == pytest.approx(-o3.den1.y_m - GEOM.half_width_m)
    # scenario 2 likewise: Den2 = Den1 + width
    o2 = tr.update(det.detect(scan_of(cast(dataclasses.replace(both, left="flush")), t_s=2.0)))
    assert o2.scenario == 2 and o2.den2.y_m == pytest.approx(o2.den1.y_m + width)
    # width expired, neither edge: carried values relax to the §B.4 defaults with tau
    t = 2.0 + conf.width_hold_s + 1.0
    flat = Sidewalk(right="flush", left="flush")
    o4 = tr.update(det.detect(scan_of(cast(flat), t_s=t)))
    y_def1 = -abs(float(GEOM.ground_lateral_m(math.radians(conf.den1_default_deg))))
    w = math.exp(-(t - 2.0) / conf.carry_tau_s)
    assert o4.scenario == 4
    assert o4.den1.y_m == pytest.approx(y_def1 + (o2.den1.y_m - y_def1) * w)
    # never beyond what the scan saw: a wall nearer than the carried value bounds it
    wall = tr.update(det.detect(scan_of(cast(dataclasses.replace(flat, left="wall", left_y=0.5)), t_s=t)))
    assert wall.den2.y_m == pytest.approx(0.5, abs=0.03)


# --- frontal drops (FrontalDropDetector) ------------------------------------------------------------


def drive_frontal(zf, xs, pitch_of=lambda x: 0.0, yaws=None, noise=0.0, seed=0):
    """Scans along a drive (axle at X = xs, Y = 0, on the field), fed to the detector like the controller."""
    det, fd, rng = CurbDetector(GEOM), FrontalDropDetector(GEOM), np.random.default_rng(seed)
    yaws = np.zeros(len(xs)) if yaws is None else yaws
    out = []
    for k, (x, yaw) in enumerate(zip(xs, yaws, strict=True)):
        r = cast_field(zf, x, yaw=yaw, pitch=pitch_of(x), z0=float(zf(np.array(x), np.array(0.0))))
        obs = det.detect(scan_of(r, rng, noise, t_s=0.1 * k))
        travel = 0.0 if k == 0 else x - xs[k - 1]
        out.append((obs, fd.update(obs.ground, travel, 0.0 if k == 0 else yaw - yaws[k - 1], travel)))
    return out


def test_frontal_drop_at_an_outer_corner_is_flagged_and_cleared_by_turning_away():
    # the thesis square's outer corner: sidewalk 1.8 m wide along +X turning right (-Y) at X = 5;
    # the street (12 cm down) lies beyond Y = 0.9 (left) and X = 5.9 (ahead)
    zf = lambda X, Y: np.where((Y > 0.9) | (X > 5.9), -0.12, 0.0)  # noqa: E731
    look = FrontalDropDetector(GEOM).look_ahead_m
    assert look == pytest.approx(GEOM.forward_m + 1.80 * math.cos(GEOM.tilt_rad))
    xs = np.arange(2.0, 4.2, 0.08)  # 0.8 m/s, 10 Hz
    run = drive_frontal(zf, xs)
    first = next(k for k, (_, f) in enumerate(run) if f.active)
    # flagged on the first scan whose line lies beyond the edge; the single scan only sees "pitch"
    assert xs[first - 1] + look < 5.9 <= xs[first] + look + 0.01
    obs, f = run[first]
    assert obs.ground.offset_m == pytest.approx(-0.12, abs=0.02) and not obs.negative
    assert f.drop_m == pytest.approx(0.12, abs=0.02)
    assert 5.9 - xs[first] <= f.distance_m <= look  # an upper bound of the true distance
    assert f.distance_m - (5.9 - xs[first]) < 0.1
    assert all(f.active for _, f in run[first:])  # the line stays beyond the edge
    # driven on, the bound shrinks with the travel (the edge comes closer)
    assert run[-1][1].distance_m == pytest.approx(look - (xs[-1] - xs[first]))
    # the scan of a frontal drop: no chair-level "obstacle", edges unknown
    view = frontal_view(obs, f, CurbConf())
    assert not view.positive and view.mrdd_m is None and view.mrdg_m is None
    assert view.nearest_ahead_m == pytest.approx(f.distance_m)
    # standing at the corner and turning right in place: the line sweeps back onto the sidewalk
    yaws = np.linspace(0.0, -math.pi / 2, 16)
    turn = drive_frontal(zf, np.full(16, 5.0), yaws=yaws)
    assert turn[0][1].active and not turn[-1][1].active


@pytest.mark.parametrize("direction", ["down", "up"])
def test_curb_cut_ramp_and_noise_do_not_false_alarm(direction):
    # a 1:12 curb-cut ramp (12 cm over 1.44 m) across the path at X = 5; the chair pitches with the slope
    # under its axle (abruptly: harsher than the real castor-then-wheels transition)
    sign = -1.0 if direction == "down" else 1.0
    base = 0.0 if direction == "down" else -0.12
    zf = lambda X, Y: base + sign * np.clip((X - 5.0) / 12.0, 0.0, 0.12) + 0.0 * Y  # noqa: E731
    pitch = lambda x: -sign * math.atan(1 / 12) if 5.0 < x < 6.44 else 0.0  # noqa: E731
    run = drive_frontal(zf, np.arange(1.0, 9.0, 0.08), pitch_of=pitch, noise=0.005)
    offsets = np.array([o.ground.offset_m for o, _ in run])
    assert np.ptp(offsets) > 0.04  # the ramp does move the fitted ground
    assert not any(f.active for _, f in run)


def test_frontal_drop_rule_on_synthetic_offsets():
    def g(z):
        return GroundFit(0.0, 1.8, 0.0, 0.0, 0.45, z, 100, 0.01, "fit")

    conf = CurbConf()
    fd = FrontalDropDetector(GEOM, conf)
    # a 1:10 slope seen at 0.1 m per scan: 0.035 m per 0.35 m window, never a step
    assert not any(fd.update(g(-0.01 * k), 0.1, 0.0, 0.1).active for k in range(20))
    fd.reset()
    # up then an abrupt return to the level (the chair pitching at a ramp's foot): not a drop
    assert not any(fd.update(g(z), 0.1, 0.0, 0.1).active for z in (0.0, 0.05, 0.1, 0.14, 0.0, 0.0))
    # a step down within the window: a drop; turning in place moves the scan line too
    assert fd.update(g(-0.1), 0.0, 0.1, 0.0).active
    assert fd.update(g(-0.11), 0.3, 0.0, 0.3).distance_m == pytest.approx(fd.look_ahead_m - 0.3)
    assert not fd.update(g(-0.02), 0.1, 0.0, 0.1).active
    with pytest.raises(ValueError):
        fd.update(g(0.0), math.nan, 0.0, 0.0)


def test_a_frontal_drop_hold_survives_the_wheels_jitter_of_a_chair_held_still():
    """Held 0.8 m from a corner's curb, the wheels jitter ± 1 cm a scan and the fitted offset wavers by
    2 cm. Counted as path length the jitter carried the wheels onto the level change the scan line had
    seen (2.19 m back) and the waver read as a steep ramp's continuous ground: the hold cleared, with
    the chair still 0.8 m short of the edge. Counted as signed advance the wheels stay put."""

    def g(z):
        return GroundFit(0.0, 1.8, 0.0, 0.0, 0.45, z, 100, 0.01, "fit")

    def held(signed: bool) -> int:
        """Scans the hold lasts (of 400)."""
        fd = FrontalDropDetector(GEOM, CurbConf())
        for _ in range(40):  # 4 m of level sidewalk at 0.1 m a scan
            fd.update(g(0.0), 0.1, 0.0, 0.1)
        fd.update(g(-0.15), 0.1, 0.0, 0.1)
        for _ in range(14):  # on toward it, the drop under the scan line, to 0.8 m short of the edge
            assert fd.update(g(-0.15), 0.1, 0.0, 0.1).active
        for k in range(400):
            jitter = 0.01 if k % 2 else -0.01
            if not fd.update(g(-0.128 if k % 2 else -0.148), 0.01, 0.0, jitter if signed else 0.01).active:
                return k
        return 400

    assert held(signed=True) == 400
    assert held(signed=False) < 400  # the path-length reading of the same scans lets the chair go


# --- margin command, config, errors ----------------------------------------------------------------


def test_margin_command_turns_away_from_the_violated_margin():
    conf = CurbConf()
    sw = Sidewalk(right_y=-0.6, left_y=0.6)  # 1.2 m: allowed margin 0.4 x 0.25 m = 10 cm
    centred = detect(sw)
    assert allowed_margin_m(centred, conf) == pytest.approx(0.10, abs=0.01)
    assert margin_command(centred, conf).direction == "straight"
    near_right = detect(sw, lateral=-0.2)  # MRDD ~5 cm
    d = margin_command(near_right, conf)
    lim = allowed_margin_m(near_right, conf)
    assert d.direction == "left" and d.limit_m == lim
    assert d.omega_rad_s == pytest.approx(conf.omega_gain_rad_s_per_m * (lim - near_right.mrdd_m))
    near_left = detect(sw, lateral=0.2)
    assert margin_command(near_left, conf).direction == "right"
    assert margin_command(near_left, conf).omega_rad_s < 0
    squeezed = dataclasses.replace(centred, mrdd_m=-0.5, mrdg_m=0.5)
    assert margin_command(squeezed, conf).omega_rad_s == conf.omega_max_rad_s


def test_config_and_bad_input():
    conf = from_mapping(CurbConf, {"drop_threshold_m": 0.05, "roi_deg": [55, 125]})
    assert conf.roi_deg == (55.0, 125.0)
    with pytest.raises(ConfigError):
        from_mapping(CurbConf, {"drop_treshold_m": 0.05})
    with pytest.raises(ConfigError):
        from_mapping(CurbConf, {"ground_tolerance_m": 0.05})
    with pytest.raises(ConfigError):
        from_mapping(ScannerGeometry, {"tilt_rad": 2.0})
    det = CurbDetector()
    with pytest.raises(CurbError):
        det.detect(LaserScan(0.0, GEOM.angles_rad[::-1].copy(), np.ones(181), 8.0))
    with pytest.raises(CurbError):
        det.detect(LaserScan(0.0, GEOM.angles_rad, -np.ones(181), 8.0))
    with pytest.raises(ConfigError):
        from_mapping(CurbConf, {"fit_stride": 0})


# --- the fast paths against their reference forms ---------------------------------------------------


def _scene(rng):
    """A random sidewalk with holes, poles, walls, flush sides, noise and tilt (the bench's variety)."""
    sw, pose = _random_sidewalk(rng)
    x_line = GEOM.forward_m + GEOM.reference_range_m * math.cos(GEOM.tilt_rad)
    if rng.random() < 0.5:
        y0 = rng.uniform(-0.5, 0.1)
        sw.holes = ((x_line - 0.3, x_line + 0.5, y0, y0 + rng.uniform(0.2, 0.4), rng.uniform(0.05, 0.15)),)
    if rng.random() < 0.5:
        sw.poles = ((x_line - rng.uniform(0.1, 0.6), rng.uniform(-0.5, 0.5), 0.08),)
    if rng.random() < 0.3:
        sw.right = str(rng.choice(["flush", "wall"]))
    if rng.random() < 0.3:
        sw.left = str(rng.choice(["flush", "wall"]))
    return scan_of(cast(sw, **pose), rng, rng.uniform(0.0, 0.02))


def _decisions(obs):
    return (
        obs.scenario,
        obs.den1.source,
        obs.den2.source,
        obs.den1.beam,
        obs.den2.beam,
        [(o.kind, o.first_beam, o.last_beam, o.edge) for o in obs.negative + obs.positive],
    )


def test_coarse_to_fine_ground_search_finds_the_exhaustive_optimum():
    # fit_stride 1 scores every candidate pair (the oracle); the default scores ~1/6 of them
    rng = np.random.default_rng(11)
    full, fast = CurbDetector(GEOM, CurbConf(fit_stride=1)), CurbDetector(GEOM)
    assert fast.conf.fit_stride > 1
    for _ in range(60):
        scan = _scene(rng)
        a, b = full.detect(scan), fast.detect(scan)
        assert a.ground.source == b.ground.source == "fit"
        assert b.ground.psi_rad == pytest.approx(a.ground.psi_rad, abs=1e-6)
        assert b.ground.dist_m == pytest.approx(a.ground.dist_m, abs=1e-6)
        assert _decisions(b) == _decisions(a)
        np.testing.assert_allclose(b.heights_m, a.heights_m, atol=1e-6)


def test_ground_from_line_is_the_trigonometric_fixed_point():
    geom = ScannerGeometry(height_m=0.5, tilt_rad=math.radians(12.0), forward_m=0.3)
    rng = np.random.default_rng(5)
    psi = rng.uniform(-0.15, 0.15, 50)
    dist = geom.reference_range_m * rng.uniform(0.85, 1.15, 50)
    a = geom.tilt_rad
    H = np.full(50, geom.height_m)
    for _ in range(4):  # the map H <- h cos(pitch) cos(roll) - forward sin(pitch), as written
        k = np.clip(H / dist, -1.0, 1.0)
        b = np.sqrt(1.0 - k * k)
        cu, sv = -k * np.cos(psi), -k * np.sin(psi)
        nx, nz = cu * math.cos(a) + b * math.sin(a), -cu * math.sin(a) + b * math.cos(a)
        pitch, roll = -np.arctan2(nx, nz), np.arctan2(sv, nz)
        H = geom.height_m * np.cos(pitch) * np.cos(roll) - geom.forward_m * np.sin(pitch)
    got = _ground_from_line(psi, dist, geom)
    for g, want in zip(got, (pitch, roll, H), strict=True):
        np.testing.assert_allclose(g, want, rtol=0, atol=1e-12)
    one = np.array([geom.line_attitude_float(float(p), float(d)) for p, d in zip(psi, dist, strict=True)])
    np.testing.assert_allclose(one, np.stack(got, axis=1), rtol=0, atol=1e-12)


def test_tls_line_matches_the_svd_solution():
    rng = np.random.default_rng(6)
    for _ in range(50):
        psi, d = rng.uniform(-0.5, 0.5), rng.uniform(0.5, 3.0)
        t = rng.uniform(-2, 2, 30)
        P = np.stack([d * math.cos(psi) - t * math.sin(psi), d * math.sin(psi) + t * math.cos(psi)], 1)
        P += rng.normal(0.0, 0.01, P.shape)
        c = P.mean(axis=0)
        n = np.linalg.svd(P - c)[2][-1]
        n = n if n @ c >= 0 else -n
        got = _tls_line(P)
        assert got[0] == pytest.approx(math.atan2(n[1], n[0]), abs=1e-9)
        assert got[1] == pytest.approx(float(n @ c), abs=1e-9)
        assert got[0] == pytest.approx(psi, abs=0.02) and got[1] == pytest.approx(d, abs=0.02)


def test_run_helpers_match_plain_python():
    rng = np.random.default_rng(8)
    for _ in range(300):
        mask = rng.random(int(rng.integers(0, 40))) < rng.uniform(0.2, 0.9)
        runs, pos = [], 0
        for val, grp in itertools.groupby(mask.tolist()):
            n = len(list(grp))
            if val:
                runs.append((pos, pos + n - 1))
            pos += n
        assert _runs(mask) == runs
        longest = max((b - a + 1 for a, b in runs), default=0)
        for length in (1, 2, 3, 5):
            assert _has_run(mask, length) == (longest >= length)
        # _main_run: runs <= 3 apart merge; the first merged group with the most True beams is kept
        keep = np.zeros_like(mask)
        if runs:
            groups = [list(runs[0])]
            for a, b in runs[1:]:
                if a - groups[-1][1] <= 3:
                    groups[-1][1] = b
                else:
                    groups.append([a, b])
            a, b = max(groups, key=lambda ab: mask[ab[0] : ab[1] + 1].sum())
            keep[a : b + 1] = mask[a : b + 1]
        np.testing.assert_array_equal(_main_run(mask), keep)
        if len(mask):
            x = rng.normal(size=len(mask))
            assert _median(x) == np.median(x)


def test_beam_cache_follows_the_scan_angles():
    fine = ScannerGeometry(resolution_rad=math.radians(0.5), num_beams=361)
    sw = Sidewalk(right_y=-0.7, left_y=0.9, poles=((2.0, 0.2, 0.08),))
    scans = [
        scan_of(cast(sw, geom=GEOM)),
        LaserScan(0.0, fine.angles_rad, np.minimum(cast(sw, geom=fine), fine.max_range_m), fine.max_range_m),
    ]
    shared = CurbDetector(GEOM)
    for scan in scans + scans[::-1]:
        got, want = shared.detect(scan), CurbDetector(GEOM).detect(scan)
        assert _decisions(got) == _decisions(want) and len(got.heights_m) == len(scan.angles_rad)
        np.testing.assert_array_equal(got.heights_m, want.heights_m)
    assert shared.detect(scans[1]).den1.beam > 90  # the 0.5° scan's indices, not the 1° ones
    with pytest.raises(CurbError):  # a cached valid scan does not excuse a bad one of the same length
        shared.detect(LaserScan(0.0, GEOM.angles_rad[::-1].copy(), np.ones(181), 8.0))
