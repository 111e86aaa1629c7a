"""The narrowest free passage a generated world leaves along its path (for drivable worlds).

Every obstacle footprint and hole is a box in the path's (arc length s, lateral d) frame; at each s the
passage is the widest lateral gap of the sidewalk (± half its width, a wall ``wall_gap_m`` further out)
left by the hazards within ``window_m`` / 2 of s: hazards closer together along the path than
``window_m`` are passed at one lateral offset (a 1.2 m chair does not weave through a tight chicane;
the simulated user's driver groups them the same way). The width is piecewise constant in s, so it is
evaluated once between consecutive breakpoints.
"""

from __future__ import annotations

import math

import numpy as np

from wheelenv.world.layout import Layout


def hazard_boxes(layout: Layout) -> np.ndarray:
    """(N, 4) path-frame boxes (s_lo, s_hi, d_lo, d_hi) of the obstacles and holes, metres."""
    polys = [o.footprint for o in layout.obstacles] + [h.polygon for h in layout.holes]
    out = np.zeros((len(polys), 4))
    for i, poly in enumerate(polys):
        xy = np.asarray(poly.exterior.coords)
        s, d = layout.station(xy[:, 0], xy[:, 1])
        out[i] = (s.min(), s.max(), d.min(), d.max())
    return out


def widest_gap(lo: float, hi: float, spans: np.ndarray) -> float:
    """The widest part of [lo, hi] outside the intervals ``spans`` (K, 2)."""
    best, cur = 0.0, lo
    for a, b in spans[np.argsort(spans[:, 0])]:
        best = max(best, min(a, hi) - cur)
        cur = max(cur, b)
    return max(best, hi - cur)


def narrowest_passage(layout: Layout, window_m: float = 3.0) -> tuple[float, float]:
    """(narrowest free width m, the arc length s m where it is) along the whole path; (inf, nan) with no
    hazard."""
    boxes = hazard_boxes(layout)
    if not len(boxes):
        return math.inf, math.nan
    sw = layout.conf.sidewalk
    half = 0.5 * sw.width_m
    lo = -half - (sw.wall_gap_m if layout.right_edge_type == "wall" else 0.0)
    hi = half + (sw.wall_gap_m if layout.left_edge_type == "wall" else 0.0)
    w = 0.5 * window_m
    breaks = np.unique(np.concatenate([boxes[:, 0] - w, boxes[:, 1] + w]))
    best, where = math.inf, math.nan
    for s in 0.5 * (breaks[:-1] + breaks[1:]):
        near = boxes[(boxes[:, 0] - w <= s) & (boxes[:, 1] + w >= s)]
        if len(near):
            gap = widest_gap(lo, hi, near[:, 2:])
            if gap < best:
                best, where = gap, float(s)
    return best, where
