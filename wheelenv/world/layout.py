"""Pure-geometry description of the sidewalk world (shapely, ENU metres), queried without pybullet.

The path polyline is the sidewalk centreline (a Route's ``xy_m`` or its §2.17 ``offset``). The
sidewalk is its flat-capped, mitred buffer; the street lies at z = 0 and the sidewalk top at
z = curb drop. Everything the builder extrudes, the scenarios place, the metrics score and the
laser tests take as ground truth comes from here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.base import BaseGeometry

from classic.errors import WheelnavError
from wheelenv.world.conf import OBSTACLE_SIZES, EdgeType, WorldConf


class WorldError(WheelnavError):
    """A world cannot be laid out (bad path, an object off the path, a crossing on a corner)."""


@dataclass(frozen=True)
class Obstacle:
    """A positive obstacle: a vertical cylinder (``radius_m``) or a box (``length_m`` x ``width_m``)."""

    kind: str
    x_m: float
    y_m: float
    yaw_rad: float
    shape: str
    height_m: float
    radius_m: float = 0.0
    length_m: float = 0.0
    width_m: float = 0.0
    footprint: Polygon | None = None


@dataclass(frozen=True)
class Hole:
    polygon: Polygon
    depth_m: float


@dataclass(frozen=True)
class Ramp:
    """A curb cut: ``polygon`` (4 corners) whose top rises linearly from 0 at ``low`` to ``high``."""

    polygon: Polygon
    corners_xyz: np.ndarray
    """(4, 3): the quad's corners with their top heights, counter-clockwise."""
    origin_xy: np.ndarray
    direction_xy: np.ndarray
    """Unit vector along which the top rises, from the street edge of the ramp."""
    length_m: float
    height_m: float

    def top_z(self, x, y):
        """Height (m) of the ramp's top above (x, y), extended beyond its quad (0 before, height after)."""
        ox, oy = self.origin_xy
        along = (x - ox) * self.direction_xy[0] + (y - oy) * self.direction_xy[1]
        return self.height_m * np.clip(along / self.length_m, 0.0, 1.0)


def _rect(cx: float, cy: float, heading: float, length: float, width: float) -> Polygon:
    c, s = math.cos(heading), math.sin(heading)
    pts = [(u, v) for u, v in ((0.5, 0.5), (-0.5, 0.5), (-0.5, -0.5), (0.5, -0.5))]
    return Polygon([(cx + c * u * length - s * v * width, cy + s * u * length + c * v * width) for u, v in pts])


def station_on(path_xy, seg_dir, seg_len, s0, closed: bool, x, y) -> tuple[np.ndarray, np.ndarray]:
    """(arc length s, signed lateral offset + left) of points (x, y) relative to the polyline ``path_xy``
    with unit segment directions ``seg_dir``, lengths ``seg_len`` and start arc lengths ``s0``."""
    pts = np.stack(np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float)), axis=-1)
    flat = pts.reshape(-1, 2)
    a = path_xy[:-1]
    rel = flat[:, None, :] - a[None, :, :]
    u = np.clip(np.einsum("psk,sk->ps", rel, seg_dir), 0.0, seg_len[None, :])
    foot = a[None] + u[..., None] * seg_dir[None]
    dist = np.linalg.norm(flat[:, None, :] - foot, axis=2)
    k = np.argmin(dist, axis=1)
    idx = np.arange(len(flat))
    d = dist[idx, k]
    uk = u[idx, k]
    tangent = seg_dir[k].copy()
    # at a vertex use the bisecting tangent so the side is right on both sides of a corner
    at_start = uk <= 1e-9
    at_end = uk >= seg_len[k] - 1e-9
    prev_k = np.where(k > 0, k - 1, len(seg_len) - 1 if closed else 0)
    next_k = np.where(k < len(seg_len) - 1, k + 1, 0 if closed else k)
    tangent[at_start] += seg_dir[prev_k[at_start]]
    tangent[at_end] += seg_dir[next_k[at_end]]
    r = flat - foot[idx, k]
    side = np.sign(tangent[:, 0] * r[:, 1] - tangent[:, 1] * r[:, 0])
    s = s0[k] + uk
    shape = pts.shape[:-1]
    return s.reshape(shape), (side * d).reshape(shape)


def robust_union(parts: list[BaseGeometry]) -> BaseGeometry:
    """The union of ``parts``. GEOS's floating-point overlay can fail on edges shared to the last bits (city
    seed 4589: the union of a sidewalk and the flush verge beside it came out as the verge alone, and the
    chair fell through the missing ground at t = 0.1 s); then the union snapped to a 1 nm grid is used.
    Where the two agree the plain one is kept: a world the overlay does not fail on is unchanged."""
    plain = shapely.union_all(parts)
    snapped = shapely.union_all(parts, grid_size=1e-9)
    return plain if abs(plain.area - snapped.area) <= 1e-6 * max(snapped.area, 1.0) else snapped


class Layout:
    """The world's geometry. Build with ``Layout(path_xy, conf)``."""

    def __init__(self, path_xy: np.ndarray, conf: WorldConf | None = None):
        self.conf = conf or WorldConf()
        xy = np.asarray(path_xy, dtype=float)
        if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2 or not np.all(np.isfinite(xy)):
            raise WorldError(f"path must be a finite (N>=2, 2) array of ENU metres, got shape {xy.shape}")
        keep = np.concatenate([[True], np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-6])
        xy = xy[keep]
        self.closed = len(xy) >= 4 and float(np.linalg.norm(xy[0] - xy[-1])) <= self.conf.closed_tolerance_m
        if self.closed:
            xy[-1] = xy[0]
        if len(xy) < 2:
            raise WorldError("path has fewer than two distinct points")
        self.path_xy = xy
        seg = np.diff(xy, axis=0)
        self._seg_len = np.linalg.norm(seg, axis=1)
        self._seg_dir = seg / self._seg_len[:, None]
        self._s0 = np.concatenate([[0.0], np.cumsum(self._seg_len)])
        self.length_m = float(self._s0[-1])
        self.line = LineString(xy)

        sw = self.conf.sidewalk
        self.curb_top_z_m = sw.curb_drop_m
        self.street_z_m = 0.0
        half = 0.5 * sw.width_m
        self.right_edge_type: EdgeType = sw.right_edge
        self.left_edge_type: EdgeType = sw.left_edge
        self.left_edge = LineString(self.offset_polyline(+half))
        self.right_edge = LineString(self.offset_polyline(-half))
        self.sidewalk_full = self._buffer(half)

        self.crossing_cuts: list[Polygon] = []
        self.crossing_streets: list[Polygon] = []
        self.ramps: list[Ramp] = []
        for c in self.conf.crossings:
            self._add_crossing(c.s_m, c.street_width_m, c.ramp_length_m)
        cut = shapely.union_all(self.crossing_cuts) if self.crossing_cuts else Polygon()

        self.holes = [self._make_hole(h) for h in self.conf.holes]
        hole_union = shapely.union_all([h.polygon for h in self.holes]) if self.holes else Polygon()
        self.hole_union = hole_union

        self.walls: list[Polygon] = []
        sides: list[BaseGeometry] = []
        for sign, kind in ((+1, self.left_edge_type), (-1, self.right_edge_type)):
            if kind == "flush":
                sides.append(self._strip(half, half + sw.verge_width_m, sign))
            elif kind == "wall":
                inner = half + sw.wall_gap_m
                wall = self._strip(inner, inner + sw.wall_thickness_m, sign)
                self.walls.append(self._clean(wall.difference(cut)))
                sides.append(self._strip(half, inner + sw.wall_thickness_m, sign))
        if sw.end_apron_m > 0.0 and not self.closed:
            sides.extend(self._end_aprons(half, sw))
        self.verges = self._clean(robust_union(sides).difference(cut)) if sides else Polygon()
        self.sidewalk = self._clean(self.sidewalk_full.difference(cut).difference(hole_union))
        """The walkable sidewalk top at the curb height (ramps and holes excluded)."""
        self.raised = self._clean(robust_union([self.sidewalk_full, self.verges]).difference(cut))
        """Everything at the curb height (sidewalk + verges + wall bases), holes not removed."""
        self.obstacles = [self._make_obstacle(o) for o in self.conf.obstacles]
        self.trees_xy = np.array([[o.x_m, o.y_m] for o in self.obstacles if o.kind == "tree"]).reshape(-1, 2)
        self._walls_union = shapely.union_all(self.walls) if self.walls else None
        for g in (self.raised, *(h.polygon for h in self.holes), *(r.polygon for r in self.ramps)):
            shapely.prepare(g)  # ground_z's point queries, every control tick near a curb cut
        self._cut_boxes = [c.bounds for c in self.crossing_cuts]

    # -- construction helpers ----------------------------------------------------------------
    @staticmethod
    def _clean(geom: BaseGeometry) -> BaseGeometry:
        geom = shapely.make_valid(geom)
        polys = [g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon) and g.area > 1e-9]
        return shapely.union_all(polys) if polys else Polygon()

    def _end_aprons(self, half: float, sw) -> list[Polygon]:
        """Level ground ``sw.end_apron_m`` long past both ends of an open path, as wide as the sidewalk
        plus its flush verges."""
        wl = half + (sw.verge_width_m if sw.left_edge == "flush" else 0.0)
        wr = half + (sw.verge_width_m if sw.right_edge == "flush" else 0.0)
        out = []
        for end, inner, sign in ((self.path_xy[0], self.path_xy[1], -1.0), (self.path_xy[-1], self.path_xy[-2], 1.0)):
            d = (end - inner) / max(float(np.linalg.norm(end - inner)), 1e-12)  # outward
            left = sign * np.array([-d[1], d[0]])  # the path's left (travel runs against d at the start)
            far = end + d * sw.end_apron_m
            out.append(Polygon([end + left * wl, far + left * wl, far - left * wr, end - left * wr]))
        return out

    def _buffer(self, d: float) -> BaseGeometry:
        geom = shapely.LinearRing(self.path_xy) if self.closed else self.line
        return geom.buffer(d, join_style="mitre", cap_style="flat", mitre_limit=10.0)

    def offset_polyline(self, d: float) -> np.ndarray:
        """The path offset by ``d`` metres to its left (d < 0: right), mitred corners, (N, 2)."""
        xy, t = self.path_xy, self._seg_dir
        normals = np.stack([-t[:, 1], t[:, 0]], axis=1)
        out = np.empty_like(xy)
        n = len(xy)
        for i in range(n):
            if self.closed and i in (0, n - 1):
                a, b = normals[-1], normals[0]
            else:
                a = normals[max(i - 1, 0)]
                b = normals[min(i, len(normals) - 1)]
            m = a + b
            m /= np.linalg.norm(m)
            cos_half = max(float(m @ a), 0.1)
            out[i] = xy[i] + m * d / cos_half
        return out

    def _strip(self, a: float, b: float, sign: int) -> BaseGeometry:
        """The band between offsets ``a`` and ``b`` (0 <= a < b) on one side (+1 left, -1 right)."""
        outer = self.offset_polyline(sign * b)
        if self.closed:
            band = Polygon(outer).symmetric_difference(Polygon(self.path_xy))
        else:
            band = Polygon(np.vstack([self.path_xy, outer[::-1]]))
        band = shapely.make_valid(band).intersection(self._buffer(b))
        return self._clean(band.difference(self._buffer(a)))

    def _segment_at(self, s_m: float) -> int:
        if not 0.0 <= s_m <= self.length_m:
            raise WorldError(f"arc length {s_m} m is off the path (0 to {self.length_m:.2f} m)")
        return int(min(np.searchsorted(self._s0, s_m, side="right") - 1, len(self._seg_len) - 1))

    def point_at(self, s_m: float, lateral_m: float = 0.0) -> tuple[float, float, float]:
        """(x, y, heading) of the point ``lateral_m`` to the left of the path at arc length ``s_m``."""
        i = self._segment_at(s_m)
        t = self._seg_dir[i]
        base = self.path_xy[i] + t * (s_m - self._s0[i])
        return (
            float(base[0] - t[1] * lateral_m),
            float(base[1] + t[0] * lateral_m),
            math.atan2(float(t[1]), float(t[0])),
        )

    def _add_crossing(self, s_m: float, street_w: float, ramp_len: float) -> None:
        half_span = 0.5 * street_w + ramp_len
        i = self._segment_at(s_m)
        corner = 0.5 * self.conf.sidewalk.width_m
        lo = self._s0[i] + (corner if self.closed or i > 0 else 0.0)
        hi = self._s0[i + 1] - (corner if self.closed or i < len(self._seg_len) - 1 else 0.0)
        if s_m - half_span < lo or s_m + half_span > hi:
            raise WorldError(f"crossing at s = {s_m} m (+-{half_span} m) does not fit on one straight segment")
        x, y, heading = self.point_at(s_m)
        sw = self.conf.sidewalk
        across = sw.width_m + 2 * (sw.verge_width_m + sw.wall_gap_m + sw.wall_thickness_m) + 2.0
        self.crossing_cuts.append(_rect(x, y, heading, 2 * half_span, across))
        self.crossing_streets.append(_rect(x, y, heading, street_w, across))
        t = np.array([math.cos(heading), math.sin(heading)])
        n = np.array([-t[1], t[0]])
        h, half_w = self.curb_top_z_m, 0.5 * sw.width_m
        for sgn in (+1, -1):
            start = np.array([x, y]) + sgn * t * 0.5 * street_w
            end = start + sgn * t * ramp_len
            quad = [(start - n * half_w, 0.0), (end - n * half_w, h), (end + n * half_w, h), (start + n * half_w, 0.0)]
            if sgn < 0:
                quad = quad[::-1]
            corners = np.array([[q[0][0], q[0][1], q[1]] for q in quad])
            self.ramps.append(Ramp(Polygon(corners[:, :2]), corners, start, sgn * t, ramp_len, h))

    def _make_hole(self, h) -> Hole:
        if h.depth_m > self.curb_top_z_m + 1e-9:
            raise WorldError(f"hole depth {h.depth_m} m exceeds the curb drop {self.curb_top_z_m} m")
        x, y, heading = self.point_at(h.s_m, h.lateral_m)
        poly = _rect(x, y, heading + h.yaw_rad, h.length_m, h.width_m)
        if not self.sidewalk_full.contains(poly):
            raise WorldError(f"hole at s = {h.s_m} m, lateral {h.lateral_m} m is not inside the sidewalk")
        return Hole(poly, h.depth_m)

    def _make_obstacle(self, o) -> Obstacle:
        shape, dims, height = OBSTACLE_SIZES[o.kind]
        x, y, heading = self.point_at(o.s_m, o.lateral_m)
        yaw = heading + o.yaw_rad
        height = o.height_m or height
        if shape == "cylinder":
            r = o.radius_m or dims[0]
            return Obstacle(o.kind, x, y, yaw, shape, height, radius_m=r, footprint=Point(x, y).buffer(r, 16))
        length, width = o.length_m or dims[0], o.width_m or dims[1]
        return Obstacle(
            o.kind, x, y, yaw, shape, height, length_m=length, width_m=width, footprint=_rect(x, y, yaw, length, width)
        )

    # -- queries (all accept floats or arrays) -------------------------------------------------
    def station(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(arc length s, signed lateral offset + left) of points relative to the path centreline."""
        return station_on(self.path_xy, self._seg_dir, self._seg_len, self._s0, self.closed, x, y)

    def lateral_position(self, x, y):
        """Signed offset (m) from the path centreline, + left."""
        lat = self.station(x, y)[1]
        return float(lat) if np.ndim(lat) == 0 else lat

    def edge_margins(self, x, y):
        """(to_right_edge_m, to_left_edge_m): distance to each sidewalk edge line, < 0 beyond it."""
        lat = np.asarray(self.station(x, y)[1])
        xa, ya = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        inside = shapely.intersects_xy(self.sidewalk_full, xa, ya)
        pts = shapely.points(xa, ya)
        to_r = shapely.distance(self.right_edge, pts)
        to_l = shapely.distance(self.left_edge, pts)
        to_r = np.where(~inside & (lat < 0), -to_r, to_r)
        to_l = np.where(~inside & (lat > 0), -to_l, to_l)
        if np.ndim(to_r) == 0:
            return float(to_r), float(to_l)
        return to_r, to_l

    def surface_z(self, x, y):
        """Height (m) of the walkable surface the chair should be on at (x, y), extended off the sidewalk.

        The curb top everywhere, except 0 in a crossing street and the ramp height on a curb cut; a
        wheel well below this has dropped off a curb or into a hole.
        """
        xa, ya = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        z = np.full(xa.shape, self.curb_top_z_m)
        for street in self.crossing_streets:
            z = np.where(shapely.intersects_xy(street, xa, ya), self.street_z_m, z)
        for ramp in self.ramps:
            z = np.where(shapely.intersects_xy(ramp.polygon, xa, ya), ramp.top_z(xa, ya), z)
        return float(z) if z.ndim == 0 else z

    def ground_z(self, x, y):
        """Height (m) of the physical surface at (x, y), what the world builder extrudes: the curb top on
        the sidewalk, verges and wall bases, a hole's floor, a ramp's top, 0 (the street plane)
        elsewhere. Unlike :meth:`surface_z` it does not say where the chair should be."""
        xa, ya = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        z = np.where(shapely.contains_xy(self.raised, xa, ya), self.curb_top_z_m, 0.0)
        for hole in self.holes:
            z = np.where(shapely.contains_xy(hole.polygon, xa, ya), self.curb_top_z_m - hole.depth_m, z)
        for ramp in self.ramps:
            z = np.where(shapely.contains_xy(ramp.polygon, xa, ya), ramp.top_z(xa, ya), z)
        return float(z) if z.ndim == 0 else z

    def near_curb_cut(self, x: float, y: float, margin_m: float = 2.0) -> bool:
        """True when (x, y) lies within ``margin_m`` (m, per axis) of a crossing's curb-cut rectangle."""
        return any(
            x0 - margin_m <= x <= x1 + margin_m and y0 - margin_m <= y <= y1 + margin_m
            for x0, y0, x1, y1 in self._cut_boxes
        )

    def on_sidewalk(self, x, y):
        """True where (x, y) is on the walkable sidewalk or a ramp (not in a hole, not in the street)."""
        xa, ya = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        ok = shapely.contains_xy(self.sidewalk, xa, ya)
        for ramp in self.ramps:
            ok |= shapely.contains_xy(ramp.polygon, xa, ya)
        return ok

    def in_hole(self, x, y):
        xa, ya = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        return shapely.contains_xy(self.hole_union, xa, ya) if self.holes else np.zeros(xa.shape, bool)

    def hole_distance(self, x, y):
        """Horizontal distance (m) from each (x, y) to the nearest hole (0 over one; inf without holes)."""
        xa, ya = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        if not self.holes:
            return np.full(xa.shape, np.inf)
        return shapely.distance(self.hole_union, shapely.points(xa, ya))

    def shadow_at(self, x, y):
        """GPS shadowing in [0, 1] at (x, y): 0 open sky, 1 fully masked (trees and building walls).

        Each tree within its canopy radius multiplies the clear sky by 1 - strength (1 - d / radius),
        in layout order; a building wall by 1 - strength exp(-d / decay). Distances to all trees are
        one array operation; a scalar point (the env's 5 Hz query) multiplies the factors as floats.
        """
        c = self.conf.shadow
        trees = self.trees_xy
        if isinstance(x, float | int) and isinstance(y, float | int):
            return self._shadow_scalar(float(x), float(y))
        xa, ya = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        clear = np.ones(xa.shape)
        if len(trees):
            d = np.hypot(xa[..., None] - trees[:, 0], ya[..., None] - trees[:, 1])
            f = 1.0 - c.tree_strength * np.clip(1.0 - d / c.tree_canopy_radius_m, 0.0, 1.0)
            for j in range(len(trees)):
                clear *= f[..., j]
        if self._walls_union is not None:
            d = shapely.distance(self._walls_union, shapely.points(xa, ya))
            clear *= 1.0 - c.wall_strength * np.exp(-d / c.wall_decay_m)
        out = 1.0 - clear
        return float(out) if out.ndim == 0 else out

    def _shadow_scalar(self, x: float, y: float) -> float:
        """``shadow_at`` of one point, with the same operations on floats."""
        c = self.conf.shadow
        clear = 1.0
        if len(self.trees_xy):
            strength, radius = c.tree_strength, c.tree_canopy_radius_m
            for d in np.hypot(x - self.trees_xy[:, 0], y - self.trees_xy[:, 1]).tolist():
                clear *= 1.0 - strength * min(max(1.0 - d / radius, 0.0), 1.0)
        if self._walls_union is not None:
            d = shapely.distance(self._walls_union, shapely.Point(x, y))
            clear *= 1.0 - c.wall_strength * float(np.exp(-d / c.wall_decay_m))
        return 1.0 - clear

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of everything laid out."""
        return tuple(shapely.union_all([self.raised, *self.walls, self.sidewalk_full]).bounds)
