"""``wheelnav bench curbs``: classic.perception.curbs on simulated tilted-laser scans of pybullet sidewalk worlds.

Each world (wheelenv.world Layout + World) is a straight 30 m sidewalk with random width (1.2-3 m), curb
drop (the world allows 8-15 cm), edges (drop / flush / wall per side), holes (5 cm up to the curb
depth), poles, bins and boxes, and sometimes a street crossing with its curb-cut ramps. A chair is
placed at random stations on the flat sidewalk (lateral offset, yaw +-10°) and one scan is cast with
wheelenv.sensors.laser.TiltedLaser (random tilt for a reference ray of 1.5-2.5 m, range noise 5-20 mm).

Ground truth comes from a noise-free 30 m re-cast of the same beams: each beam's true height relative
to the walkable surface under the scan's centre (``Layout.surface_z``; the ramp height on a curb cut).
- drop-off: a run of beams >= 3 cm below it, at least 5 cm deep measured from the surface beside the
  run (so the side of a curb-cut ramp counts its own step, not the ramp's slope), observable (some
  beam truly returns within the laser's range). Detected if a negative obstacle overlaps it.
- false alarm: a detected obstacle none of whose beams (+-1) is >= 2 cm off the true surface.
- edge error: |Den1/Den2 - the curb line crossed by the scan at sidewalk level|, for measured edges
  of "drop" sides (outside crossings), with the beam-spacing limit applying beyond 35-145°.
"""

from __future__ import annotations

import argparse
import logging
import math
import time

import numpy as np
import pybullet as p
from shapely.geometry import LineString

from classic.errors import ConfigError
from classic.perception.conf import CurbConf
from classic.perception.curbs import CurbDetector
from wheelenv.sensors.laser import LaserConf, TiltedLaser, tilt_for_reference_range
from wheelenv.world.builder import World
from wheelenv.world.conf import CrossingConf, HoleConf, ObstacleConf, SidewalkConf, WorldConf
from wheelenv.world.layout import Layout, WorldError

log = logging.getLogger(__name__)

PATH_LENGTH_M = 30.0
GT_RANGE_M = 30.0
GT_OFF_M = 0.03
"""A beam this far below the true surface belongs to a drop-off run."""
DROPOFF_MIN_M = 0.05
MISSED_MIN_M = 0.08
ANOMALY_M = 0.02


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scans", type=int, default=1000, help="number of scans (default 1000)")
    parser.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    parser.add_argument("--scans-per-world", type=int, default=25, help="scans per random world (default 25)")


def random_world(rng: np.random.Generator) -> WorldConf:
    """A random straight-sidewalk world (within wheelenv.world's validated ranges)."""
    width = float(rng.uniform(1.2, 3.0))
    drop = float(rng.uniform(0.05, 0.25))
    sides = ("drop", "flush", "wall")
    right, left = (str(s) for s in rng.choice(sides, size=2, p=[0.6, 0.2, 0.2]))
    sw = SidewalkConf(
        width_m=width,
        curb_drop_m=drop,
        right_edge=right,
        left_edge=left,
        wall_gap_m=float(rng.choice([0.0, rng.uniform(0.1, 0.5)])),
    )
    holes, obstacles = [], []
    for _ in range(int(rng.integers(0, 3))):
        w = float(rng.uniform(0.2, 0.5))
        room = 0.5 * width - 0.5 * w - 0.2
        holes.append(
            HoleConf(
                s_m=float(rng.uniform(3, PATH_LENGTH_M - 3)),
                lateral_m=float(rng.uniform(-room, room)),
                length_m=float(rng.uniform(0.3, 0.8)),
                width_m=w,
                depth_m=float(rng.uniform(DROPOFF_MIN_M, drop)),
            )
        )
    for _ in range(int(rng.integers(0, 3))):
        kind = str(rng.choice(["pole", "bin", "box"]))
        room = 0.5 * width - 0.35
        obstacles.append(
            ObstacleConf(
                kind=kind,
                s_m=float(rng.uniform(3, PATH_LENGTH_M - 3)),
                lateral_m=float(rng.uniform(-room, room)),
                yaw_rad=float(rng.uniform(-math.pi, math.pi)),
            )
        )
    crossings = ()
    if rng.random() < 0.3:
        crossings = (CrossingConf(s_m=float(rng.uniform(12, 18)), street_width_m=float(rng.uniform(6, 10))),)
    return WorldConf(sidewalk=sw, holes=tuple(holes), obstacles=tuple(obstacles), crossings=crossings)


def random_laser(rng: np.random.Generator) -> LaserConf:
    return LaserConf(
        tilt_rad=tilt_for_reference_range(0.45, float(rng.uniform(1.5, 2.5))),
        range_noise_std_m=float(rng.uniform(0.005, 0.02)),
    )


def _edge_truth(layout: Layout, cx: float, cy: float, yaw: float, x_s: float):
    """Body-frame y where the scan line at sidewalk level crosses the right / left drop edges (or None)."""
    c, s = math.cos(yaw), math.sin(yaw)
    ys = np.array([-15.0, 15.0])
    pts = np.stack([cx + c * x_s - s * ys, cy + s * x_s + c * ys], axis=1)
    line = LineString(pts)
    out = []
    cuts = layout.crossing_cuts
    for edge, kind, sign in (
        (layout.right_edge, layout.right_edge_type, -1),
        (layout.left_edge, layout.left_edge_type, 1),
    ):
        hit = line.intersection(edge)
        y = None
        if kind == "drop" and not hit.is_empty:
            cands = []
            for g in getattr(hit, "geoms", [hit]):
                yb = -s * (g.x - cx) + c * (g.y - cy)
                if sign * yb > 0 and not any(cut.buffer(0.05).contains(g) for cut in cuts):
                    cands.append(yb)
            y = min(cands, key=abs) if cands else None
        out.append(y)
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1, strict=True))


def score_scan(obs, true_h: np.ndarray, observable: np.ndarray) -> dict:
    """Drop-off events (depth, detected) and false alarms of one scan against its true heights."""
    detected = np.zeros(len(true_h), dtype=bool)
    for o in obs.negative:
        detected[o.first_beam : o.last_beam + 1] = True
    events = []
    for a, b in _runs(true_h <= -GT_OFF_M):
        # depth below the surface beside the run (a ramp's side, the sidewalk), never above the
        # reference level (a wall or a box beside it is not ground)
        beside = [true_h[i] for i in (a - 1, b + 1) if 0 <= i < len(true_h) and np.isfinite(true_h[i])]
        ref = min(min(beside), 0.0) if beside else 0.0
        depth = float(ref - true_h[a : b + 1].min())
        if depth >= DROPOFF_MIN_M and observable[a : b + 1].any():
            events.append((depth, bool(detected[a : b + 1].any()), int(a), int(b)))
    anomaly = ~(np.abs(true_h) < ANOMALY_M)  # no true return within 30 m counts as off-surface
    near = anomaly | np.roll(anomaly, 1) | np.roll(anomaly, -1)
    fa = [
        (o.first_beam, o.last_beam)
        for o in obs.negative + obs.positive
        if not near[o.first_beam : o.last_beam + 1].any()
    ]
    return {"events": events, "false_alarms": len(fa), "fa_runs": fa}


def _stations(layout: Layout, rng: np.random.Generator, n: int, half_w: float):
    """Chair poses (x, y, yaw) on the flat sidewalk with its footprint's corners on it."""
    out, tries = [], 0
    width = layout.conf.sidewalk.width_m
    while len(out) < n and tries < 50 * n:
        tries += 1
        s = float(rng.uniform(1.5, PATH_LENGTH_M - 3.0))
        room = 0.5 * width - half_w - 0.03
        x, y, heading = layout.point_at(s, float(rng.uniform(-room, room)))
        yaw = heading + math.radians(float(rng.uniform(-10, 10)))
        c, sn = math.cos(yaw), math.sin(yaw)
        corners = [(x + c * dx - sn * dy, y + sn * dx + c * dy) for dx in (-0.3, 0.8) for dy in (-half_w, half_w)]
        xs, ys = np.array(corners).T
        if np.all(layout.on_sidewalk(xs, ys)) and np.allclose(layout.surface_z(xs, ys), layout.curb_top_z_m):
            out.append((x, y, yaw))
    return out


def run_world(rng: np.random.Generator, n_scans: int, curb_conf: CurbConf) -> dict:
    """Build one random world in a fresh DIRECT client, scan it ``n_scans`` times and score."""
    for _ in range(20):
        try:
            layout = Layout(np.array([[0.0, 0.0], [PATH_LENGTH_M, 0.0]]), random_world(rng))
            break
        except (WorldError, ConfigError):
            continue
    else:
        raise RuntimeError("could not lay out a random world")
    lconf = random_laser(rng)
    geom = lconf.scanner_geometry()
    detector = CurbDetector(geom, curb_conf)
    cid = p.connect(p.DIRECT)
    try:
        World(cid, layout, visuals=False)
        laser = TiltedLaser(cid, lconf, rng)
        truth = TiltedLaser(
            cid,
            LaserConf(
                **{**lconf.__dict__, "max_range_m": GT_RANGE_M, "range_noise_std_m": 0.0, "range_resolution_m": 0.0}
            ),
            np.random.default_rng(0),
        )
        flat = geom.expected_range_flat(laser.angles_rad)
        x_s = lconf.forward_m + lconf.height_m / math.tan(lconf.tilt_rad)
        out = {
            "events": [],
            "false_alarms": 0,
            "edge_err": [],
            "edge_gt": 0,
            "edge_found": 0,
            "scans": 0,
            "detect_s": 0.0,
            "detect_times_s": [],
        }
        for k, (x, y, yaw) in enumerate(_stations(layout, rng, n_scans, geom.half_width_m)):
            mount = (
                x + lconf.forward_m * math.cos(yaw),
                y + lconf.forward_m * math.sin(yaw),
                layout.curb_top_z_m + lconf.height_m,
            )
            scan = laser.scan(0.1 * k, mount, yaw)
            t0 = time.perf_counter()
            obs = detector.detect(scan)
            dt = time.perf_counter() - t0
            out["detect_s"] += dt
            out["detect_times_s"].append(dt)
            r_true = truth.true_ranges(mount, yaw)
            wdir = truth.world_directions(yaw)
            hits = np.asarray(mount) + r_true[:, None] * wdir
            centre = hits[int(np.argmin(np.abs(laser.angles_rad - math.pi / 2)))]
            z_ref = float(layout.surface_z(centre[0], centre[1]))  # holes and obstacles ignored
            true_h = np.where(r_true < GT_RANGE_M, hits[:, 2] - z_ref, np.nan)
            observable = (r_true < lconf.max_range_m) & (flat < 0.95 * lconf.max_range_m)
            scored = score_scan(obs, true_h, observable)
            out["events"] += scored["events"]
            out["false_alarms"] += scored["false_alarms"]
            out["scans"] += 1
            if z_ref != layout.curb_top_z_m:
                continue  # the scan line is on a curb cut or in the street: no sidewalk edge to score
            for den, y_gt in zip((obs.den1, obs.den2), _edge_truth(layout, x, y, yaw, x_s), strict=True):
                if y_gt is None:
                    continue
                phi = 90.0 + math.degrees(math.atan2(y_gt, geom.reference_range_m))
                if not 35.0 <= phi <= 145.0:
                    continue
                out["edge_gt"] += 1
                if den.source == "measured":
                    out["edge_found"] += 1
                    out["edge_err"].append(abs(den.y_m - y_gt))
        return out
    finally:
        p.disconnect(physicsClientId=cid)


def measure(args: argparse.Namespace) -> dict:
    if args.scans < 1 or args.scans_per_world < 1:
        raise ConfigError("--scans and --scans-per-world must be >= 1")
    rng = np.random.default_rng(args.seed)
    conf = CurbConf()
    total = {
        "events": [],
        "false_alarms": 0,
        "edge_err": [],
        "edge_gt": 0,
        "edge_found": 0,
        "scans": 0,
        "detect_s": 0.0,
        "detect_times_s": [],
    }
    worlds = 0
    t0 = time.perf_counter()
    while total["scans"] < args.scans:
        res = run_world(
            np.random.default_rng(rng.integers(2**63)), min(args.scans_per_world, args.scans - total["scans"]), conf
        )
        worlds += 1
        for key in total:
            total[key] += res[key]
    ev = total["events"]
    n_ev = len(ev)
    hit = sum(e[1] for e in ev)
    missed8 = sum(1 for e in ev if not e[1] and e[0] >= MISSED_MIN_M)
    err = np.asarray(total["edge_err"])
    return {
        "scans": total["scans"],
        "detection_rate": hit / n_ev if n_ev else None,
        "missed": missed8,
        "false_alarm_rate": total["false_alarms"] / total["scans"],
        "edge_error_m": {
            "median": float(np.median(err)) if len(err) else None,
            "p95": float(np.percentile(err, 95)) if len(err) else None,
        },
        "dropoffs": n_ev,
        "dropoffs_ge_8cm": sum(1 for e in ev if e[0] >= MISSED_MIN_M),
        "missed_all": n_ev - hit,
        "false_alarms": total["false_alarms"],
        "edges_scored": len(err),
        "edge_found_rate": total["edge_found"] / total["edge_gt"] if total["edge_gt"] else None,
        "worlds": worlds,
        "detect_ms_per_scan": 1e3 * total["detect_s"] / total["scans"],
        "detect_ms_median": 1e3 * float(np.median(total["detect_times_s"])),
        "wall_s": time.perf_counter() - t0,
        "scan_source": "pybullet (wheelenv.world + wheelenv.sensors.laser.TiltedLaser)",
    }


def format_table(result: dict) -> str:
    e = result["edge_error_m"]
    fmt = lambda v, spec: "n/a" if v is None else format(v, spec)  # noqa: E731
    return "\n".join(
        [
            f"curbs benchmark: {result['scans']} scans in {result['worlds']} pybullet worlds",
            f"  drop-offs (>= 5 cm)        {result['dropoffs']}  ({result['dropoffs_ge_8cm']} of >= 8 cm)",
            f"  detection rate             {fmt(result['detection_rate'], '.4f')}",
            f"  missed (>= 8 cm)           {result['missed']}   (all depths: {result['missed_all']})",
            f"  false alarms / scan        {result['false_alarm_rate']:.4f}  ({result['false_alarms']})",
            f"  Den1/Den2 error median     {fmt(e['median'], '.4f')} m",
            f"  Den1/Den2 error p95        {fmt(e['p95'], '.4f')} m  ({result['edges_scored']} edges, "
            f"found {fmt(result['edge_found_rate'], '.3f')})",
            f"  detector time              {result['detect_ms_per_scan']:.2f} ms/scan "
            f"(median {result['detect_ms_median']:.2f} ms)",
        ]
    )
