"""classic.navigation.route: GPX reading (real files, edge cases, hostile XML), Route geometry, §2.17 offset."""

from __future__ import annotations

import itertools
import math
import re
import tracemalloc
import xml.etree.ElementTree as ET
from pathlib import Path

import gpxpy
import numpy as np
import pytest
from geographiclib.geodesic import Geodesic
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from classic.errors import RouteError
from classic.navigation.gpx import load_gpx, parse_gpx, write_bundled_routes, write_gpx
from classic.navigation.route import Route

DATA = Path(__file__).resolve().parents[1] / "wheelnav" / "data"
GPX11 = '<gpx xmlns="http://www.topografix.com/GPX/1/1" version="1.1" creator="t">{}</gpx>'

# Fig 2.2 of the thesis (§2.6). The transcription mangles the two <name> texts ("&amp;lt;/name>"
# leaves <name> unclosed); they are restored as "&amp;</name>", everything else is as printed.
FIG_2_2 = """<?xml version="1.0" encoding="UTF-8" standalone="no" ?>
<gpx xmlns="http://www.topografix.com/GPX/1/1"
      xmlns:gpxx="http://www.garmin.com/xmlschemas/GpxExtensions/v3"
      creator="n\u00fcvi 750" version="1.1">
<rte>
  <name>5855 Rue Souart from Avenue Ellen &amp;</name>
  <rtept lat="45.502883" lon="-73.626338">
    <name>Avenue Ellendale &amp;</name>
    <extensions>
      <gpxx:RoutePointExtension>
        <gpxx:Subclass>000093dd77100220e8080f20cb008c5bbca4</gpxx:Subclass>
        <gpxx:rpt lat="45.502883" lon="-73.626338"><gpxx:Subclass>00</gpxx:Subclass></gpxx:rpt>
        <gpxx:rpt lat="45.502883" lon="-73.626338"><gpxx:Subclass>01</gpxx:Subclass></gpxx:rpt>
        <gpxx:rpt lat="45.502196" lon="-73.626982"><gpxx:Subclass>02</gpxx:Subclass></gpxx:rpt>
        <gpxx:rpt lat="45.502453" lon="-73.627497"><gpxx:Subclass>03</gpxx:Subclass></gpxx:rpt>
      </gpxx:RoutePointExtension>
    </extensions>
  </rtept>
  <rtept lat="45.502475" lon="-73.627475">
    <name>5855 Rue Souart</name>
    <extensions><gpxx:RoutePointExtension><gpxx:Subclass>00</gpxx:Subclass></gpxx:RoutePointExtension>
    </extensions>
  </rtept>
</rte>
</gpx>
"""


def _latlon(route: Route) -> np.ndarray:
    return np.column_stack([route.lat_deg, route.lon_deg])


def _regex_points(path: Path, tag: str) -> np.ndarray:
    """Independent oracle: lat/lon attributes of every <tag ...> in document order."""
    text = path.read_text(encoding="utf-8-sig")
    pts = []
    for attrs in re.findall(rf"<{tag}\s([^>]*)>", text):
        lat = float(re.search(r'lat="([^"]+)"', attrs).group(1))
        lon = float(re.search(r'lon="([^"]+)"', attrs).group(1))
        pts.append((lat, lon))
    return np.array(pts)


def _dedupe(pts: np.ndarray) -> np.ndarray:
    keep = np.ones(len(pts), bool)
    keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
    return pts[keep]


def _write(tmp_path: Path, text: str | bytes, name: str = "f.gpx") -> Path:
    p = tmp_path / name
    p.write_bytes(text.encode("utf-8") if isinstance(text, str) else text)
    return p


# ------------------------------------------------------------------------------------ GPX reading


def test_fig_2_2_shaping_points_inserted_in_order_and_duplicates_dropped():
    r = parse_gpx(FIG_2_2.encode("utf-8"))
    expected = [(45.502883, -73.626338), (45.502196, -73.626982), (45.502453, -73.627497), (45.502475, -73.627475)]
    np.testing.assert_array_equal(_latlon(r), expected)
    assert r.dropped_duplicates == 2  # the rtept repeated twice as its first two rpt
    assert r.name == "5855 Rue Souart from Avenue Ellen &"


def test_garmin_route_with_289_shaping_points(shared_data):
    path = shared_data / "gpx" / "gpsbabel-gdb-sample-v3-ilinks.gpx"
    # Oracle: stdlib ElementTree walk, rtept then its rpt children, in document order.
    ns = {"g": "http://www.topografix.com/GPX/1/1", "x": "http://www.garmin.com/xmlschemas/GpxExtensions/v3"}
    raw = []
    for rtept in ET.parse(path).getroot().findall("g:rte/g:rtept", ns):
        raw.append((float(rtept.get("lat")), float(rtept.get("lon"))))
        raw += [(float(p.get("lat")), float(p.get("lon"))) for p in rtept.iterfind(".//x:rpt", ns)]
    assert len(raw) == 34 + 289
    r = load_gpx(path)
    oracle = _dedupe(np.array(raw))
    np.testing.assert_array_equal(_latlon(r), oracle)
    assert r.dropped_duplicates == 323 - len(oracle) == 66
    assert r.name == "Trip to Schoodic Woods Campground - Day 1"
    wpts = load_gpx(path, kind="waypoints")
    np.testing.assert_array_equal(_latlon(wpts), _regex_points(path, "wpt"))


def test_gpx10_route_length_matches_gpxpy_and_geographiclib(shared_data):
    path = shared_data / "gpx" / "gpxpy-route.gpx"
    r = load_gpx(path)
    pts = _regex_points(path, "rtept")
    assert len(r) == len(pts) == 55
    np.testing.assert_array_equal(_latlon(r), pts)
    geod = sum(Geodesic.WGS84.Inverse(*a, *b)["s12"] for a, b in itertools.pairwise(pts))
    assert r.total_length_m == pytest.approx(geod, abs=1e-6)
    gpxpy_len = gpxpy.parse(path.read_text()).routes[0].length()  # spherical model: ~0.1 % off
    assert r.total_length_m == pytest.approx(gpxpy_len, rel=5e-3)
    assert 6680.0 < r.total_length_m < 6700.0


def test_bom_crlf_file_route_and_track(shared_data):
    path = shared_data / "gpx" / "gpsbabel-basecamp.gpx"
    assert path.read_bytes().startswith(b"\xef\xbb\xbf") and b"\r\n" in path.read_bytes()
    r = load_gpx(path)
    np.testing.assert_array_equal(_latlon(r), _regex_points(path, "rtept"))
    t = load_gpx(path, kind="track")
    np.testing.assert_array_equal(_latlon(t), _regex_points(path, "trkpt"))


def test_single_line_track(shared_data):
    path = shared_data / "gpx" / "gpxpy-around-visnjan-with-car.gpx"
    assert path.read_bytes().count(b"\n") <= 1
    r = load_gpx(path)  # auto: no route, so the track
    pts = _regex_points(path, "trkpt")
    assert len(pts) == 104
    np.testing.assert_array_equal(_latlon(r), _dedupe(pts))


def test_gpx10_several_tracks_index_and_empty_first(shared_data):
    path = shared_data / "gpx" / "gpxpy-cerknicko-jezero.gpx"
    r = load_gpx(path)  # the first track ("ACTIVE LOG") is empty: default is the first with points
    assert r.name == "ACTIVE LOG #2" and len(r) + r.dropped_duplicates == 173
    assert len(load_gpx(path, kind="track", index=7)) + load_gpx(path, "track", 7).dropped_duplicates == 21
    with pytest.raises(RouteError, match="no points"):
        load_gpx(path, kind="track", index=0)
    with pytest.raises(RouteError, match="out of range"):
        load_gpx(path, kind="track", index=8)
    with pytest.raises(RouteError, match="no route"):
        load_gpx(path, kind="route")
    assert len(load_gpx(path, kind="waypoints")) == 7


def test_no_namespace_real_file_has_one_point(shared_data):
    with pytest.raises(RouteError, match="1 distinct point"):
        load_gpx(shared_data / "gpx" / "gpxgo-gpx-without-root-attributes.gpx")


def test_no_namespace_and_track_segments_joined(tmp_path):
    text = (
        '<gpx><trk><name>t</name><trkseg><trkpt lat="45.0" lon="-73.0"/><trkpt lat="45.001" lon="-73.0"/>'
        '</trkseg><trkseg></trkseg><trkseg><trkpt lat="45.001" lon="-73.001"/></trkseg></trk></gpx>'
    )
    r = load_gpx(_write(tmp_path, text))
    np.testing.assert_array_equal(_latlon(r), [(45.0, -73.0), (45.001, -73.0), (45.001, -73.001)])


def test_iso_8859_1_declaration(tmp_path):
    text = '<?xml version="1.0" encoding="ISO-8859-1"?>\n' + GPX11.format(
        '<rte><name>Côte-des-Neiges, Montréal</name><rtept lat="45.5" lon="-73.6"/>'
        '<rtept lat="45.501" lon="-73.6"/></rte>'
    )
    data = text.encode("latin-1")
    with pytest.raises(UnicodeDecodeError):
        data.decode("utf-8")  # really Latin-1 bytes
    r = load_gpx(_write(tmp_path, data))
    assert r.name == "Côte-des-Neiges, Montréal"
    assert r.total_length_m == pytest.approx(Geodesic.WGS84.Inverse(45.5, -73.6, 45.501, -73.6)["s12"])


BOMB = """<?xml version="1.0"?>
<!DOCTYPE gpx [
 <!ENTITY a "aaaaaaaaaa">
 <!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">
 <!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">
 <!ENTITY d "&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;">
 <!ENTITY e "&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;">
 <!ENTITY f "&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;">
 <!ENTITY g "&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;">
 <!ENTITY h "&g;&g;&g;&g;&g;&g;&g;&g;&g;&g;">
 <!ENTITY i "&h;&h;&h;&h;&h;&h;&h;&h;&h;&h;">
]>
<gpx version="1.1"><rte><name>&i;</name><rtept lat="1" lon="2"/><rtept lat="1.1" lon="2"/></rte></gpx>
"""


def test_billion_laughs_refused_with_bounded_memory(tmp_path):
    path = _write(tmp_path, BOMB)
    tracemalloc.start()
    try:
        with pytest.raises(RouteError, match="unsafe XML"):
            load_gpx(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2_000_000  # the expansion would be 1e9 characters


def test_external_entity_refused_and_not_read(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET")
    text = f'<?xml version="1.0"?>\n<!DOCTYPE gpx [<!ENTITY x SYSTEM "file://{secret}">]>\n' + GPX11.format(
        '<rte><name>&x;</name><rtept lat="1" lon="2"/><rtept lat="1.1" lon="2"/></rte>'
    )
    with pytest.raises(RouteError, match="unsafe XML") as info:
        load_gpx(_write(tmp_path, text))
    assert "TOP-SECRET" not in str(info.value)


def test_deep_nesting_refused(tmp_path):
    text = GPX11.format("<extensions>" + "<a>" * 200 + "</a>" * 200 + "</extensions>")
    with pytest.raises(RouteError, match="nested deeper"):
        load_gpx(_write(tmp_path, text))


def _two(lat: str, lon: str) -> bytes:
    return GPX11.format(f'<rte><rtept lat="{lat}" lon="{lon}"/><rtept lat="45" lon="-73"/></rte>').encode()


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "empty file"),
        (b"  \n", "empty file"),
        (b"<kml><Document/></kml>", "not a GPX file"),
        (b"<gpx><rte><rtept lat='1' lon='2'></gpx>", "not well-formed"),
        (b"hello, not xml", "not well-formed"),
        (GPX11.format('<rte><rtept lat="45" lon="-73"/></rte>').encode(), "1 distinct point"),
        (
            GPX11.format('<rte><rtept lat="45" lon="-73"/><rtept lat="45" lon="-73"/></rte>').encode(),
            "1 distinct point",
        ),
        (_two("95", "-73"), "outside"),
        (_two("45", "-200"), "outside"),
        (_two("nan", "-73"), "outside"),
        (_two("abc", "-73"), "invalid GPX"),
        (GPX11.format("<metadata/>").encode(), "waypoint list has no points"),
    ],
)
def test_bad_files_raise_route_error(tmp_path, content, message):
    with pytest.raises(RouteError, match=message) as info:
        load_gpx(_write(tmp_path, content))
    assert "\n" not in str(info.value)


def test_missing_file_directory_and_size_cap(tmp_path):
    with pytest.raises(RouteError, match="no such file"):
        load_gpx(tmp_path / "nope.gpx")
    with pytest.raises(RouteError, match="directory"):
        load_gpx(tmp_path)
    path = _write(tmp_path, FIG_2_2)
    with pytest.raises(RouteError, match="byte limit"):
        load_gpx(path, max_bytes=1000)
    assert len(load_gpx(path, max_bytes=len(FIG_2_2.encode()))) == 4
    with pytest.raises(RouteError, match="kind must be"):
        load_gpx(path, kind="tracks")


_TEMPLATE_PARTS = [
    '<gpx version="1.1">',
    "</gpx>",
    "<rte>",
    "</rte>",
    "<trk><trkseg>",
    "</trkseg></trk>",
    '<rtept lat="45.5" lon="-73.6"/>',
    '<trkpt lat="1e3" lon="x"/>',
    '<wpt lat="-90" lon="180"/>',
    "<extensions><gpxx:rpt/></extensions>",
    '<rtept lat="45.5001" lon="-73.6">',
    "</rtept>",
    "<!DOCTYPE gpx>",
    "<![CDATA[x]]>",
    "&amp;",
    "&lt;",
    '<?xml version="1.0"?>',
    "<name>é</name>",
]
_PARTS = st.lists(st.sampled_from(_TEMPLATE_PARTS), max_size=12).map(lambda p: "".join(p).encode())
_MIXED = st.lists(st.one_of(st.sampled_from(_TEMPLATE_PARTS), st.text(max_size=8)), max_size=10).map(
    lambda p: "".join(p).encode("utf-8", "surrogatepass")
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.one_of(st.binary(max_size=400), _PARTS, _MIXED))
def test_arbitrary_bytes_raise_only_route_error(tmp_path, data):
    path = tmp_path / "h.gpx"
    path.write_bytes(data)
    try:
        r = load_gpx(path)
    except RouteError as exc:
        assert "\n" not in str(exc)
    else:
        assert len(r) >= 2 and np.all(np.abs(r.lat_deg) <= 90.0)


# ---------------------------------------------------------------------------------- Route geometry


def _square(side: float, first_bearing: float, turn: float = 90.0) -> np.ndarray:
    pts = [np.zeros(2)]
    for k in range(4):
        b = math.radians(first_bearing + turn * k)
        pts.append(pts[-1] + side * np.array([math.sin(b), math.cos(b)]))
    pts[-1] = np.zeros(2)
    return np.array(pts)


def test_segments_turns_signs_and_closed():
    right = Route.from_local(_square(30.0, 0.0, 90.0), 45.5, -73.6)
    left = Route.from_local(_square(30.0, 0.0, -90.0), 45.5, -73.6)
    np.testing.assert_allclose(right.turns_deg, [90.0, 90.0, 90.0], atol=1e-6)  # §2.16: + = right
    np.testing.assert_allclose(left.turns_deg, [-90.0, -90.0, -90.0], atol=1e-6)
    assert right.closing_turn_deg == pytest.approx(90.0, abs=1e-6) and right.closed
    np.testing.assert_allclose([s.bearing_deg for s in right.segments], [0, 90, 180, 270], atol=1e-3)
    np.testing.assert_allclose([s.bearing_deg for s in left.segments], [0, 270, 180, 90], atol=1e-3)
    for r in (right, left):
        geod = [
            Geodesic.WGS84.Inverse(r.lat_deg[k], r.lon_deg[k], r.lat_deg[k + 1], r.lon_deg[k + 1])["s12"]
            for k in range(4)
        ]
        np.testing.assert_allclose([s.length_m for s in r.segments], geod, rtol=0, atol=1e-9)
        np.testing.assert_allclose(geod, 30.0, atol=1e-6)
    uturn = Route.from_local([[0, 0], [0, 10], [0, 0]], 45.5, -73.6)
    assert uturn.turns_deg[0] == pytest.approx(180.0) and not uturn.closed  # (-180, 180]
    assert Route.from_local([[0, 0], [10, 0], [10, 10], [0.4, 0]], 45.5, -73.6).closed
    assert not Route.from_local([[0, 0], [10, 0], [10, 10], [0.6, 0]], 45.5, -73.6).closed


def test_from_local_round_trip_and_datum():
    xy = np.array([[3.0, 4.0], [50.0, -20.0], [80.0, 10.0]])
    r = Route.from_local(xy, 45.5, -73.6, "r")
    np.testing.assert_allclose(r.xy_m, xy, atol=1e-6)
    assert (r.frame.lat0_deg, r.frame.lon0_deg) == (45.5, -73.6)
    plain = Route(r.lat_deg, r.lon_deg, "p")  # no datum: the first point
    # Another tangent plane: same up to its tilt (~|xy|/R rad), i.e. ~1e-5 m over 80 m.
    np.testing.assert_allclose(plain.xy_m, xy - xy[0], atol=1e-4)
    lengths = [s.length_m for s in r.segments]
    np.testing.assert_allclose(np.hypot(*np.diff(r.xy_m, axis=0).T), lengths, rtol=1e-6)
    with pytest.raises(RouteError, match="at least 2"):
        Route.from_local([[1.0, 1.0], [1.0, 1.0]], 45.5, -73.6)
    with pytest.raises(RouteError, match="zero length"):
        Route(np.array([45.5, 45.5, 45.6]), np.array([-73.6, -73.6, -73.6]))


def test_densify_keeps_vertices_and_spacing():
    r = Route.from_local([[0, 0], [0, 10.0], [7.5, 10.0], [7.5, 10.2]], 45.5, -73.6)
    pts = r.densify(2.0)
    assert len(pts) == 5 + 4 + 1 + 1  # ceil(10/2) + ceil(7.5/2) + ceil(0.2/2) steps, + the end
    steps = np.hypot(*np.diff(pts, axis=0).T)
    assert steps.max() <= 2.0 + 1e-9
    np.testing.assert_allclose(steps[:5], 2.0)
    np.testing.assert_allclose(steps[5:9], 1.875)
    for v in r.xy_m:
        assert np.min(np.hypot(*(pts - v).T)) < 1e-12
    assert steps.sum() == pytest.approx(np.hypot(*np.diff(r.xy_m, axis=0).T).sum())
    d = r.densified(2.0)
    np.testing.assert_allclose(d.xy_m, pts, atol=1e-6)
    with pytest.raises(RouteError):
        r.densify(0.0)


# ------------------------------------------------------------------------------------ §2.17 offset


def _angle(u: np.ndarray, v: np.ndarray) -> float:
    return math.acos(np.clip(u @ v / (np.linalg.norm(u) * np.linalg.norm(v)), -1.0, 1.0))


def _check_thesis_formula(centre: Route, off: Route, d: float) -> None:
    """A_rB_r = AB − AA_r·cosΘ1 − BB_r·cosΘ2, with AA_r and Θ measured on the two geometries.

    Θ1: angle at A between AA_r and AB; Θ2: angle at B between BB_r and BA. Lengths: geodesic.
    Also every offset segment lies on the parallel of its centreline segment at distance d.
    """
    c, o = np.asarray(centre.xy_m), np.asarray(off.xy_m)
    assert len(c) == len(o)
    for k in range(len(c) - 1):
        a, b, ar, br = c[k], c[k + 1], o[k], o[k + 1]
        th1, th2 = _angle(ar - a, b - a), _angle(br - b, a - b)
        expected = (
            centre.segments[k].length_m
            - np.linalg.norm(ar - a) * math.cos(th1)
            - np.linalg.norm(br - b) * math.cos(th2)
        )
        assert off.segments[k].length_m == pytest.approx(expected, abs=1e-6)
        n = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
        assert abs((ar - a) @ n) == pytest.approx(d, abs=1e-6)
        assert abs((br - a) @ n) == pytest.approx(d, abs=1e-6)


@pytest.mark.parametrize(("side", "sign"), [("right", -1.0), ("left", 1.0)])
def test_offset_thesis_square(side, sign):
    sq = load_gpx(DATA / "thesis_square.gpx")
    d = 1.5
    off = sq.offset(side, d)
    assert off.closed and len(off) == 5
    # Right turns: the right sidewalk is inside, each side shorter by 2 d; the left one 2 d longer.
    np.testing.assert_allclose([s.length_m for s in off.segments], 30.575 + sign * 2 * d, atol=1e-6)
    c, o = np.asarray(sq.xy_m), np.asarray(off.xy_m)
    np.testing.assert_allclose(np.hypot(*(o - c).T), d * math.sqrt(2.0), atol=1e-6)  # mitred corners
    _check_thesis_formula(sq, off, d)
    assert (off.frame.lat0_deg, off.frame.lon0_deg) == (sq.frame.lat0_deg, sq.frame.lon0_deg)


@pytest.mark.parametrize("side", ["right", "left"])
def test_offset_concave_polygon_matches_tan_half_turn(side):
    xy = [[0, 0], [6, 25], [22, 22], [17, 10], [32, 2], [20, -8], [0, 0]]  # turns +62..+112° and -85°
    r = Route.from_local(xy, 45.5, -73.6, "poly")
    d, s = 1.2, (1.0 if side == "right" else -1.0)
    off = r.offset(side, d)
    turns = np.concatenate([[r.closing_turn_deg], r.turns_deg, [r.closing_turn_deg]])
    assert np.any(turns > 0) and np.any(turns < 0)
    half_tan = np.tan(np.radians(turns) / 2.0)  # inside a turn a side loses d·tan(turn/2) at that end
    expected = [seg.length_m - s * d * (half_tan[k] + half_tan[k + 1]) for k, seg in enumerate(r.segments)]
    np.testing.assert_allclose([g.length_m for g in off.segments], expected, atol=1e-6)
    _check_thesis_formula(r, off, d)


def test_offset_thesis_staircase_fig_2_20_three_formulas():
    """Open route A→B (north), right at B (east) → C, left at C (north) → D; right sidewalk."""
    a, b, c, e = [0.0, 0.0], [0.0, 40.0], [25.0, 40.0], [25.0, 70.0]
    r = Route.from_local([a, b, c, e], 45.5, -73.6)
    d = 2.0
    off = r.offset("right", d)
    (A, B, C, D), (Ar, Br, Cr, Dr) = np.asarray(r.xy_m), np.asarray(off.xy_m)
    th1, th2, th3 = _angle(Ar - A, B - A), _angle(Br - B, A - B), _angle(Cr - C, D - C)
    assert math.cos(th1) == pytest.approx(0.0, abs=1e-9)  # open end: offset perpendicularly
    ab, bc, cd = (s.length_m for s in r.segments)
    ArBr, BrCr, CrDr = (s.length_m for s in off.segments)
    aar, bbr, ccr = (np.linalg.norm(v) for v in (Ar - A, Br - B, Cr - C))
    assert ArBr == pytest.approx(ab - aar * math.cos(th1) - bbr * math.cos(th2), abs=1e-6)
    assert BrCr == pytest.approx(bc - bbr * math.sin(th2) + ccr * math.sin(th3), abs=1e-6)
    assert CrDr == pytest.approx(cd - ccr * math.cos(th3), abs=1e-6)
    assert (ArBr, BrCr, CrDr) == pytest.approx((ab - d, bc, cd + d), abs=1e-6)
    np.testing.assert_allclose(Dr - D, [d, 0.0], atol=1e-6)


def test_offset_closed_start_on_straight_side_and_out_and_back():
    r = Route.from_local([[0, 5], [0, 10], [10, 10], [10, 0], [0, 0], [0, 5]], 45.5, -73.6)
    off = r.offset("right", 1.0)
    np.testing.assert_allclose(off.xy_m, [[1, 5], [1, 9], [9, 9], [9, 1], [1, 1], [1, 5]], atol=1e-6)
    np.testing.assert_allclose(
        r.offset("left", 1.0).xy_m, [[-1, 5], [-1, 11], [11, 11], [11, -1], [-1, -1], [-1, 5]], atol=1e-6
    )
    line = load_gpx(DATA / "thesis_line.gpx")
    o = line.offset("right", 1.5)  # U-turn at the far end: bevelled across the street, 2 d wide
    lengths = [s.length_m for s in o.segments]
    assert lengths == pytest.approx([45.14, 3.0, 45.14], abs=1e-4)
    assert np.hypot(*(np.asarray(o.xy_m)[0] - np.asarray(o.xy_m)[-1])) == pytest.approx(3.0, abs=1e-6)


def test_offset_errors():
    sq = load_gpx(DATA / "thesis_square.gpx")
    with pytest.raises(RouteError, match="side"):
        sq.offset("up", 1.0)
    with pytest.raises(RouteError, match="positive"):
        sq.offset("right", -1.0)
    with pytest.raises(RouteError, match="too large"):
        sq.offset("right", 16.0)  # more than half a 30.575 m side, inside the square


# -------------------------------------------------------------------------------- bundled routes


def test_bundled_thesis_routes(tmp_path):
    sq = load_gpx(DATA / "thesis_square.gpx", kind="route")
    assert len(sq) == 5 and sq.closed
    assert sq.total_length_m == pytest.approx(122.3, abs=0.05)
    np.testing.assert_allclose([s.length_m for s in sq.segments], 30.575, atol=0.01)
    assert (sq.lat_deg[0], sq.lon_deg[0]) == (45.50231, -73.62751) == (sq.lat_deg[-1], sq.lon_deg[-1])
    assert sq.segments[0].bearing_deg == pytest.approx(330.0, abs=0.01)
    np.testing.assert_allclose(sq.turns_deg, 90.0, atol=0.01)
    line = load_gpx(DATA / "thesis_line.gpx")
    assert len(line) == 3 and line.total_length_m == pytest.approx(2 * 45.14, abs=0.05)
    assert line.segments[0].length_m == pytest.approx(45.14, abs=0.01)
    for written in write_bundled_routes(tmp_path):  # the committed files are what the generator writes
        assert written.read_bytes() == (DATA / written.name).read_bytes()


def test_write_gpx_round_trip(tmp_path):
    r = Route.from_local([[0, 0], [12.5, 3.0], [20.0, -4.0]], 45.5, -73.6, "rt")
    write_gpx(r, tmp_path / "rt.gpx")
    back = load_gpx(tmp_path / "rt.gpx")
    np.testing.assert_array_equal(_latlon(back), _latlon(r))
    assert back.name == "rt"
