"""GPX routes (§2.5-2.6), route segments and turns (§2.14-2.16), transposition onto the sidewalk (§2.17).

``load_gpx`` reads GPX 1.0/1.1 (routes with Garmin ``gpxx:rpt`` shaping points, tracks, waypoints)
safely: the bytes are first streamed through defusedxml with entity declarations, external
references, deep nesting and huge element counts refused (XML bombs, XXE), then handed to gpxpy.
A :class:`Route` is a lat/lon polyline with geodesic segment lengths and bearings (GeographicLib via
``classic.gps.geo``), turn angles (+ = turn right, §2.16), its local ENU frame, densification to a
waypoint spacing and the sidewalk offset. Lengths in metres, bearings/turns in degrees.
"""

from __future__ import annotations

import io
import itertools
import logging
import math
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import NamedTuple

import gpxpy
import gpxpy.gpx
import numpy as np
from defusedxml import DefusedXmlException
from defusedxml.ElementTree import DefusedXMLParser
from shapely.geometry import LineString

from classic.errors import RouteError, WheelnavError
from classic.gps import geo

log = logging.getLogger(__name__)

DEFAULT_MAX_BYTES = 50 * 1024 * 1024
"""Largest GPX file ``load_gpx`` reads (bytes)."""
MAX_XML_DEPTH = 64
"""Deepest element nesting accepted (real GPX files with extensions stay under ~10)."""
MAX_XML_ELEMENTS = 5_000_000
"""Most XML elements accepted in one file (bounds the memory gpxpy needs)."""
DUPLICATE_TOL_M = 1e-3
"""Consecutive points closer than this are duplicates; the later one is dropped."""
CLOSED_TOL_M = 0.5
"""A route whose last point is within this of its first (and has >= 3 distinct vertices) is closed."""
KINDS = ("auto", "route", "track", "waypoints")

# Thesis scenario routes (§3.8 tests 2-4), placed at the thesis' fixed GPS test point (§2.10).
THESIS_POINT_DEG = (45.50231, -73.62751)
THESIS_SQUARE_PERIMETER_M = 122.3
THESIS_LINE_LENGTH_M = 45.14
THESIS_FIRST_BEARING_DEG = 330.0


class Segment(NamedTuple):
    """One route segment: geodesic length (m) and initial bearing (deg clockwise from north, [0, 360))."""

    length_m: float
    bearing_deg: float


def wrap_turn_deg(angle_deg):
    """Wrap degrees to (-180, 180] (floats or arrays)."""
    a = np.mod(np.asarray(angle_deg, dtype=float) + 180.0, 360.0) - 180.0
    a = np.where(a <= -180.0, a + 360.0, a)
    return float(a) if a.ndim == 0 else a


@dataclass(frozen=True, eq=False)
class Route:
    """A route: WGS84 polyline ``lat_deg``/``lon_deg`` (N >= 2, no zero-length segment) and a name.

    ``datum_deg`` is the (lat, lon) origin of ``frame``/``xy_m``; ``None`` means the first point.
    Offset and densified routes keep their parent's datum, so all share one metric frame.
    ``dropped_duplicates`` counts consecutive duplicate points the loader removed.
    """

    lat_deg: np.ndarray
    lon_deg: np.ndarray
    name: str = ""
    datum_deg: tuple[float, float] | None = None
    dropped_duplicates: int = 0

    def __post_init__(self) -> None:
        lat = np.array(self.lat_deg, dtype=float).reshape(-1)
        lon = np.array(self.lon_deg, dtype=float).reshape(-1)
        if lat.shape != lon.shape:
            raise RouteError(f"route {self.name!r}: {lat.size} latitudes but {lon.size} longitudes")
        _check_range(lat, lon, f"route {self.name!r}")
        if lat.size < 2:
            raise RouteError(f"route {self.name!r} has {lat.size} point(s); a route needs at least 2")
        lat.setflags(write=False)
        lon.setflags(write=False)
        object.__setattr__(self, "lat_deg", lat)
        object.__setattr__(self, "lon_deg", lon)
        if self.datum_deg is not None:
            d_lat, d_lon = (float(v) for v in self.datum_deg)
            _check_range(np.array([d_lat]), np.array([d_lon]), f"route {self.name!r} datum")
            object.__setattr__(self, "datum_deg", (d_lat, d_lon))
        for k, inv in enumerate(self._geodesics):
            if inv.distance_m < DUPLICATE_TOL_M:
                raise RouteError(f"route {self.name!r}: segment {k} has zero length (duplicate points)")

    def __len__(self) -> int:
        return int(self.lat_deg.size)

    def __repr__(self) -> str:
        return f"Route({self.name!r}, {len(self)} points, {self.total_length_m:.2f} m)"

    @cached_property
    def _geodesics(self) -> list[geo.Inverse]:
        lat, lon = self.lat_deg, self.lon_deg
        return [geo.inverse(lat[k], lon[k], lat[k + 1], lon[k + 1]) for k in range(lat.size - 1)]

    @cached_property
    def frame(self) -> geo.EnuFrame:
        """Local ENU frame (x east, y north, m) about the datum (by default the first point)."""
        lat0, lon0 = self.datum_deg or (self.lat_deg[0], self.lon_deg[0])
        return geo.EnuFrame(lat0, lon0)

    @cached_property
    def xy_m(self) -> np.ndarray:
        """Points in the ENU frame, shape (N, 2), metres (read-only)."""
        x, y = self.frame.to_local(self.lat_deg, self.lon_deg)
        xy = np.column_stack([x, y])
        xy.setflags(write=False)
        return xy

    @cached_property
    def segments(self) -> list[Segment]:
        """Geodesic length (m) and initial bearing (deg) of each of the N-1 segments (§2.15)."""
        return [Segment(g.distance_m, g.azi1_deg) for g in self._geodesics]

    @cached_property
    def turns_deg(self) -> np.ndarray:
        """Turn at each interior vertex, N-2 values in (-180, 180] deg, + = turn right (§2.16).

        Measured on the ellipsoid: outgoing initial azimuth minus incoming final azimuth.
        """
        g = self._geodesics
        t = np.array([wrap_turn_deg(g[k + 1].azi1_deg - g[k].azi2_deg) for k in range(len(g) - 1)])
        t.setflags(write=False)
        return t

    @property
    def closing_turn_deg(self) -> float | None:
        """For a closed route, the turn at the start vertex from the last segment into the first."""
        if not self.closed:
            return None
        return wrap_turn_deg(self._geodesics[0].azi1_deg - self._geodesics[-1].azi2_deg)

    @cached_property
    def total_length_m(self) -> float:
        """Sum of the geodesic segment lengths, metres."""
        return float(sum(g.distance_m for g in self._geodesics))

    @cached_property
    def closed(self) -> bool:
        """True when the last point is within ``CLOSED_TOL_M`` of the first and N >= 4 (a loop)."""
        gap = geo.distance_m(self.lat_deg[0], self.lon_deg[0], self.lat_deg[-1], self.lon_deg[-1])
        return len(self) >= 4 and gap <= CLOSED_TOL_M

    def densify(self, spacing_m: float) -> np.ndarray:
        """ENU points (M, 2) m, each segment cut into equal steps of at most ``spacing_m``; keeps vertices."""
        if not (math.isfinite(spacing_m) and spacing_m > 0.0):
            raise RouteError(f"spacing must be a positive number of metres, got {spacing_m!r}")
        xy = self.xy_m
        parts = []
        for a, b in itertools.pairwise(xy):
            n = max(1, math.ceil(np.hypot(*(b - a)) / spacing_m - 1e-9))
            parts.append(a + np.outer(np.arange(n) / n, b - a))
        parts.append(xy[-1:])
        return np.vstack(parts)

    def densified(self, spacing_m: float) -> Route:
        """This route with the points of :meth:`densify` (same datum and name)."""
        lat0, lon0 = self.frame.lat0_deg, self.frame.lon0_deg
        return Route.from_local(self.densify(spacing_m), lat0, lon0, self.name)

    def offset(self, side: str = "right", offset_m: float = 1.0, mitre_limit: float = 5.0) -> Route:
        """The route transposed onto the ``side`` sidewalk, ``offset_m`` metres from the centreline (§2.17).

        Interpretation of Fig 2.20: A, B, C, D are the GPX vertices (centreline), A_r ... D_r the
        vertices of the reference path on the sidewalk. Each transposed segment is parallel to its
        centreline segment at the lateral distance ``offset_m``; at a corner the two parallels meet
        (mitre join), so V_r lies on the corner's bisector at |VV_r| = offset_m / cos(turn/2).
        Θ at a vertex is the angle between VV_r and the segment considered (measured at that vertex,
        pointing along the segment). Projecting VV_r on the segment gives the thesis' formulas:
        A_rB_r = AB − AA_r·cosΘ1 − BB_r·cosΘ2, i.e. a segment shrinks by offset_m·tan(turn/2) at each
        corner on the inside of the turn and grows by as much on the outside; on a street grid
        (right angles) the projection on the crossing street is |VV_r|·sinΘ, hence the thesis'
        B_rC_r = BC − BB_r·sinΘ2 + CC_r·sinΘ3 (its "A_rC_r" is a typo) and C_rD_r = CD − C_rC·cosΘ3.
        The ends of an open route are offset perpendicularly (cosΘ = 0: no length change there); a
        closed route is mitred at its start/end vertex too. Computed with shapely's mitre
        ``offset_curve`` in the metric ENU frame, then mapped back to lat/lon through the frame.
        Corners sharper than ``mitre_limit`` (mitre length / offset) are bevelled (two vertices).
        """
        if side not in ("right", "left"):
            raise RouteError(f"side must be 'right' or 'left', got {side!r}")
        if not (math.isfinite(offset_m) and offset_m > 0.0):
            raise RouteError(f"offset must be a positive number of metres, got {offset_m!r}")
        dist = -offset_m if side == "right" else offset_m  # shapely: positive = left of the direction
        xy = np.asarray(self.xy_m)
        if self.closed:
            out = _offset_ring(xy[:-1], dist, mitre_limit)
        else:
            out = _offset_coords(LineString(xy), dist, mitre_limit)
        lat, lon = self.frame.to_geodetic(out[:, 0], out[:, 1])
        datum = (self.frame.lat0_deg, self.frame.lon0_deg)
        return _build(lat, lon, f"{self.name} ({side} {offset_m:g} m)", datum, warn_what="offset route")

    @classmethod
    def from_local(cls, xy_m, datum_lat: float, datum_lon: float, name: str = "") -> Route:
        """Route from ENU points (N, 2) in metres about the datum; consecutive duplicates are dropped."""
        xy = np.asarray(xy_m, dtype=float)
        if xy.ndim != 2 or xy.shape[1] != 2 or not np.all(np.isfinite(xy)):
            raise RouteError(f"route {name!r}: local points must be a finite (N, 2) array, got {xy.shape}")
        try:
            frame = geo.EnuFrame(datum_lat, datum_lon)
        except WheelnavError as exc:
            raise RouteError(f"route {name!r}: bad datum: {exc}") from exc
        lat, lon = frame.to_geodetic(xy[:, 0], xy[:, 1])
        return _build(np.atleast_1d(lat), np.atleast_1d(lon), name, (frame.lat0_deg, frame.lon0_deg))


def _check_range(lat: np.ndarray, lon: np.ndarray, what: str) -> None:
    bad = ~(np.isfinite(lat) & np.isfinite(lon) & (np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0))
    if np.any(bad):
        k = int(np.argmax(bad))
        raise RouteError(f"{what}: point {k} lat={lat[k]!r} lon={lon[k]!r} outside [-90, 90] x [-180, 180]")


def _build(lat, lon, name: str, datum=None, warn_what: str = "") -> Route:
    """Route from lat/lon arrays after dropping consecutive duplicates (logged)."""
    lat = np.asarray(lat, dtype=float).reshape(-1)
    lon = np.asarray(lon, dtype=float).reshape(-1)
    _check_range(lat, lon, f"route {name!r}")
    keep = [0] if lat.size else []
    for k in range(1, lat.size):
        j = keep[-1]
        if geo.distance_m(lat[j], lon[j], lat[k], lon[k]) >= DUPLICATE_TOL_M:
            keep.append(k)
    dropped = lat.size - len(keep)
    if dropped:
        log.info("%s %r: dropped %d consecutive duplicate point(s)", warn_what or "route", name, dropped)
    if len(keep) < 2:
        raise RouteError(f"route {name!r} has {len(keep)} distinct point(s); a route needs at least 2")
    return Route(lat[keep], lon[keep], name, datum, dropped)


def _offset_coords(line: LineString, dist: float, mitre_limit: float) -> np.ndarray:
    curve = line.offset_curve(dist, join_style="mitre", mitre_limit=mitre_limit)
    if curve.is_empty or curve.geom_type != "LineString":
        raise RouteError(f"offset of {abs(dist):g} m is too large for this route (the offset path breaks up)")
    return np.array(curve.coords, dtype=float)


def _left_normal(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    u = (b - a) / np.hypot(*(b - a))
    return np.array([-u[1], u[0]])


def _on_parallel(p0: np.ndarray, p1: np.ndarray, a: np.ndarray, b: np.ndarray, dist: float) -> bool:
    """True when segment p0p1 runs along ab, on the parallel at signed distance ``dist`` (left +)."""
    n = _left_normal(a, b)
    tol = 1e-6 * max(1.0, abs(dist))
    return bool(abs((p0 - a) @ n - dist) < tol and abs((p1 - a) @ n - dist) < tol and (p1 - p0) @ (b - a) > 0)


def _offset_ring(ring: np.ndarray, dist: float, mitre_limit: float) -> np.ndarray:
    """Mitred offset of a closed ring (without the repeated first vertex), from the start's join to itself.

    GEOS's offset of a *closed* line drops corners on the outside (GEOS 3.14), so the ring is opened:
    shapely offsets r0 .. r[n-1] .. middle of the closing side, and the start's join is the
    intersection of the first and last offset lines (mitre), or a bevel beyond ``mitre_limit``.
    """
    line = np.vstack([ring, (ring[-1] + ring[0]) / 2.0])
    pts = _offset_coords(LineString(line), dist, mitre_limit)
    a0, a1, b0, b1 = pts[0], pts[1], pts[-2], pts[-1]
    if not (_on_parallel(a0, a1, ring[0], ring[1], dist) and _on_parallel(b0, b1, ring[-1], ring[0], dist)):
        raise RouteError(f"offset of {abs(dist):g} m is too large for the sides at the start of this route")
    u, v = a1 - a0, b1 - b0
    cross = u[0] * v[1] - u[1] * v[0]
    if abs(cross) <= 1e-12 * np.hypot(*u) * np.hypot(*v):  # straight through the start (or a U-turn)
        join = a0 if u @ v > 0 else None
    else:
        t = ((b0 - a0)[0] * v[1] - (b0 - a0)[1] * v[0]) / cross  # a0 + t u = b0 + s v
        join = a0 + t * u
        if np.hypot(*(join - ring[0])) > mitre_limit * abs(dist):
            join = None
    if join is None:  # bevel: end on the last side's parallel, then close to the first side's
        end = ring[0] + dist * _left_normal(ring[-1], ring[0])
        return np.vstack([a0, pts[1:-1], end, a0])
    return np.vstack([join, pts[1:-1], join])


# ---------------------------------------------------------------------------------------------- GPX


class _SafetyTarget:
    """TreeBuilder-like target that builds nothing: counts elements, bounds depth, records the root tag."""

    def __init__(self, max_depth: int, max_elements: int):
        self.max_depth, self.max_elements = max_depth, max_elements
        self.depth = self.count = 0
        self.root_tag: str | None = None

    def start(self, tag, attrib) -> None:
        self.depth += 1
        self.count += 1
        if self.root_tag is None:
            self.root_tag = tag
        if self.depth > self.max_depth:
            raise RouteError(f"XML nested deeper than {self.max_depth} elements: not a GPX file")
        if self.count > self.max_elements:
            raise RouteError(f"more than {self.max_elements} XML elements: file too large to load")

    def end(self, tag) -> None:
        self.depth -= 1

    def data(self, data) -> None:
        pass

    def close(self) -> str | None:
        return self.root_tag


def _local_name(tag: str) -> str:
    """'{ns}rpt', 'gpxx:rpt' and 'rpt' all give 'rpt'."""
    return tag.rsplit("}", 1)[-1].rsplit(":", 1)[-1]


def check_xml_safety(
    data: bytes, source: str = "<bytes>", max_depth: int = MAX_XML_DEPTH, max_elements: int = MAX_XML_ELEMENTS
) -> str:
    """Stream ``data`` through defusedxml (no entities, no external references); return the root tag.

    Raises :class:`RouteError` for unsafe or malformed XML. Memory stays bounded: no tree is built.
    """
    target = _SafetyTarget(max_depth, max_elements)
    parser = DefusedXMLParser(target=target, forbid_dtd=False, forbid_entities=True, forbid_external=True)
    try:
        view = memoryview(data)
        for start in range(0, len(data), 1 << 20):
            parser.feed(bytes(view[start : start + (1 << 20)]))
        root = parser.close()
    except RouteError as exc:
        raise RouteError(f"{source}: {exc}") from None
    except DefusedXmlException as exc:
        raise RouteError(
            f"{source}: unsafe XML refused ({type(exc).__name__}: entity declarations and "
            f"external references are not allowed in GPX)"
        ) from None
    except Exception as exc:  # expat ParseError, unknown encodings...: all mean "not readable XML"
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise RouteError(f"{source}: not well-formed XML ({msg})") from None
    if root is None:
        raise RouteError(f"{source}: empty XML document")
    return root


_DECL_ENCODING = re.compile(rb"""^\s*<\?xml[^>]*?encoding\s*=\s*["']([A-Za-z][A-Za-z0-9._-]*)["']""")


def _decode(data: bytes, source: str) -> str:
    """XML bytes -> text, following the BOM or the declaration's encoding (default UTF-8)."""
    boms = (
        (b"\xef\xbb\xbf", "utf-8-sig"),
        (b"\xff\xfe\x00\x00", "utf-32"),
        (b"\x00\x00\xfe\xff", "utf-32"),
        (b"\xff\xfe", "utf-16"),
        (b"\xfe\xff", "utf-16"),
    )
    codec = next((c for bom, c in boms if data.startswith(bom)), None)
    if codec is None:
        m = _DECL_ENCODING.match(data[:512])
        codec = m.group(1).decode("ascii") if m else "utf-8"
    try:
        return data.decode(codec)
    except (LookupError, UnicodeError) as exc:
        raise RouteError(f"{source}: cannot decode as {codec}: {exc}") from None


def _read_capped(path, max_bytes: int) -> bytes:
    p = Path(path)
    try:
        with p.open("rb") as fh:  # chunked: read(max_bytes) would allocate max_bytes up front
            chunks, size = [], 0
            while size <= max_bytes and (chunk := fh.read(min(1 << 20, max_bytes + 1 - size))):
                chunks.append(chunk)
                size += len(chunk)
            data = b"".join(chunks)
    except FileNotFoundError:
        raise RouteError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise RouteError(f"{p}: is a directory, not a GPX file") from None
    except OSError as exc:
        raise RouteError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise RouteError(f"{p}: larger than the {max_bytes} byte limit for GPX files")
    return data


def load_gpx(path, kind: str = "auto", index: int | None = None, max_bytes: int = DEFAULT_MAX_BYTES) -> Route:
    """Read one route from a GPX 1.0/1.1 file. See :func:`parse_gpx` for ``kind`` and ``index``."""
    data = _read_capped(path, max_bytes)
    return parse_gpx(data, kind, index, source=str(path), default_name=Path(path).stem)


def parse_gpx(
    data: bytes, kind: str = "auto", index: int | None = None, source: str = "<bytes>", default_name: str = ""
) -> Route:
    """Route from GPX bytes.

    ``kind``: "route" (``rte/rtept``; the Garmin ``gpxx:RoutePointExtension/gpxx:rpt`` shaping points
    of each rtept are inserted, in order, between it and the next rtept), "track" (all non-empty
    segments of a ``trk``, joined), "waypoints" (all ``wpt`` in file order), or "auto" (a route if
    the file has one, else a track, else the waypoints). ``index`` picks the route/track in file
    order; ``None`` = the first one that has points (GPS logs often start with an empty track).
    Consecutive duplicate points (within ``DUPLICATE_TOL_M``; Garmin repeats a rtept as its first
    rpt, as in the thesis' Fig 2.2) are dropped and counted in ``Route.dropped_duplicates``.
    """
    if kind not in KINDS:
        raise RouteError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if not data.strip():
        raise RouteError(f"{source}: empty file")
    root = check_xml_safety(data, source)
    if _local_name(root) != "gpx":
        raise RouteError(f"{source}: not a GPX file (root element <{_local_name(root)}>, expected <gpx>)")
    text = _decode(data, source)
    try:
        gpx = gpxpy.parse(io.StringIO(text))
    except Exception as exc:  # gpxpy raises GPXException, ValueError... for bad field values
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise RouteError(f"{source}: invalid GPX: {msg}") from None
    if kind == "auto":
        kind = "route" if gpx.routes else "track" if gpx.tracks else "waypoints"
    if kind == "waypoints":
        pts = [(w.latitude, w.longitude) for w in gpx.waypoints]
        name = gpx.name or default_name
    else:
        items = gpx.routes if kind == "route" else gpx.tracks
        if not items:
            raise RouteError(f"{source}: the file has no {kind}")
        if index is None:
            index = next((k for k, it in enumerate(items) if _has_points(it)), 0)
        if not 0 <= index < len(items):
            raise RouteError(f"{source}: {kind} index {index} out of range (the file has {len(items)})")
        item = items[index]
        pts = _route_points(item, source) if kind == "route" else _track_points(item)
        name = item.name or default_name
    if not pts:
        raise RouteError(f"{source}: the {'waypoint list' if kind == 'waypoints' else kind} has no points")
    lat, lon = (np.array(v, dtype=float) for v in zip(*pts, strict=True))
    _check_range(lat, lon, f"{source} ({kind})")
    route = _build(lat, lon, name or "")
    log.info(
        "%s: %s %r, %d points (%d duplicates dropped), %.1f m",
        source,
        kind,
        route.name,
        len(route),
        route.dropped_duplicates,
        route.total_length_m,
    )
    return route


def _has_points(item) -> bool:
    return bool(item.points) if isinstance(item, gpxpy.gpx.GPXRoute) else any(s.points for s in item.segments)


def _route_points(rte: gpxpy.gpx.GPXRoute, source: str) -> list[tuple[float, float]]:
    pts = []
    for k, p in enumerate(rte.points):
        pts.append((p.latitude, p.longitude))
        for ext in p.extensions or ():
            if _local_name(str(ext.tag)) != "RoutePointExtension":
                continue
            for rpt in ext:
                if _local_name(str(rpt.tag)) != "rpt":
                    continue
                try:
                    pts.append((float(rpt.attrib["lat"]), float(rpt.attrib["lon"])))
                except (KeyError, ValueError):
                    raise RouteError(f"{source}: rtept {k}: gpxx:rpt without a valid lat/lon") from None
    return pts


def _track_points(trk: gpxpy.gpx.GPXTrack) -> list[tuple[float, float]]:
    pts = []
    for k, seg in enumerate(trk.segments):
        if not seg.points:
            log.debug("track %r: skipping empty segment %d", trk.name, k)
        pts.extend((p.latitude, p.longitude) for p in seg.points)
    return pts


def write_gpx(route: Route, path) -> None:
    """Write ``route`` as a GPX 1.1 ``<rte>`` (one rtept per point) with gpxpy."""
    gpx = gpxpy.gpx.GPX()
    gpx.creator = "wheelnav (classic.navigation.route.write_gpx)"
    rte = gpxpy.gpx.GPXRoute(name=route.name or None)
    rte.points.extend(
        gpxpy.gpx.GPXRoutePoint(float(a), float(b)) for a, b in zip(route.lat_deg, route.lon_deg, strict=True)
    )
    gpx.routes.append(rte)
    Path(path).write_text(gpx.to_xml(version="1.1"), encoding="utf-8")


# ----------------------------------------------------------------------------- thesis scenario routes


def _unit(bearing_deg: float) -> np.ndarray:
    b = math.radians(bearing_deg)
    return np.array([math.sin(b), math.cos(b)])  # ENU (east, north)


def thesis_square_route() -> Route:
    """Closed square of §3.8 tests 2-3: perimeter 122.3 m, right turns, first side at 330°, 5 points."""
    side = THESIS_SQUARE_PERIMETER_M / 4.0
    xy = [np.zeros(2)]
    for k in range(4):
        xy.append(xy[-1] + side * _unit(THESIS_FIRST_BEARING_DEG + 90.0 * k))
    xy[-1] = np.zeros(2)
    return Route.from_local(np.array(xy), *THESIS_POINT_DEG, name="thesis square (tests 2-3)")


def thesis_line_route() -> Route:
    """Straight line of §3.8 test 4, out and back: 45.14 m at 330°, 3 points."""
    b = THESIS_LINE_LENGTH_M * _unit(THESIS_FIRST_BEARING_DEG)
    return Route.from_local(np.array([[0.0, 0.0], b, [0.0, 0.0]]), *THESIS_POINT_DEG, name="thesis line (test 4)")


def write_bundled_routes(directory) -> list[Path]:
    """Regenerate thesis_square.gpx and thesis_line.gpx in ``directory`` (wheelnav/data)."""
    out = [Path(directory) / "thesis_square.gpx", Path(directory) / "thesis_line.gpx"]
    write_gpx(thesis_square_route(), out[0])
    write_gpx(thesis_line_route(), out[1])
    return out


if __name__ == "__main__":  # python -m classic.navigation.route wheelnav/data
    import sys

    logging.basicConfig(level=logging.INFO)
    for written in write_bundled_routes(sys.argv[1] if len(sys.argv) > 1 else "."):
        log.info("wrote %s", written)
