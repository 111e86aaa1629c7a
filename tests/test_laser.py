"""The tilted laser (App. C) against the analytical geometry of §C.2.3-C.2.6, in plain pybullet scenes."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from classic.config import from_mapping
from classic.errors import ConfigError
from classic.types import Pose2D
from wheelenv.sensors.laser import (
    LaserConf,
    TiltedLaser,
    beam_angles,
    expected_range_flat,
    ground_line_distance_m,
    mount_position,
    tilt_for_reference_range,
)

EXACT = LaserConf(range_noise_std_m=0.0, range_resolution_m=0.0)
TOL = 2e-3  # Bullet's convex ray cast is accurate to well under a millimetre on boxes and planes


@pytest.fixture()
def client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


def plane(cid: int, z: float = 0.0) -> int:
    shape = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
    return p.createMultiBody(0, shape, basePosition=[0, 0, z], physicsClientId=cid)


def box(cid: int, lo, hi) -> int:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=((hi - lo) / 2).tolist(), physicsClientId=cid)
    return p.createMultiBody(0, shape, basePosition=((hi + lo) / 2).tolist(), physicsClientId=cid)


def pole(cid: int, x: float, y: float, radius: float = 0.1, height: float = 2.0) -> int:
    shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=radius, height=height, physicsClientId=cid)
    return p.createMultiBody(0, shape, basePosition=[x, y, height / 2], physicsClientId=cid)


def laser(cid: int, conf: LaserConf = EXACT, seed: int = 0) -> TiltedLaser:
    return TiltedLaser(cid, conf, np.random.default_rng(seed))


def test_defaults_reproduce_thesis_reference_ray_and_jump():
    conf = LaserConf()
    assert conf.num_beams == 181
    central = beam_angles(conf)[90:91]
    assert expected_range_flat(conf, central)[0] == pytest.approx(1.80, abs=1e-12)  # §C.2.6 R = 180 cm
    assert expected_range_flat(conf, central, drop_m=0.10)[0] == pytest.approx(2.20, abs=1e-12)  # R + ΔR
    assert math.degrees(conf.tilt_rad) == pytest.approx(14.4775, abs=1e-3)
    assert ground_line_distance_m(conf) == pytest.approx(math.sqrt(1.8**2 - 0.45**2))
    assert tilt_for_reference_range(0.45) == pytest.approx(conf.tilt_rad)
    with pytest.raises(ConfigError):
        tilt_for_reference_range(2.0)


def test_beam_count_angles_and_directions():
    angles = beam_angles(LaserConf())
    assert len(angles) == 181
    assert np.allclose(np.degrees(angles), np.arange(181.0))
    las = TiltedLaser(0, LaserConf(), np.random.default_rng(0))  # geometry only, no client needed
    d0 = las.world_directions(0.0)
    assert np.allclose(d0[0], [0, -1, 0], atol=1e-12)  # beam 0: the chair's right, horizontal
    assert np.allclose(d0[180], [0, 1, 0], atol=1e-12)  # beam 180: left
    a = LaserConf().tilt_rad
    assert np.allclose(d0[90], [math.cos(a), 0, -math.sin(a)])  # ahead and down by alpha
    d_north = las.world_directions(math.pi / 2)  # facing north, the left is west
    assert np.allclose(d_north[180], [-1, 0, 0], atol=1e-12)
    assert np.allclose(np.linalg.norm(d0, axis=1), 1.0)


def test_flat_ground_matches_formula_for_every_beam(client):
    plane(client)
    las = laser(client)
    for yaw in (0.0, 1.1, -2.5):
        scan = las.scan(0.0, (3.0, -2.0, EXACT.height_m), yaw)
        expected = expected_range_flat(EXACT, scan.angles_rad)
        assert np.allclose(scan.ranges_m, expected, atol=TOL)
    assert scan.ranges_m[90] == pytest.approx(EXACT.height_m / math.sin(EXACT.tilt_rad), abs=TOL)
    # beams whose ground hit is beyond 8 m read max range: sin(phi) < h / (8 sin(alpha)) -> phi < 13°
    assert np.all(scan.ranges_m[:13] == EXACT.max_range_m) and scan.ranges_m[14] < EXACT.max_range_m


def test_noise_is_seeded_and_has_configured_spread(client):
    plane(client)
    conf = LaserConf()
    scans = [laser(client, conf, seed=7).scan(0.0, (0, 0, conf.height_m), 0.0) for _ in range(2)]
    assert np.array_equal(scans[0].ranges_m, scans[1].ranges_m)
    other = laser(client, conf, seed=8).scan(0.0, (0, 0, conf.height_m), 0.0)
    assert not np.array_equal(scans[0].ranges_m, other.ranges_m)
    las = laser(client, conf, seed=1)
    central = np.array([las.scan(0.1 * k, (0, 0, conf.height_m), 0.0).ranges_m[90] for k in range(400)])
    assert np.all(np.abs(central - 1.8) < 5 * conf.range_noise_std_m)
    assert central.mean() == pytest.approx(1.8, abs=1e-3)
    assert central.std() == pytest.approx(conf.range_noise_std_m, rel=0.15)
    assert np.allclose(central / conf.range_resolution_m, np.round(central / conf.range_resolution_m))


def test_dropout_reads_max_range_at_configured_rate(client):
    plane(client)
    conf = LaserConf(dropout_prob=0.2, range_noise_std_m=0.0)
    las = laser(client, conf, seed=3)
    sees_ground = expected_range_flat(conf, las.angles_rad) < conf.max_range_m
    dropped = [las.scan(0.0, (0, 0, conf.height_m), 0.0).ranges_m[sees_ground] == conf.max_range_m for _ in range(60)]
    rate = np.mean(dropped)
    n = np.size(dropped)
    assert abs(rate - 0.2) < 4 * math.sqrt(0.2 * 0.8 / n)


def test_drop_to_the_side_is_the_analytic_range_jump(client):
    """A sidewalk 10 cm above the road, its edge 0.8 m to the right (§C.2.3: R2 > R)."""
    plane(client)
    edge_y, curb = -0.8, 0.10
    box(client, (-5, edge_y, 0), (20, 20, curb))
    las = laser(client)
    scan = las.scan(0.0, (0.0, 0.0, curb + EXACT.height_m), 0.0)
    beta = scan.angles_rad - math.pi / 2
    y_on_slab = EXACT.height_m * np.tan(beta) / math.sin(EXACT.tilt_rad)  # lateral hit at sidewalk level
    on_slab = y_on_slab > edge_y + 0.02
    past_edge = y_on_slab < edge_y - 0.02
    assert on_slab.sum() > 100 and past_edge.sum() > 10
    flat = expected_range_flat(EXACT, scan.angles_rad)
    dropped = expected_range_flat(EXACT, scan.angles_rad, drop_m=curb)
    assert np.allclose(scan.ranges_m[on_slab], flat[on_slab], atol=TOL)
    assert np.allclose(scan.ranges_m[past_edge], dropped[past_edge], atol=TOL)
    # the jump between the two neighbours across the edge is the predicted Δz / (sin α sin φ) (+ the step)
    k = int(np.flatnonzero(on_slab)[0])
    jump = scan.ranges_m[k - 1] - scan.ranges_m[k]
    predicted = dropped[k - 1] - flat[k]
    assert jump == pytest.approx(predicted, abs=TOL)
    assert jump > curb / (math.sin(EXACT.tilt_rad) * math.sin(scan.angles_rad[k]))


def test_drop_ahead_lengthens_the_reference_ray_to_220_cm(client):
    plane(client)
    box(client, (-5, -5, 0), (1.5, 5, 0.10))  # the sidewalk ends 1.5 m ahead, before the 1.74 m line
    scan = laser(client).scan(0.0, (0.0, 0.0, 0.10 + EXACT.height_m), 0.0)
    assert scan.ranges_m[90] == pytest.approx(2.20, abs=TOL)
    seen = expected_range_flat(EXACT, scan.angles_rad, drop_m=0.1) < EXACT.max_range_m
    y_road = (EXACT.height_m + 0.1) * np.tan(scan.angles_rad - math.pi / 2) / math.sin(EXACT.tilt_rad)
    inside = seen & (np.abs(y_road) < 4.9)
    expected = expected_range_flat(EXACT, scan.angles_rad, 0.1)
    assert np.allclose(scan.ranges_m[inside], expected[inside], atol=TOL)


def _ray_circle(origin, dirs, centre, radius):
    """Distance along each 3-D unit ray to a vertical cylinder (infinite), inf when missed."""
    o = np.asarray(origin[:2]) - np.asarray(centre)
    d = dirs[:, :2]
    a = np.sum(d * d, axis=1)
    b = 2 * d @ o
    c = o @ o - radius**2
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        r = (-b - np.sqrt(disc)) / (2 * a)
    return np.where((disc >= 0) & (r > 0), r, np.inf)


def test_pole_is_a_range_jump_down(client):
    """A positive obstacle (§C.2.4, R2 < R): beams that meet the pole before the ground read shorter."""
    plane(client)
    pole(client, 1.0, 0.0, radius=0.1)
    las = laser(client)
    origin = (0.0, 0.0, EXACT.height_m)
    scan = las.scan(0.0, origin, 0.0)
    flat = expected_range_flat(EXACT, scan.angles_rad)
    expected = np.minimum(flat, _ray_circle(origin, las.world_directions(0.0), (1.0, 0.0), 0.1))
    assert np.allclose(scan.ranges_m, expected, atol=TOL)
    assert scan.ranges_m[90] == pytest.approx(0.9 / math.cos(EXACT.tilt_rad), abs=TOL)
    shorter = scan.ranges_m < flat - 0.5
    assert shorter[90] and 3 <= shorter.sum() <= 15


def test_pole_to_the_left_is_seen_by_beam_180_after_yaw(client):
    plane(client)
    pole(client, -1.0, 0.0, radius=0.1)  # west of the chair: on its left when it faces north
    scan = laser(client).scan(0.0, (0.0, 0.0, EXACT.height_m), math.pi / 2)
    assert scan.ranges_m[180] == pytest.approx(0.9, abs=TOL)
    assert scan.ranges_m[0] == EXACT.max_range_m


def test_rays_ignore_the_chairs_own_body(client):
    """A chair-like compound body: a hull enclosing the mount and a footrest under the central rays."""
    plane(client)
    origin = (0.0, 0.0, EXACT.height_m)
    shape = p.createCollisionShapeArray(
        [p.GEOM_BOX, p.GEOM_BOX],
        halfExtents=[[0.3, 0.3, 0.2], [0.25, 0.25, 0.1]],
        collisionFramePositions=[[0, 0, 0.4], [0.55, 0, 0.15]],
        physicsClientId=client,
    )
    chair = p.createMultiBody(0, shape, basePosition=[0, 0, 0], physicsClientId=client)
    las = laser(client)
    blocked = las.scan(0.0, origin, 0.0)
    # the footrest top (0.2 m below the mount) is in the way unless the chair is ignored: r = 0.2 / sin α
    assert blocked.ranges_m[90] == pytest.approx(0.2 / math.sin(EXACT.tilt_rad), abs=TOL)
    assert las.recast_count == 0
    clear = las.scan(0.0, origin, 0.0, ignore_body=chair)
    assert np.allclose(clear.ranges_m, expected_range_flat(EXACT, clear.angles_rad), atol=TOL)
    assert las.recast_count > 0


def test_mount_position_and_config_loading():
    conf = from_mapping(LaserConf, {"height_m": 0.5, "tilt_rad": tilt_for_reference_range(0.5)})
    x, y, z = mount_position(conf, Pose2D(1.0, 2.0, math.pi / 2), ground_z_m=0.1)
    assert (x, y, z) == pytest.approx((1.0, 2.0 + conf.forward_m, 0.6))
    assert expected_range_flat(conf, np.array([math.pi / 2]))[0] == pytest.approx(1.8)
    with pytest.raises(ConfigError):
        from_mapping(LaserConf, {"hieght_m": 0.5})
    with pytest.raises(ConfigError):
        from_mapping(LaserConf, {"tilt_rad": 2.0})
    with pytest.raises(ConfigError):
        TiltedLaser(0, conf, None)


def _per_beam_ranges(las: TiltedLaser, mount, yaw: float, ignore_body: int | None) -> tuple[np.ndarray, int]:
    """Oracle: the former per-beam reading of the batch (one Python step per beam, lists to pybullet)."""
    conf = las.conf
    origin = np.asarray(mount, dtype=float)
    dirs = las.world_directions(yaw)
    start = np.full(len(dirs), conf.ray_start_m)
    ranges = np.full(len(dirs), conf.max_range_m)
    todo, recasts = list(range(len(dirs))), 0
    for attempt in range(las.MAX_RECASTS + 1):
        if not todo:
            break
        frm = [(origin + dirs[k] * start[k]).tolist() for k in todo]
        to = [(origin + dirs[k] * conf.max_range_m).tolist() for k in todo]
        again = []
        for k, hit in zip(todo, p.rayTestBatch(frm, to, numThreads=1, physicsClientId=las.client_id), strict=True):
            if hit[0] < 0:
                continue
            r = start[k] + hit[2] * (conf.max_range_m - start[k])
            if hit[0] == ignore_body:
                start[k] = r + las.RECAST_STEP_M
                again.append(k)
            else:
                ranges[k] = r
        if again and attempt < las.MAX_RECASTS:
            recasts += len(again)
        todo = again
    return ranges, recasts


def test_bulk_reading_equals_the_per_beam_oracle_on_random_scenes_with_self_hits(client):
    """The batch read in bulk (and the re-cast of self hits) gives the per-beam loop's ranges."""
    rng = np.random.default_rng(7)
    plane(client)
    chair = box(client, (-0.3, -0.3, 0.2), (0.3, 0.3, 0.8))  # the "chair", just ahead of the mount
    for _ in range(8):
        pole(client, *rng.uniform(-4.0, 4.0, 2), radius=float(rng.uniform(0.05, 0.3)))
        box(client, (*rng.uniform(-5.0, 4.0, 2), 0.0), (*rng.uniform(4.0, 6.0, 2), rng.uniform(0.05, 0.5)))
    conf = LaserConf(ray_start_m=0.0)
    las = laser(client, conf)
    total = 0
    for _ in range(12):
        yaw = float(rng.uniform(-math.pi, math.pi))
        back = float(rng.uniform(0.35, 0.6))
        mount = (-back * math.cos(yaw), -back * math.sin(yaw), float(rng.uniform(0.3, 0.6)))
        for ignore in (None, chair):
            want, recasts = _per_beam_ranges(las, mount, yaw, ignore)
            before = las.recast_count
            got = las.true_ranges(mount, yaw, ignore_body=ignore)
            assert got == pytest.approx(want, abs=1e-6)  # ray ends computed in another order: ~1e-8 m
            assert las.recast_count - before == recasts
            total += recasts
    assert total > 0  # the self-hit path was exercised


@pytest.mark.parametrize("max_range_m", [8.0, 1.8005])  # 1.8005 quantises below itself: clip first
def test_scan_noise_and_quantisation_equal_the_elementwise_model(client, max_range_m):
    """scan = clip(true + N(0, σ)) rounded to the resolution; no return or dropped -> max range."""
    plane(client)
    pole(client, 1.0, 0.3)
    conf = LaserConf(dropout_prob=0.2, range_noise_std_m=0.05, max_range_m=max_range_m)
    las, draws = laser(client, conf, seed=3), np.random.default_rng(3)
    top = conf.max_range_m
    for yaw in (0.0, 1.3, -2.5):
        mount = (0.0, 0.0, conf.height_m - 0.01)  # ground beams from 1.76 m: near the 1.8005 m top
        scan = las.scan(0.5, mount, yaw)
        true = las.true_ranges(mount, yaw)
        noise, dropped = draws.normal(0.0, 0.05, true.size), draws.random(true.size) < 0.2
        want = [
            top if (t >= top or d) else min(round(min(max(t + e, 0.0), top) / 0.001) * 0.001, top)
            for t, e, d in zip(true, noise, dropped, strict=True)
        ]
        assert scan.ranges_m.tolist() == want
        assert dropped.sum() > 0 and (true < top).sum() > 5
        assert ((true + noise > top) & (true < top)).any() or max_range_m == 8.0  # the clip at the top acts


def test_world_directions_are_the_body_directions_turned_by_yaw():
    las = TiltedLaser(0, LaserConf(), np.random.default_rng(0))  # geometry only, no client needed
    for yaw in (0.0, 0.4, -2.9):
        c, s, d = math.cos(yaw), math.sin(yaw), las._dirs_body
        want = np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=-1)
        assert las.world_directions(yaw) == pytest.approx(want, abs=1e-15)
