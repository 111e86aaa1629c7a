"""classic.gps.geo against known answers: Karney's geodesic test set, simple geometry, exact round trips."""

from __future__ import annotations

import gzip
import math

import numpy as np
import pymap3d
import pytest

from classic.gps import geo

MONTREAL = (45.50231, -73.62751)


def _ang_diff_deg(a, b):
    """|a - b| modulo 360, in [0, 180] (degrees)."""
    return np.abs(np.mod(np.asarray(a) - np.asarray(b) + 180.0, 360.0) - 180.0)


# --- Karney's GeodTest-short.dat: 10,000 WGS84 geodesics --------------------------------------------


@pytest.fixture(scope="module")
def geodtest(shared_data):
    with gzip.open(shared_data / "geodesic" / "GeodTest-short.dat.gz", "rt") as fh:
        data = np.loadtxt(fh)
    assert data.shape == (10000, 10)
    return data


def test_inverse_against_geodtest(geodtest):
    lat1, lon1, azi1, lat2, lon2, azi2, s12, _a12, m12 = geodtest[:, :9].T
    res = np.array([geo.inverse(*row) for row in zip(lat1, lon1, lat2, lon2, strict=True)])
    assert np.all((res[:, 1:] >= 0.0) & (res[:, 1:] < 360.0))
    assert np.abs(res[:, 0] - s12).max() < 1e-6  # 1 um on every line
    # Azimuth rule: |d azi| < 1e-9 deg, or -- where the inverse problem is ill-conditioned -- the
    # azimuth error moves the far end by |m12| * d azi < 10 nm (first-order sensitivity of point 2 to
    # azi1 is the reduced length m12). This covers short lines (the end coordinates are rounded to
    # doubles, ~1 nm, so d azi ~ 1 nm / s12) and nearly antipodal lines (m12 ~ 0: conjugate points,
    # many geodesics of equal length, azimuth not unique). Every such line is counted per block.
    special = np.zeros(len(s12), dtype=bool)
    for col, ref in ((1, azi1), (2, azi2)):
        err = _ang_diff_deg(res[:, col], ref)
        loose = err >= 1e-9
        assert np.all(np.abs(m12[loose]) * np.radians(err[loose]) < 1e-8)
        special |= loose
    # The blocks of the file: 3 short lines, 5 near opposite poles, 8/9 between/near vertices (antipodal).
    blocks = np.bincount(np.nonzero(special)[0] // 1000, minlength=10)
    assert blocks.tolist() == [0, 0, 0, 14, 0, 18, 0, 0, 501, 999]
    # The azimuths we return still describe a geodesic of the right length between the right points.
    for i in np.nonzero(special)[0][::10]:
        d = geo.direct(lat1[i], lon1[i], res[i, 1], res[i, 0])
        back = geo.inverse(d.lat_deg, d.lon_deg, lat2[i], lon2[i])
        assert back.distance_m < 1e-8


def test_direct_against_geodtest(geodtest):
    lat1, lon1, azi1, lat2, lon2, azi2, s12 = geodtest[:, :7].T
    res = np.array([geo.direct(*row) for row in zip(lat1, lon1, azi1, s12, strict=True)])
    assert np.abs(res[:, 0] - lat2).max() < 1e-9
    assert np.all((res[:, 2] >= 0.0) & (res[:, 2] < 360.0))
    # Longitude (and the azimuth, which turns with longitude around a pole) are compared as east-west
    # arcs, i.e. scaled by cos(lat2): a meridian-independent error. Count where the raw value fails.
    cos2 = np.cos(np.radians(lat2))
    special = np.zeros(len(s12), dtype=bool)
    for col, ref in ((1, lon2), (2, azi2)):
        err = _ang_diff_deg(res[:, col], ref)
        assert np.all(err * cos2 < 1e-9)
        special |= err >= 1e-9
    assert np.nonzero(special)[0].tolist() == [5080, 5389, 5619, 5628, 5662, 5860, 5876]
    assert np.all(np.abs(lat2[special]) > 89.99)


# --- simple known cases -------------------------------------------------------------------------------


def test_meridian_and_equator():
    a, f = 6378137.0, 1 / 298.257223563
    # Equator: arc of the equatorial circle; bearing due east/west.
    inv = geo.inverse(0.0, 0.0, 0.0, 1.0)
    assert inv.distance_m == pytest.approx(a * math.pi / 180.0, abs=1e-6)
    assert inv.azi1_deg == pytest.approx(90.0, abs=1e-12) and inv.azi2_deg == pytest.approx(90.0, abs=1e-12)
    assert geo.bearing_deg(0.0, 1.0, 0.0, 0.0) == pytest.approx(270.0, abs=1e-12)
    # Meridian: the quarter meridian of WGS84 is 10 001 965.729 m (Karney 2013); due north/south.
    assert geo.distance_m(0.0, 10.0, 90.0, 10.0) == pytest.approx(10001965.729, abs=1e-3)
    assert geo.bearing_deg(10.0, 5.0, 20.0, 5.0) == 0.0
    assert geo.bearing_deg(20.0, 5.0, 10.0, 5.0) == pytest.approx(180.0, abs=1e-12)
    # Short meridian arc ~ M(phi) * dphi with the meridian radius of curvature.
    e2 = f * (2 - f)
    m = a * (1 - e2) / (1 - e2 * math.sin(math.radians(45.0)) ** 2) ** 1.5
    arc = geo.distance_m(45.0 - 1e-4, 0.0, 45.0 + 1e-4, 0.0)
    assert arc == pytest.approx(m * math.radians(2e-4), rel=1e-9)
    # direct is the inverse of inverse.
    d = geo.direct(*MONTREAL, 123.4, 250.0)
    back = geo.inverse(*MONTREAL, d.lat_deg, d.lon_deg)
    assert back.distance_m == pytest.approx(250.0, abs=1e-9)
    assert back.azi1_deg == pytest.approx(123.4, abs=1e-9)


def test_bearings_in_range_and_norm():
    rng = np.random.default_rng(7)
    for _ in range(200):
        lat, lon = MONTREAL
        b = geo.bearing_deg(lat, lon, lat + rng.uniform(-1e-3, 1e-3), lon + rng.uniform(-1e-3, 1e-3))
        assert 0.0 <= b < 360.0
    # Due north from the west: azimuth -0.0 or 360 - eps must normalise into [0, 360).
    assert geo.norm_deg(-1e-17) == 0.0 and geo.norm_deg(360.0) == 0.0 and geo.norm_deg(-90.0) == 270.0
    assert 0.0 <= geo.bearing_deg(10.0, 0.0, 11.0, -1e-15) < 360.0


def test_bad_input_raises():
    with pytest.raises(geo.GeoError):
        geo.inverse(91.0, 0.0, 0.0, 0.0)
    with pytest.raises(geo.GeoError):
        geo.direct(0.0, float("nan"), 0.0, 1.0)
    with pytest.raises(geo.GeoError):
        geo.EnuFrame(0.0, 0.0).to_geodetic(np.array([0.0, np.inf]), np.zeros(2))
    with pytest.raises(geo.GeoError):
        geo.StartFrame.from_points(*MONTREAL, *MONTREAL)


# --- frames -------------------------------------------------------------------------------------------


def test_enu_round_trips_and_pymap3d_oracle():
    rng = np.random.default_rng(11)
    frame = geo.EnuFrame(*MONTREAL, 30.0)
    x, y = rng.uniform(-2000.0, 2000.0, (2, 5000))
    lat, lon = frame.to_geodetic(x, y)
    x2, y2 = frame.to_local(lat, lon)
    # The floor is the double spacing of lat/lon (half an ulp of 73.6 deg ~ 0.55 nm here).
    assert np.abs(x2 - x).max() < 1e-9 and np.abs(y2 - y).max() < 1e-9
    lat3, lon3 = frame.to_geodetic(x2, y2)
    assert np.abs(lat3 - lat).max() < 1e-12 and _ang_diff_deg(lon3, lon).max() < 1e-12
    # Independent oracle: pymap3d's ECEF route (its own ~3 nm round-off).
    e, n, _u = pymap3d.geodetic2enu(lat, lon, 30.0, *MONTREAL, 30.0, deg=True)
    assert np.abs(e - x).max() < 1e-8 and np.abs(n - y).max() < 1e-8
    # to_geodetic gives the point ON the h0 surface, and scalars stay scalars.
    lat_s, lon_s = frame.to_geodetic(100.0, -50.0)
    assert isinstance(lat_s, float)
    _e, _n, u = pymap3d.geodetic2enu(lat_s, lon_s, 30.0, *MONTREAL, 30.0, deg=True)
    assert u == pytest.approx(-(100.0**2 + 50.0**2) / (2 * 6.37e6), rel=0.01)


def test_enu_across_antimeridian():
    frame = geo.EnuFrame(-10.0, 179.9999)
    lat, lon = frame.to_geodetic(np.array([50.0, -50.0]), np.array([0.0, 0.0]))
    assert lon[0] < -179.99 and lon[1] > 179.99
    x, _y = frame.to_local(lat, lon)
    assert np.abs(x - [50.0, -50.0]).max() < 1.6e-9  # half an ulp of lon ~180 deg is 1.55 nm


def test_start_frame_axes():
    lat1, lon1 = geo.direct(*MONTREAL, 37.0, 40.0)[:2]
    sf = geo.StartFrame.from_points(*MONTREAL, lat1, lon1)
    assert sf.first_bearing_deg == pytest.approx(37.0, abs=1e-9)
    p = geo.direct(*MONTREAL, sf.first_bearing_deg, 10.0)
    x, y = sf.to_local(p.lat_deg, p.lon_deg)
    assert x == pytest.approx(0.0, abs=1e-9) and y == pytest.approx(10.0, abs=1e-9)
    r = geo.direct(*MONTREAL, sf.first_bearing_deg + 90.0, 5.0)  # to the right of the segment
    xr, yr = sf.to_local(r.lat_deg, r.lon_deg)
    assert xr == pytest.approx(5.0, abs=1e-8) and yr == pytest.approx(0.0, abs=1e-8)
    # Right-handed: rotating +x by +90 deg (CCW) gives +y; and the ENU relation is a pure rotation.
    e, n = sf.enu.to_local(r.lat_deg, r.lon_deg)
    assert math.hypot(e, n) == pytest.approx(math.hypot(xr, yr), abs=1e-12)
    rng = np.random.default_rng(3)
    xs, ys = rng.uniform(-500.0, 500.0, (2, 1000))
    xb, yb = sf.to_local(*sf.to_geodetic(xs, ys))
    assert np.abs(xb - xs).max() < 1e-9 and np.abs(yb - ys).max() < 1e-9


def test_theta_bearing_conversions():
    assert geo.bearing_to_enu_theta(0.0) == pytest.approx(math.pi / 2)
    assert geo.bearing_to_enu_theta(90.0) == pytest.approx(0.0)
    assert geo.bearing_to_enu_theta(180.0) == pytest.approx(-math.pi / 2)
    assert geo.bearing_to_enu_theta(270.0) == pytest.approx(-math.pi)  # [-pi, pi)
    assert geo.enu_theta_to_bearing(math.pi) == pytest.approx(270.0)
    b = np.random.default_rng(5).uniform(0.0, 360.0, 1000)
    assert _ang_diff_deg(geo.enu_theta_to_bearing(geo.bearing_to_enu_theta(b)), b).max() < 1e-12
    sf = geo.StartFrame(*MONTREAL, 30.0)
    assert sf.bearing_to_theta(30.0) == pytest.approx(math.pi / 2)  # along the segment = +y
    assert sf.bearing_to_theta(120.0) == pytest.approx(0.0, abs=1e-15)  # to the right = +x
    assert sf.bearing_to_theta(300.0) == pytest.approx(-math.pi)
    assert _ang_diff_deg(sf.theta_to_bearing(sf.bearing_to_theta(b)), b).max() < 1e-12
    # A heading agrees with the direction of a displacement along that bearing.
    p = geo.direct(*MONTREAL, 75.0, 20.0)
    x, y = sf.to_local(p.lat_deg, p.lon_deg)
    assert math.atan2(y, x) == pytest.approx(sf.bearing_to_theta(75.0), abs=1e-9)


# --- the thesis' own projection (§2.18.1) vs the exact one --------------------------------------------


def _thesis_vs_exact(rng, n_per_quadrant=1000):
    """Per point: case (0 = None), B_fix, B_s, D, thesis (x, y), exact (x, y) in the thesis' axes."""
    rows = []
    for q in range(4):
        for _ in range(n_per_quadrant):
            bf = rng.uniform(90.0 * q, 90.0 * q + 90.0)
            bs, d = rng.uniform(0.0, 360.0), rng.uniform(1.0, 200.0)
            ref = geo.direct(*MONTREAL, bf, 100.0)
            p = geo.direct(*MONTREAL, bs, d)
            t = geo.thesis_projection(*MONTREAL, ref.lat_deg, ref.lon_deg, p.lat_deg, p.lon_deg)
            x, y = geo.StartFrame(*MONTREAL, t.b_fix_deg).to_local(p.lat_deg, p.lon_deg)
            rows.append((t.case or 0, t.b_fix_deg, t.b_s_deg, t.distance_m, t.x_m, t.y_m, -x, y))
    return np.array(rows)


def test_thesis_projection_vs_exact_regions():
    r = _thesis_vs_exact(np.random.default_rng(2011))
    case, bf, bs, d, xt, yt, xe, ye = r.T
    err = np.hypot(xt - xe, yt - ye)
    mirror_err = np.hypot(xt + xe, yt - ye)
    q1 = (bf > 0) & (bf < 90)
    # Which case fired is exactly what the printed inequalities say.
    assert np.array_equal(case == 1, q1 & (bs > bf) & (bs > 270))
    assert np.array_equal(case == 2, q1 & (bs < bf))
    assert np.array_equal(case == 0, q1 & (bs >= bf) & (bs <= 270))
    assert np.array_equal(case == 3, (bf > 90) & (bf < 180))
    assert np.all(np.isnan(xt[case == 0]) & np.isnan(yt[case == 0]))
    # Agreement: cases 1, 4, 5 and case 3 with B_s >= B_fix, to 1e-6 m (measured max 3.4e-8 m).
    good = (case == 1) | (case == 4) | (case == 5) | ((case == 3) & (bs >= bf))
    assert err[good].max() < 1e-6
    # Breakdown: case 2 and case 3 with B_s < B_fix are the exact point mirrored in x.
    bad = (case == 2) | ((case == 3) & (bs < bf))
    assert mirror_err[bad].max() < 1e-6
    assert np.allclose(err[bad], 2.0 * d[bad] * np.abs(np.sin(np.radians(bs[bad] - bf[bad]))), atol=1e-6)
    assert np.all(err[bad] > 1e-6)  # none of them agrees by chance
    # The figures quoted in the classic.gps.geo docstring.
    assert [int(np.sum(case == c)) for c in range(6)] == [633, 243, 124, 1000, 1000, 1000]
    assert int(good.sum()) == 2862 and int(np.sum(good & (case == 3))) == 619


def test_thesis_projection_crossing_north_and_boundaries():
    lat0, lon0 = MONTREAL
    ref = geo.direct(lat0, lon0, 45.0, 100.0)
    left = geo.direct(lat0, lon0, 359.9, 50.0)
    right = geo.direct(lat0, lon0, 0.1, 50.0)
    a = geo.thesis_projection(lat0, lon0, ref.lat_deg, ref.lon_deg, left.lat_deg, left.lon_deg)
    b = geo.thesis_projection(lat0, lon0, ref.lat_deg, ref.lon_deg, right.lat_deg, right.lon_deg)
    assert (a.case, b.case) == (1, 2)
    # Exact (thesis axes, +x left): both points are ~45 deg left of OB_fix, x ~ +35 m. Case 2 flips x.
    assert a.x_m == pytest.approx(50.0 * math.sin(math.radians(45.1)), abs=1e-6)
    assert b.x_m == pytest.approx(-50.0 * math.sin(math.radians(44.9)), abs=1e-6)
    assert a.theta_tempo_deg == pytest.approx(90.0 + 359.9 - a.b_fix_deg)
    # Reference due north (B_fix = 0) or due east on the equator (B_fix = 90): no case applies.
    north = geo.direct(lat0, lon0, 0.0, 100.0)
    t = geo.thesis_projection(lat0, lon0, north.lat_deg, lon0, right.lat_deg, right.lon_deg)
    assert t.b_fix_deg == 0.0 and t.case is None and math.isnan(t.x_m)
    t = geo.thesis_projection(0.0, 0.0, 0.0, 0.001, 0.0005, 0.0005)
    assert t.b_fix_deg == 90.0 and t.case is None and math.isnan(t.y_m)
    # Sensor at the start: D = 0, x = y = 0 whatever Θ; the reference at the start is an error.
    t = geo.thesis_projection(lat0, lon0, ref.lat_deg, ref.lon_deg, lat0, lon0)
    assert (t.x_m, t.y_m, t.case) == (0.0, 0.0, None)
    with pytest.raises(geo.GeoError):
        geo.thesis_projection(lat0, lon0, lat0, lon0, ref.lat_deg, ref.lon_deg)


def test_thesis_bias_subtraction():
    """§2.18.2: POS = D cos(Θ) - x0, D sin(Θ) - y0 with (x0, y0) the first fix's projection."""
    lat0, lon0 = MONTREAL
    ref = geo.direct(lat0, lon0, 200.0, 100.0)  # case 4
    first = geo.direct(lat0, lon0, 150.0, 3.0)  # biased first fix
    fix = geo.direct(lat0, lon0, 230.0, 20.0)
    p0 = geo.thesis_projection(lat0, lon0, ref.lat_deg, ref.lon_deg, first.lat_deg, first.lon_deg)
    raw = geo.thesis_projection(lat0, lon0, ref.lat_deg, ref.lon_deg, fix.lat_deg, fix.lon_deg)
    pos = geo.thesis_projection(
        lat0, lon0, ref.lat_deg, ref.lon_deg, fix.lat_deg, fix.lon_deg, x0_m=p0.x_m, y0_m=p0.y_m
    )
    t = math.radians(raw.theta_tempo_deg)
    assert pos.x_m == pytest.approx(raw.distance_m * math.cos(t) - p0.x_m, abs=1e-12)
    assert pos.y_m == pytest.approx(raw.distance_m * math.sin(t) - p0.y_m, abs=1e-12)
    assert (pos.case, p0.case) == (4, 4)
    # Right at the first fix the bias-corrected position is the origin.
    at0 = geo.thesis_projection(
        lat0, lon0, ref.lat_deg, ref.lon_deg, first.lat_deg, first.lon_deg, x0_m=p0.x_m, y0_m=p0.y_m
    )
    assert math.hypot(at0.x_m, at0.y_m) < 1e-12


def test_distance_upper_bound_is_never_below_the_geodesic_and_is_tight_nearby():
    """The GPS gate's cheap test (deploy.safety) may only skip GeographicLib when the bound is within
    the gate: it must never read below the geodesic, anywhere (poles, the antimeridian, antipodes)."""
    rng = np.random.default_rng(3)
    lat1 = np.concatenate([rng.uniform(-90, 90, 400), [90.0, -90.0, 0.0, 45.5, 89.9999]])
    lon1 = np.concatenate([rng.uniform(-180, 180, 400), [0.0, 10.0, 179.9999, -73.6, -180.0]])
    for k, (a, b) in enumerate(zip(lat1, lon1, strict=True)):
        scale = 10.0 ** rng.uniform(-7, 2) if k % 2 else 180.0  # metres apart up to across the globe
        c = float(np.clip(a + rng.normal(0, scale), -90, 90))
        d = float((b + rng.normal(0, scale) + 180.0) % 360.0 - 180.0)
        assert geo.distance_upper_bound_m(a, b, c, d) >= geo.distance_m(a, b, c, d)
    near = geo.direct(45.5, -73.6, 30.0, 2.0)
    assert geo.distance_upper_bound_m(45.5, -73.6, near.lat_deg, near.lon_deg) <= 2.0 * 1.006
    assert geo.distance_upper_bound_m(95.0, 0.0, 45.0, 0.0) == math.inf
    assert geo.distance_upper_bound_m(45.0, math.nan, 45.0, 0.0) == math.inf
