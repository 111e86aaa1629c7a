"""The chair's footprint swept along a unicycle arc, and the arbiter's swept-footprint guard
(:func:`swept_guard`, applied by :func:`classic.arbitration.arbiter.arbitrate` to every moving command).

Body frame (REP-103): x forward, y left, origin at the midpoint of the drive axle (m); ω + = left.
A footprint is a union of axis-aligned boxes symmetric about the x axis, each ``(x_min, x_max,
half_y)`` (m). A motion is the arc of a constant command (v, ω) followed for ``duration_s``: a
command braked with v and ω scaled together keeps its curvature, so its path is this arc with the
braked duration (:func:`sweep_duration_s`).

Everything is vectorised numpy over candidates × poses × points; deterministic, no randomness.
"""

from __future__ import annotations

import math

import numpy as np

from classic.arbitration.conf import ArbiterConf
from classic.types import Command, HazardSet

Box = tuple[float, float, float]
"""(x_min_m, x_max_m, half_y_m): the box x_min <= x <= x_max, |y| <= half_y of the body frame."""


def box_signed_distance(px: np.ndarray, py: np.ndarray, box: Box) -> np.ndarray:
    """Signed distance (m) of body-frame points to one box: > 0 outside, < 0 inside (exact)."""
    x0, x1, h = box
    qx = np.maximum(x0 - px, px - x1)
    qy = np.abs(py) - h
    ox, oy = np.maximum(qx, 0.0), np.maximum(qy, 0.0)
    return np.sqrt(ox * ox + oy * oy) + np.minimum(np.maximum(qx, qy), 0.0)  # (np.hypot is ~10x slower)


def reach_radius_m(boxes: tuple[Box, ...]) -> float:
    """Largest distance (m) of a footprint point from the axle midpoint."""
    return max(math.hypot(max(abs(x0), abs(x1)), h) for x0, x1, h in boxes)


def arc_poses_complex(
    v_m_s: np.ndarray, omega_rad_s: np.ndarray, duration_s: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """(position x + iy (C, n) m, heading θ (C, n) rad) of C unicycle arcs at n evenly spaced times
    from 0 to ``duration_s`` (C,), started at the body origin. Closed form: x + iy = (v/ω)(sin θ +
    i(1 - cos θ)) = v t · sinc(θ/2) · e^{iθ/2}, θ = ωt (no division by ω: exact as ω -> 0)."""
    frac = np.arange(n) / (n - 1)
    t = np.asarray(duration_s, dtype=float)[:, None] * frac[None, :]
    th = np.asarray(omega_rad_s, dtype=float)[:, None] * t
    half = 0.5 * th
    small = np.abs(half) < 1e-6
    sinc = np.where(small, 1.0 - half * half / 6.0, np.sin(half) / np.where(small, 1.0, half))
    return (np.asarray(v_m_s, dtype=float)[:, None] * t * sinc) * np.exp(1j * half), th


def points_in_poses_complex(points: np.ndarray, p: np.ndarray, th: np.ndarray) -> np.ndarray:
    """World-fixed points (M,) as x + iy in the body frame at t = 0, seen from each pose (C, n):
    body-frame x + iy at that pose, (C, n, M)."""
    return (points[None, None, :] - p[..., None]) * np.exp(-1j * th)[..., None]


# ---------------------------------------------------------------------------------- swept guard
def footprint_boxes(conf: ArbiterConf) -> tuple[tuple[Box, ...], tuple[Box, ...]]:
    """(body, ground) footprints as unions of boxes (classic.arbitration.footprint.Box): the body (chassis front
    box plus the wide seat / wheel / castor box) for positive obstacles, the ground contacts' box (wheels
    and castors) for drops."""
    wide = (-conf.rear_overhang_m, conf.wide_front_m, conf.half_width_m)
    front = (-conf.rear_overhang_m, conf.front_overhang_m, conf.front_half_width_m)
    return (front, wide), (wide,)


def sweep_duration_s(v_m_s, conf: ArbiterConf):
    """Horizon (s) of the sweep of a command from speed ``v_m_s`` (float or array): the reaction time,
    then braking at ``decel_m_s2`` with v and ω scaled together (same arc; the braked half counts half
    its time: distance = v·(t_l + v/2b), the braking_distance_m model), and at least ``sweep_min_s``."""
    return np.maximum(conf.latency_s + np.abs(v_m_s) / (2.0 * conf.decel_m_s2), conf.sweep_min_s)


def hazard_points(
    hazards: tuple, reach_m: float, spacing_m: float, round_depth_m: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(points (M, 2) m, negative (M,) bool): body-frame points of the hazards (a
    :class:`classic.types.HazardSet` or Hazards) within ``reach_m`` of the
    axle, each hazard's lateral extent as evenly spaced points at most ``spacing_m`` apart: at its x, or
    for a positive non-edge hazard on the near half of an ellipse across the extent, min(half-width,
    ``round_depth_m``) deep toward the chair (ArbiterConf.round_depth_m)."""
    hz = HazardSet.of(hazards)
    if not len(hz):
        return np.empty((0, 2)), np.empty(0, dtype=bool)
    a = np.column_stack([hz.x_m, hz.lateral_min_m, hz.lateral_max_m])
    neg = hz.negative
    solid = ~neg & ~hz.edge
    # (a solid hazard's ellipse comes up to round_depth_m nearer than its x: screen with that margin)
    depth_margin = np.where(solid, max(round_depth_m, 0.0), 0.0)
    keep = (np.abs(a[:, 0]) - depth_margin <= reach_m) & (a[:, 1] <= reach_m) & (a[:, 2] >= -reach_m)  # also drops NaN
    a, neg, solid = a[keep], neg[keep], solid[keep]
    x, lo0, hi0 = a[:, 0], a[:, 1], a[:, 2]
    lo, hi = np.maximum(lo0, -reach_m), np.minimum(hi0, reach_m)
    counts = np.ceil((hi - lo) / spacing_m).astype(np.int64) + 1
    if len(counts) and counts.max() > 1:  # segments: expand (remembered drops are single points)
        idx = np.repeat(np.arange(len(x)), counts)
        k = np.arange(len(idx)) - np.repeat(np.cumsum(counts) - counts, counts)  # index within its hazard
        y = lo[idx] + (hi - lo)[idx] * (k / np.maximum(counts[idx] - 1, 1))
        x, neg, solid, lo0, hi0 = x[idx], neg[idx], solid[idx], lo0[idx], hi0[idx]
        lo = y
        if round_depth_m > 0.0 and solid.any():
            half = 0.5 * (hi0 - lo0)
            u = np.where(half > 0.0, (y - 0.5 * (lo0 + hi0)) / np.where(half > 0.0, half, 1.0), 1.0)
            depth = np.where(solid, np.minimum(half, round_depth_m), 0.0)
            x = x - depth * np.sqrt(np.maximum(1.0 - u * u, 0.0))
    near = x * x + lo * lo <= reach_m * reach_m
    return np.column_stack([x[near], lo[near]]), neg[near]


def _unsafe(
    cands: np.ndarray, points: np.ndarray, negative: np.ndarray, conf: ArbiterConf
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(unsafe (C,), closest approach (C,) m, screened (M,)) of candidate commands (C, 2) against hazard
    points (M, 2); ``screened`` False: the point stays out of the footprint's bounding box, inflated by
    the clearance plus one pose step, all along every candidate's arc (so also along any prefix of it):
    a candidate is unsafe when its swept footprint brings a point that is outside the footprint at t = 0
    within the clearance or closer than it was (points already under the footprint are ignored: noise,
    a drop straddled). Drops are checked against the ground box, other points against the body."""
    (front, wide), _ = footprint_boxes(conf)
    v, w = cands[:, 0], cands[:, 1]
    durations = sweep_duration_s(v, conf)
    length = float(np.max((np.abs(v) + np.abs(w) * reach_radius_m((front, wide))) * durations))
    n = int(min(max(math.ceil(length / conf.sweep_step_m) + 1, 2), conf.sweep_max_poses))
    p, th = arc_poses_complex(v, w, durations, n)
    z = points_in_poses_complex(points[:, 0] + 1j * points[:, 1], p, th)  # (C, n, M)
    px, py, c = z.real, z.imag, conf.sweep_clearance_m
    # conservative pre-screen: only points inside the footprint's bounding box inflated by the clearance
    # (plus one step: the poses are samples) at some pose can come within the clearance
    m = c + conf.sweep_step_m
    near = (
        (px > -conf.rear_overhang_m - m) & (px < max(front[1], wide[1]) + m) & (np.abs(py) < max(front[2], wide[2]) + m)
    ).any(axis=(0, 1))
    unsafe, closest = np.zeros(len(cands), dtype=bool), np.full(len(cands), math.inf)
    if not near.any():
        return unsafe, closest, near
    px, py, neg = px[..., near], py[..., near], negative[near]
    d = box_signed_distance(px, py, wide)
    d = np.where(neg, d, np.minimum(d, box_signed_distance(px, py, front)))
    d0, dmin = d[0, 0], d.min(axis=1)
    bad = (d0 >= 0.0) & (dmin < np.minimum(d0 - 1e-9, c))
    return bad.any(axis=1), np.where(bad, dmin, math.inf).min(axis=1), near


def _fallbacks(v: float, w: float) -> tuple[list[tuple[float, float, str]], list[tuple[float, float, str]]]:
    """Candidate replacements, preferred first: (fractions of the command: the same arc, shorter; ω alone
    then v alone). The last fraction (10 %) is preferred after the other two families."""
    same = [(v * f, w * f, f"{f:.0%} of the command") for f in (0.75, 0.5, 0.35, 0.25, 0.1)]
    other = []
    if v != 0.0 and w != 0.0:
        other += [(0.0, w * f, f"the turn alone at {f:.0%}") for f in (1.0, 0.5, 0.25)]
        other += [(v * f, 0.0, f"the speed alone at {f:.0%}") for f in (1.0, 0.5, 0.25)]
    return same, other


def swept_guard(cmd: Command, hazards, conf: ArbiterConf) -> tuple[Command, str] | None:
    """The project's swept-footprint guard (beyond the thesis' straight corridor of §C.4.4): None when
    the command's footprint, swept along its arc over the braking horizon (:func:`sweep_duration_s`),
    keeps ``sweep_clearance_m`` from every hazard point (and brings none closer that is already within
    it); otherwise the largest safe fraction of it (:func:`_fallbacks`, else a stop) and why."""
    v, w = float(cmd.v_m_s), float(cmd.omega_rad_s)
    if v == 0.0 and w == 0.0:
        return None
    body, _ = footprint_boxes(conf)
    reach = reach_radius_m(body) + abs(v) * sweep_duration_s(v, conf) + conf.sweep_clearance_m + 2.0 * conf.sweep_step_m
    pts, neg = hazard_points(hazards, reach, conf.sweep_step_m, conf.round_depth_m)
    if not len(pts):
        return None
    unsafe, closest, near = _unsafe(np.array([[v, w]]), pts, neg, conf)
    if not unsafe[0]:
        return None
    why = f"swept footprint would come {closest[0]:.2f} m from a hazard"
    same, other = _fallbacks(v, w)
    # the fractions sweep prefixes of the command's arc: only the points its pre-screen kept matter
    bad_same, _, _ = _unsafe(np.array([(a, b) for a, b, _ in same]), pts[near], neg[near], conf)
    for (a, b, label), bad in zip(same[:-1], bad_same[:-1], strict=True):
        if not bad:
            return Command(float(a), float(b), "obstacle"), f"{why}: kept {label}"
    if other:
        bad_other, _, _ = _unsafe(np.array([(a, b) for a, b, _ in other]), pts, neg, conf)
        for (a, b, label), bad in zip(other, bad_other, strict=True):
            if not bad:
                return Command(float(a), float(b), "obstacle"), f"{why}: kept {label}"
    if not bad_same[-1]:
        a, b, label = same[-1]
        return Command(float(a), float(b), "obstacle"), f"{why}: kept {label}"
    return Command(0.0, 0.0, "obstacle"), f"{why}: stop"


__all__ = [
    "Box",
    "arc_poses_complex",
    "box_signed_distance",
    "footprint_boxes",
    "hazard_points",
    "points_in_poses_complex",
    "reach_radius_m",
    "sweep_duration_s",
    "swept_guard",
]
