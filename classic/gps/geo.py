"""Geodesy on WGS84 (§2.4.3, §2.15, §2.18): distance, bearings, local frames, the thesis' projection.

Distances and azimuths come from GeographicLib (Karney's algorithms, ~15 nm accurate), not from a hand
Vincenty. Bearings/azimuths are degrees clockwise from true north in [0, 360); heading angles theta are
radians counter-clockwise from the frame's +x axis in [-pi, pi) (REP-103). Lengths are metres.

Frames:

* ``EnuFrame``: local tangent plane (x east, y north) about a datum, through ECEF (pymap3d).
  ``to_local`` projects a point at height ``h_m`` (default ``h0_m``) orthogonally onto the tangent
  plane; ``to_geodetic`` is its exact inverse: the point at height ``h0_m`` with those east/north.
* ``StartFrame`` (§2.18): origin at the start point, +y along the first route segment, +x to its
  right (right-handed, z up): the ENU frame rotated by the first bearing.

Thesis projection vs exact (``thesis_projection``, §2.18.1; tests/test_geo.py::test_thesis_projection_*):
the thesis' (x, y) is the start frame about B_fix mirrored in x (+x to the LEFT of OB_fix). Against the
exact projection in those axes (StartFrame via ENU), 4000 seeded points, 1000 per B_fix quadrant,
B_s uniform in [0, 360), D in [1, 200] m, tolerance 1e-6 m:

* case 1 (0<B_fix<90, B_s>270): 243/243 agree, max error 3.3e-8 m (ENU vs geodesic polar, 8e-10 D).
* case 2 (0<B_fix<90, B_s<B_fix): 0/124 agree: the abs() mirrors the point, x -> -x exactly, error
  2 D |sin(B_s - B_fix)| (up to 337 m). Hence the jump when B_s crosses north: 359.9 deg is case 1
  (right), 0.1 deg is case 2 (mirrored).
* 0<B_fix<90 with B_fix <= B_s <= 270: no case printed -> case None, x = y = NaN (633/1000 points).
* case 3 (90<B_fix<180): 619/1000 agree, exactly those with B_s >= B_fix; B_s < B_fix is mirrored
  like case 2 (max error 397 m).
* case 4 and case 5: 1000/1000 each agree (max error 3.4e-8 m): 90 + B_s - B_fix holds modulo 360.
* B_fix exactly 0, 90, 180 or 270 deg: no case (strict inequalities) -> None.

Overall 2862/4000 (71.6 %) points agree; use the exact frames, not this, for anything but comparison.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pymap3d
from geographiclib.geodesic import Geodesic

from classic.errors import WheelnavError

_GEOD = Geodesic.WGS84
_ELL = pymap3d.Ellipsoid.from_name("wgs84")


class GeoError(WheelnavError):
    """A geodetic input is invalid (non-finite, latitude outside [-90, 90], negative distance...)."""


class Inverse(NamedTuple):
    """Solution of the inverse geodesic problem."""

    distance_m: float
    azi1_deg: float
    """Initial azimuth at point 1, degrees clockwise from north, [0, 360)."""
    azi2_deg: float
    """Forward azimuth at point 2 (direction of travel there), degrees, [0, 360)."""


class Direct(NamedTuple):
    """Solution of the direct geodesic problem."""

    lat_deg: float
    lon_deg: float
    """Longitude of the end point in [-180, 180]."""
    azi2_deg: float
    """Forward azimuth at the end point, degrees, [0, 360)."""


def norm_deg(angle_deg):
    """Normalise degrees to [0, 360) (floats or arrays; -1e-17 gives 0, not 360)."""
    a = np.mod(angle_deg, 360.0)
    a = np.where(a >= 360.0, 0.0, a)
    return float(a) if np.ndim(a) == 0 else a


def _wrap_rad(angle_rad):
    a = np.mod(np.asarray(angle_rad, dtype=float) + math.pi, 2.0 * math.pi) - math.pi
    return float(a) if a.ndim == 0 else a


def _wrap_lon(lon_deg):
    """Wrap to [-180, 180] touching only values outside it (x + 180 - 180 would lose ~3e-14 deg)."""
    return np.where(lon_deg > 180.0, lon_deg - 360.0, np.where(lon_deg < -180.0, lon_deg + 360.0, lon_deg))


def _dlon_deg(lon_deg, lon0_deg):
    """lon - lon0 wrapped to [-180, 180]; across the antimeridian as (lon -+ 180) - (lon0 +- 180), exact."""
    d = lon_deg - lon0_deg
    d = np.where(d > 180.0, (lon_deg - 180.0) - (lon0_deg + 180.0), d)
    return np.where(d < -180.0, (lon_deg + 180.0) - (lon0_deg - 180.0), d)


def _check_latlon(lat, lon) -> None:
    lat_a, lon_a = np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
    if not (np.all(np.isfinite(lat_a)) and np.all(np.isfinite(lon_a))):
        raise GeoError(f"non-finite latitude/longitude: {lat!r}, {lon!r}")
    if np.any(np.abs(lat_a) > 90.0):
        raise GeoError(f"latitude outside [-90, 90] deg: {lat!r}")


def inverse(lat1: float, lon1: float, lat2: float, lon2: float) -> Inverse:
    """Geodesic distance (m) and azimuths (deg, [0, 360)) from point 1 to point 2 on WGS84."""
    _check_latlon(lat1, lon1)
    _check_latlon(lat2, lon2)
    g = _GEOD.Inverse(float(lat1), float(lon1), float(lat2), float(lon2))
    return Inverse(g["s12"], norm_deg(g["azi1"]), norm_deg(g["azi2"]))


def direct(lat: float, lon: float, azi_deg: float, distance_m: float) -> Direct:
    """End point (deg) and forward azimuth (deg, [0, 360)) after ``distance_m`` along ``azi_deg``."""
    _check_latlon(lat, lon)
    if not (math.isfinite(azi_deg) and math.isfinite(distance_m)):
        raise GeoError(f"non-finite azimuth/distance: {azi_deg!r}, {distance_m!r}")
    g = _GEOD.Direct(float(lat), float(lon), float(azi_deg), float(distance_m))
    return Direct(g["lat2"], g["lon2"], norm_deg(g["azi2"]))


def distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Geodesic distance in metres on WGS84."""
    return inverse(lat1, lon1, lat2, lon2).distance_m


_MAX_CURVATURE_RADIUS_M = _ELL.semimajor_axis / math.sqrt(1.0 - _ELL.eccentricity**2)
"""a / sqrt(1 - e^2): the largest radius of curvature on WGS84, meridional or prime-vertical (at the poles)."""


def distance_upper_bound_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """An upper bound (m) on :func:`distance_m`, without GeographicLib: the length of the straight path
    from point 1 to point 2 in (latitude, longitude), ``sqrt(M² dφ² + N² cos²φ dλ²)`` integrated along it,
    bounded by taking both radii of curvature at their largest (:data:`_MAX_CURVATURE_RADIUS_M`) and cos φ
    at its largest on the way; plus 1e-9 relative and 1 µm for the rounding. For points metres apart at
    45° it exceeds the geodesic by < 0.6 %: a cheap test before the exact one (a GPS gate). inf for a
    point that is not a valid latitude / longitude (the exact computation then raises GeoError)."""
    if not (abs(lat1) <= 90.0 and abs(lat2) <= 90.0 and math.isfinite(lon1) and math.isfinite(lon2)):
        return math.inf
    dlon = abs(lon2 - lon1) % 360.0
    dlon = min(dlon, 360.0 - dlon)  # the shorter way round
    cos_max = 1.0 if (lat1 <= 0.0) != (lat2 <= 0.0) else math.cos(math.radians(min(abs(lat1), abs(lat2))))
    path = math.hypot(math.radians(lat2 - lat1), cos_max * math.radians(dlon))
    return _MAX_CURVATURE_RADIUS_M * path * (1.0 + 1e-9) + 1e-6


def bearing_deg(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Initial bearing from point 1 to point 2, degrees clockwise from north, [0, 360)."""
    return inverse(lat1, lon1, lat2, lon2).azi1_deg


def bearing_to_enu_theta(bearing_deg):
    """Bearing (deg clockwise from north) -> ENU heading (rad counter-clockwise from east, [-pi, pi))."""
    return _wrap_rad(math.pi / 2.0 - np.radians(bearing_deg))


def enu_theta_to_bearing(theta_rad):
    """ENU heading (rad counter-clockwise from east) -> bearing (deg clockwise from north, [0, 360))."""
    return norm_deg(90.0 - np.degrees(theta_rad))


def _out(a):
    a = np.asarray(a, dtype=float)
    return float(a) if a.ndim == 0 else a


def _enu_exact(lat_deg, lon_deg, h_m, lat0_deg, lon0_deg, h0_m):
    """ECEF-free ENU (m): every ECEF difference rewritten as products of small sines, so the result
    keeps ~1e-16 relative accuracy instead of the ~2e-9 m round-off of subtracting 6.4e6 m vectors."""
    a, e2 = _ELL.semimajor_axis, _ELL.eccentricity**2
    phi, phi0 = np.radians(lat_deg), math.radians(lat0_deg)
    dphi = np.radians(np.asarray(lat_deg) - lat0_deg)
    dlam = np.radians(_dlon_deg(np.asarray(lon_deg), lon0_deg))
    sp, cp, sp0, cp0 = np.sin(phi), np.cos(phi), math.sin(phi0), math.cos(phi0)
    w, w0 = np.sqrt(1.0 - e2 * sp * sp), math.sqrt(1.0 - e2 * sp0 * sp0)
    n_rad, n0_rad = a / w, a / w0
    s_half = np.sin(dphi / 2.0)
    dcos = -2.0 * np.sin((phi + phi0) / 2.0) * s_half  # cos(phi) - cos(phi0)
    dsin = 2.0 * np.cos((phi + phi0) / 2.0) * s_half  # sin(phi) - sin(phi0)
    dn_rad = a * e2 * np.sin(phi + phi0) * np.sin(dphi) / ((w0 + w) * w * w0)  # N - N0
    dh = np.asarray(h_m) - h0_m
    dp = dn_rad * cp + n0_rad * dcos + dh * cp + h0_m * dcos  # P - P0, P = (N + h) cos(phi)
    dz = (1.0 - e2) * (dn_rad * sp + n0_rad * dsin) + dh * sp + h0_m * dsin  # Z - Z0
    p = (n_rad + h_m) * cp
    dx = dp - 2.0 * p * np.sin(dlam / 2.0) ** 2
    east = p * np.sin(dlam)
    north = -sp0 * dx + cp0 * dz
    up = cp0 * dx + sp0 * dz
    return east, north, up


class EnuFrame:
    """Local tangent plane about a datum: x east (m), y north (m). Accepts floats or numpy arrays.

    Round trips are limited only by the double spacing of lat/lon (~0.5-1.5 nm), not by ECEF round-off.
    """

    def __init__(self, lat0_deg: float, lon0_deg: float, h0_m: float = 0.0):
        _check_latlon(lat0_deg, lon0_deg)
        self.lat0_deg, self.lon0_deg, self.h0_m = float(lat0_deg), float(lon0_deg), float(h0_m)

    def __repr__(self) -> str:
        return f"EnuFrame({self.lat0_deg!r}, {self.lon0_deg!r}, {self.h0_m!r})"

    def to_local(self, lat_deg, lon_deg, h_m=None):
        """Geodetic (deg, height ``h_m`` default ``h0_m``) -> (x_east_m, y_north_m)."""
        _check_latlon(lat_deg, lon_deg)
        h = self.h0_m if h_m is None else h_m
        e, n, _u = _enu_exact(
            np.asarray(lat_deg, dtype=float),
            np.asarray(lon_deg, dtype=float),
            np.asarray(h, dtype=float),
            self.lat0_deg,
            self.lon0_deg,
            self.h0_m,
        )
        return _out(e), _out(n)

    def to_geodetic(self, x_m, y_m):
        """(x_east_m, y_north_m) -> (lat_deg, lon_deg) of the point at height ``h0_m`` (exact inverse)."""
        x, y = np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise GeoError("non-finite local coordinates")
        a, e2 = _ELL.semimajor_axis, _ELL.eccentricity**2
        # First guess from pymap3d (up component of a sphere's drop), then Newton steps on the exact
        # forward map with its analytic Jacobian d(e, n)/d(phi, lambda) on the h0 surface.
        lat, lon, _h = pymap3d.enu2geodetic(
            x, y, -(x * x + y * y) / (2.0 * a), self.lat0_deg, self.lon0_deg, self.h0_m, ell=_ELL, deg=True
        )
        lat, lon = np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)
        sp0, cp0 = math.sin(math.radians(self.lat0_deg)), math.cos(math.radians(self.lat0_deg))
        for _ in range(4):
            e, n, _u = _enu_exact(lat, lon, self.h0_m, self.lat0_deg, self.lon0_deg, self.h0_m)
            phi, dlam = np.radians(lat), np.radians(_dlon_deg(lon, self.lon0_deg))
            sp, cp, sl, cl = np.sin(phi), np.cos(phi), np.sin(dlam), np.cos(dlam)
            w2 = 1.0 - e2 * sp * sp
            m_h = a * (1.0 - e2) / (w2 * np.sqrt(w2)) + self.h0_m  # meridian radius + h
            p = (a / np.sqrt(w2) + self.h0_m) * cp  # distance to the polar axis
            j11, j12 = -m_h * sp * sl, p * cl  # de/dphi, de/dlambda
            j21, j22 = m_h * (sp0 * sp * cl + cp0 * cp), sp0 * p * sl  # dn/dphi, dn/dlambda
            det = j11 * j22 - j12 * j21
            de, dn = x - e, y - n
            lat = lat + np.degrees((j22 * de - j12 * dn) / det)
            lon = lon + np.degrees((j11 * dn - j21 * de) / det)
        lon = _wrap_lon(lon)
        return _out(lat), _out(lon)


class StartFrame:
    """The chair's start frame (§2.18): origin at the start, +y along the first segment, +x to its right.

    Right-handed (x right, y forward, z up): the ENU frame about the start rotated clockwise by
    ``first_bearing_deg``. Coordinates in metres; accepts floats or numpy arrays.
    """

    def __init__(self, lat0_deg: float, lon0_deg: float, first_bearing_deg: float, h0_m: float = 0.0):
        if not math.isfinite(first_bearing_deg):
            raise GeoError(f"non-finite first bearing: {first_bearing_deg!r}")
        self.enu = EnuFrame(lat0_deg, lon0_deg, h0_m)
        self.first_bearing_deg = norm_deg(first_bearing_deg)
        b = math.radians(self.first_bearing_deg)
        self._c, self._s = math.cos(b), math.sin(b)

    @classmethod
    def from_points(cls, lat0: float, lon0: float, lat1: float, lon1: float, h0_m: float = 0.0):
        """Start frame at point 0 whose +y points along the geodesic from point 0 to point 1."""
        inv = inverse(lat0, lon0, lat1, lon1)
        if inv.distance_m == 0.0:
            raise GeoError("first segment has zero length: its bearing is undefined")
        return cls(lat0, lon0, inv.azi1_deg, h0_m)

    def __repr__(self) -> str:
        return f"StartFrame({self.enu.lat0_deg!r}, {self.enu.lon0_deg!r}, {self.first_bearing_deg!r})"

    def enu_to_local(self, e_m, n_m):
        """ENU (m) about the start -> start frame (x_right_m, y_forward_m)."""
        e, n = np.asarray(e_m, dtype=float), np.asarray(n_m, dtype=float)
        return _out(e * self._c - n * self._s), _out(e * self._s + n * self._c)

    def local_to_enu(self, x_m, y_m):
        """Start frame (m) -> ENU (east_m, north_m) about the start."""
        x, y = np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)
        return _out(x * self._c + y * self._s), _out(-x * self._s + y * self._c)

    def to_local(self, lat_deg, lon_deg, h_m=None):
        """Geodetic (deg) -> (x_right_m, y_forward_m)."""
        return self.enu_to_local(*self.enu.to_local(lat_deg, lon_deg, h_m))

    def to_geodetic(self, x_m, y_m):
        """(x_right_m, y_forward_m) -> (lat_deg, lon_deg), exact inverse of ``to_local``."""
        return self.enu.to_geodetic(*self.local_to_enu(x_m, y_m))

    def bearing_to_theta(self, bearing_deg):
        """Bearing (deg clockwise from north) -> heading in this frame (rad CCW from +x, [-pi, pi))."""
        return _wrap_rad(math.pi / 2.0 - np.radians(np.asarray(bearing_deg) - self.first_bearing_deg))

    def theta_to_bearing(self, theta_rad):
        """Heading in this frame (rad CCW from +x) -> bearing (deg clockwise from north, [0, 360))."""
        return norm_deg(self.first_bearing_deg + 90.0 - np.degrees(theta_rad))


class ThesisProjection(NamedTuple):
    """Result of the thesis' §2.18.1 projection (see ``thesis_projection`` for its frame)."""

    x_m: float
    y_m: float
    theta_tempo_deg: float
    """Θtempo, degrees, as printed by the case that fired; NaN when none did."""
    case: int | None
    """1-5 as numbered in §2.18.1; None where the text covers no case (or D = 0)."""
    distance_m: float
    """D: geodesic distance start -> sensor, m."""
    b_fix_deg: float
    """Bearing start -> reference (last GPX point), deg in [0, 360)."""
    b_s_deg: float
    """Bearing start -> sensor, deg in [0, 360)."""


def _thesis_case(b_fix: float, b_s: float) -> tuple[int | None, float]:
    """§2.18.1 cases 1-5 exactly as printed (strict inequalities): (case, Θtempo deg)."""
    if 0.0 < b_fix < 90.0:
        if b_fix < b_s and b_s > 270.0:
            return 1, 90.0 + b_s - b_fix
        if b_fix > b_s:
            return 2, 90.0 + abs(b_s - b_fix)
        return None, math.nan  # b_fix <= b_s <= 270: not covered by the text
    if 90.0 < b_fix < 180.0:
        return 3, 90.0 + abs(b_s - b_fix)
    if 180.0 < b_fix < 270.0:
        return 4, 90.0 - (b_fix - b_s)
    if 270.0 < b_fix < 360.0:
        return 5, 90.0 + b_s - b_fix
    return None, math.nan  # b_fix exactly 0, 90, 180 or 270


def thesis_projection(
    lat0: float,
    lon0: float,
    lat_ref: float,
    lon_ref: float,
    lat: float,
    lon: float,
    x0_m: float = 0.0,
    y0_m: float = 0.0,
) -> ThesisProjection:
    """The thesis' own projection of a GPS fix (§2.18.1) with the §2.18.2 bias subtraction, AS WRITTEN.

    D = distance start -> sensor (GeographicLib in place of Vincenty), B_fix = bearing start ->
    reference, B_s = bearing start -> sensor, Θtempo from cases 1-5, then
    ``x = D cos(Θtempo) - x0_m``, ``y = D sin(Θtempo) - y0_m`` (x0, y0: the first fix's projection).

    Frame: +y along OB_fix; Θtempo = 90 + (B_s - B_fix) (cases 1, 4, 5) grows clockwise, so +x (OX,
    "perpendicular to OB_fix") is at bearing B_fix - 90, to the LEFT: the thesis' (x, y) is the
    mirror image in x of ``StartFrame(lat0, lon0, B_fix)``, i.e. (x_th, y_th) = (-x_start, y_start).
    Uncovered configurations give case None and NaN x, y; D = 0 gives case None, Θ NaN, (-x0, -y0).
    See the module docstring for where the printed cases disagree with the exact projection.
    """
    inv_ref = inverse(lat0, lon0, lat_ref, lon_ref)
    inv_s = inverse(lat0, lon0, lat, lon)
    d, b_fix, b_s = inv_s.distance_m, inv_ref.azi1_deg, inv_s.azi1_deg
    if inv_ref.distance_m == 0.0:
        raise GeoError("reference point coincides with the start: B_fix is undefined")
    if d == 0.0:
        return ThesisProjection(-x0_m, -y0_m, math.nan, None, d, b_fix, b_s)
    case, theta = _thesis_case(b_fix, b_s)
    t = math.radians(theta)
    return ThesisProjection(d * math.cos(t) - x0_m, d * math.sin(t) - y0_m, theta, case, d, b_fix, b_s)
