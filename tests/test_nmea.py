"""classic.gps.nmea: decoding checked against gpsd's expected outputs, robustness, epochs, LatestFix."""

from __future__ import annotations

import dataclasses
import datetime
import itertools
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pynmeagps.nmeahelpers import calc_checksum

from classic.gps.geo import distance_m
from classic.gps.nmea import (
    MAX_LINE,
    LatestFix,
    NmeaReader,
    format_lat,
    format_lon,
    nmea_sentence,
    read_nmea_file,
)
from classic.types import GpsFix

GPSD_LOGS = {
    # log: (our epochs, epochs gpsd reports a TPV for). garmin48: gpsd reports the first RMC/GGA
    # epoch and then only the GLL epochs (its cycle detection drops the RMC/GGA ones after that);
    # ublox-lea-5h: the lone RMC at 08:37:36 just before the gap gets no TPV.
    "garmin15x": (7, 7),
    "garmin17n": (2, 2),
    "garmin48": (14, 8),
    "haicom-305N": (74, 74),
    "ublox-lea-5h": (20, 19),
}
_TIME_FIELD = {"GGA": 1, "RMC": 1, "GLL": 5, "ZDA": 1}


def _utc_us(hhmmss: str) -> int:
    sec = float(hhmmss[4:])
    return (int(hhmmss[:2]) * 3600 + int(hhmmss[2:4]) * 60) * 1_000_000 + round(sec * 1e6)


def gpsd_epochs(chk_path) -> dict[int, dict]:
    """The last TPV gpsd printed for each epoch, keyed by UTC microseconds of the day.

    Matching rule: gpsd prints a (partial) TPV after some sentences; each TPV belongs to the epoch
    of the last time-carrying sentence (GGA/RMC/GLL/ZDA) echoed before it in the .chk. This places
    the TPVs gpsd prints without a "time" (no fix yet) too. The last TPV of an epoch is its most
    complete one (after all of the epoch's sentences).
    """
    epochs: dict[int, dict] = {}
    key = None
    for raw in chk_path.read_text(encoding="latin-1").splitlines():
        if raw.startswith("$"):
            fields = raw.split("*")[0].split(",")
            idx = _TIME_FIELD.get(fields[0][3:])
            if idx is not None and len(fields) > idx and fields[idx]:
                key = _utc_us(fields[idx])
        elif raw.startswith("{"):
            record = json.loads(raw)
            if record["class"] == "TPV":
                assert key is not None, "a TPV before any timed sentence"
                epochs[key] = record
    return epochs


def _iso_utc(fix: GpsFix) -> str:
    day = datetime.datetime.fromisoformat(fix.date).replace(tzinfo=datetime.UTC)
    return (day + datetime.timedelta(seconds=fix.utc_s)).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"


@pytest.mark.parametrize("name", sorted(GPSD_LOGS))
def test_matches_gpsd_tpv(shared_data, name):
    fixes, stats = read_nmea_file(shared_data / "nmea" / f"{name}.log")
    ours = {round(f.utc_s * 1e6): f for f in fixes}
    tpvs = gpsd_epochs(shared_data / "nmea" / f"{name}.log.chk")
    n_epochs, n_matched = GPSD_LOGS[name]
    assert len(fixes) == stats.epochs == len(ours) == n_epochs
    assert len(tpvs) == n_matched
    mode_differences = []
    for key, tpv in tpvs.items():
        fix = ours[key]  # KeyError = gpsd saw an epoch we did not
        if "time" in tpv:
            assert _iso_utc(fix) == tpv["time"]
        assert fix.has_fix == (tpv["mode"] >= 2)
        if "lat" in tpv:
            assert fix.lat_deg == pytest.approx(tpv["lat"], abs=1e-7)
            assert fix.lon_deg == pytest.approx(tpv["lon"], abs=1e-7)
        else:
            assert fix.lat_deg is None and fix.lon_deg is None and fix.quality == 0
        if fix.fix_mode is not None and fix.fix_mode != tpv["mode"]:
            mode_differences.append((fix.utc_s, fix.fix_mode, tpv["mode"], fix.alt_m))
    if name == "haicom-305N":
        # The one disagreement: GSA says 2D, gpsd says 3D because the GGA carried an altitude (gpsd
        # takes 3D from GGA's altitude). We report what the receiver said (GSA).
        assert mode_differences == [(35587.801, 2, 3, 3.0)]
    else:
        assert mode_differences == []


def test_garmin_fields(shared_data):
    fixes, stats = read_nmea_file(shared_data / "nmea" / "garmin15x.log")
    first = fixes[0]
    assert (first.hpe_m, first.vpe_m, first.epe_m) == (7.6, 41.7, 42.4)  # PGRME,7.6,M,41.7,M,42.4,M
    assert first.quality == 2 and first.fix_mode == 3 and first.num_sats == 8
    assert (first.hdop, first.pdop, first.vdop) == (1.1, 1.4, 0.9)
    assert first.speed_m_s == pytest.approx(5.3 * 1852 / 3600)  # RMC 005.3 knots
    assert first.alt_m == 1577.4 and first.geoid_sep_m == -24.6
    assert stats.rejected_dict() == dict.fromkeys(stats.rejected_dict(), 0)
    assert stats.comments == 9


def test_garmin48_quirks(shared_data):
    fixes, stats = read_nmea_file(shared_data / "nmea" / "garmin48.log")
    assert stats.rejected["checksum"] == 1  # line 84: GPGSV with the one-digit checksum *7
    gll = [f for f in fixes if f.alt_m is None]  # the GLL epochs, 1 s after each RMC/GGA
    assert [f.utc_s - 82388 for f in gll] == [1, 3, 5, 7, 9, 25, 27]
    assert all(f.has_fix and f.quality == 1 and f.date == "2001-06-06" for f in gll)


def test_haicom_no_fix_then_fix(shared_data):
    fixes, _ = read_nmea_file(shared_data / "nmea" / "haicom-305N.log")
    no_fix = [f for f in fixes if not f.has_fix]
    assert len(no_fix) == 6 and fixes[:6] == no_fix  # RMC 'V' / GGA quality 0 at the start
    assert all(f.lat_deg is None and f.speed_m_s is None and f.alt_m is None for f in no_fix)
    assert [f.hdop for f in no_fix] == [None] * 5 + [17.0]  # DOP 0.0 (no fix) -> None; line 34: 17.0
    lats = [f.lat_deg for f in fixes if f.has_fix]
    lons = [f.lon_deg for f in fixes if f.has_fix]
    assert 20 < distance_m(min(lats), min(lons), max(lats), max(lons)) < 60  # header: ~46 m spread


def test_ublox_neo_m9n_gn_talker(shared_data):
    fixes, stats = read_nmea_file(shared_data / "nmea" / "ublox-neo-m9n-nmea.log")
    assert len(fixes) == 61 and all(f.has_fix for f in fixes)
    assert stats.sentences["GGA"] == stats.sentences["RMC"] == stats.sentences["ZDA"] == 61
    assert [round(b.utc_s - a.utc_s, 6) for a, b in itertools.pairwise(fixes)] == [1.0] * 60
    assert {f.date for f in fixes} == {"2020-07-11"} and {f.fix_mode for f in fixes} == {3}
    lat0 = sum(f.lat_deg for f in fixes) / 61
    lon0 = sum(f.lon_deg for f in fixes) / 61
    assert max(distance_m(lat0, lon0, f.lat_deg, f.lon_deg) for f in fixes) < 5.0  # stationary
    assert all(f.speed_m_s < 0.5 and f.hdop < 1.0 for f in fixes)


# ---- robustness ------------------------------------------------------------------------------

GGA = "GPGGA,225308,4527.458,S,16709.165,E,1,05,2.1,14.7,M,1.1,M,,"
RMC = "GPRMC,225308,A,4527.458,S,16709.165,E,000.0,094.5,060601,024.1,E"


def _decode(data: bytes) -> tuple[list[GpsFix], NmeaReader]:
    reader = NmeaReader()
    fixes = reader.feed(data, 0.0)
    return fixes + reader.flush(), reader


@pytest.mark.parametrize(
    ("line", "reason"),
    [
        (b"$GPGGA,225308,4527.458,S,16709.165,E,1,05,2.1,14.7,M,1.1,M,,*54\r\n", "checksum"),
        (b"$GPGSV,3,3,11,25,20,108,00,27,08,281,00,28,17,339,39,,,,*7\r\n", "checksum"),
        (b"$GPGGA,225308,4527.458,S,16709.165,E,1,05,2.1,14.7,M,1.1,M,,\r\n", "no_checksum"),
        (nmea_sentence("GPGGA,225308,4527.458").encode(), "parse"),  # truncated
        (nmea_sentence("GPGGA,225308,45z7.458,S,16709.165,E,1,05,2.1,14.7,M,1.1,M,,").encode(), "parse"),
        (nmea_sentence("GPGGA,225308,4527.458,X,16709.165,E,1,05,2.1,14.7,M,1.1,M,,").encode(), "parse"),
        (nmea_sentence("GPGGA,225308,4567.458,S,16709.165,E,1,05,2.1,14.7,M,1.1,M,,").encode(), "parse"),
        (nmea_sentence("GPGGA,225308,4527.458,S,16709.165,E,x,05,2.1,14.7,M,1.1,M,,").encode(), "parse"),
        (nmea_sentence(GGA.lower()).encode(), "parse"),
        (nmea_sentence("GPXYZ,1,2,3").encode(), "unknown"),
        (b"$GPGGA," + b"9" * MAX_LINE + b"*00\r\n", "too_long"),
        (b"\xff\xfe garbage \x00\r\n", "garbage"),
    ],
)
def test_each_reject_reason(line, reason):
    fixes, reader = _decode(line)
    assert fixes == [] and reader.stats.rejected == {reason: 1}


def test_stray_bytes_before_dollar_and_line_endings():
    clean, _ = _decode(nmea_sentence(GGA).encode() + nmea_sentence(RMC).encode())
    for sep in (b"\r\n", b"\n", b"\r", b"\n\n\r"):
        data = b"\x00\xffjunk" + nmea_sentence(GGA).encode().rstrip() + sep + nmea_sentence(RMC).encode()
        fixes, reader = _decode(data.replace(b"\r\n", sep))
        assert fixes == clean and reader.stats.rejected == {"garbage": 1}
    assert len(clean) == 1 and clean[0].lat_deg == pytest.approx(-(45 + 27.458 / 60))


def test_empty_fields_mean_no_fix_not_zero():
    fixes, reader = _decode(
        (nmea_sentence("GPGGA,225308,,,,,0,00,,,M,,M,,") + nmea_sentence("GPRMC,225308,V,,,,,,,060601,,,N")).encode()
    )
    assert reader.stats.sentences == {"GGA": 1, "RMC": 1}
    (fix,) = fixes
    assert fix.lat_deg is None and fix.lon_deg is None and fix.quality == 0 and not fix.has_fix
    assert fix.utc_s == 82388.0 and fix.date == "2001-06-06" and fix.hdop is None


@pytest.mark.parametrize(
    "sentences",
    [
        [GGA.replace(",1,05,", ",0,05,"), RMC],  # GGA quality 0
        [GGA, RMC.replace(",A,", ",V,")],  # RMC status V
        ["GPGLL,4527.458,S,16709.165,E,225308,V"],  # GLL status V
    ],
)
def test_invalid_flags_mean_no_fix(sentences):
    fixes, _ = _decode("".join(nmea_sentence(s) for s in sentences).encode())
    assert len(fixes) == 1 and fixes[0].lat_deg is None and fixes[0].quality == 0


def test_epoch_merging_timeless_sentences_and_flush():
    reader = NmeaReader()
    out = reader.feed(nmea_sentence(RMC).encode(), 1.0)
    out += reader.feed(nmea_sentence(GGA).encode(), 1.1)
    out += reader.feed(nmea_sentence("GPGSA,A,3,01,,,,13,20,22,,,,28,,3.1,2.1,2.0").encode(), 1.2)
    out += reader.feed(nmea_sentence("GPVTG,94.5,T,,M,1.0,N,1.852,K,A").encode(), 1.2)
    out += reader.feed(nmea_sentence("PGRME,9.1,M,15.0,M,12.0,M").encode(), 1.2)
    assert out == []  # still the same epoch
    out = reader.feed(nmea_sentence(RMC.replace("225308", "225309")).encode(), 2.0)
    assert len(out) == 1
    fix = out[0]
    assert fix.t_s == 1.0 and fix.utc_s == 82388.0 and fix.fix_mode == 3 and fix.pdop == 3.1
    assert (fix.hpe_m, fix.vpe_m, fix.epe_m) == (9.1, 15.0, 12.0)
    assert fix.speed_m_s == 0.0 and fix.course_deg == 94.5  # RMC wins over VTG
    assert fix.alt_m == 14.7 and fix.quality == 1
    (last,) = reader.flush()
    assert last.utc_s == 82389.0 and last.t_s == 2.0 and last.date == "2001-06-06" and last.alt_m is None
    assert reader.flush() == []


def test_memory_is_bounded_on_endless_line():
    reader = NmeaReader()
    for _ in range(200):
        reader.feed(b"A" * 5000, 0.0)
        assert len(reader._buf) <= MAX_LINE
    fixes = reader.feed(b"junk$" + nmea_sentence(GGA).encode()[1:], 0.0) + reader.flush()
    assert len(fixes) == 1 and fixes[0].has_fix and reader.stats.rejected == {"too_long": 1}


# ---- helpers for the simulator -----------------------------------------------------------------


def test_nmea_sentence_checksum_matches_pynmeagps():
    for body in (GGA, RMC, "PGRME,9.1,M,15.0,M,12.0,M", ""):
        text = nmea_sentence(body)
        assert text == f"${body}*{calc_checksum(body)}\r\n"
    assert nmea_sentence(GGA) == "$" + GGA + "*53\r\n"  # garmin48.log line 17


@settings(max_examples=200, deadline=None)
@given(st.floats(-89.99999, 89.99999), st.floats(-179.99999, 179.99999))
def test_format_lat_lon_round_trip(lat, lon):
    (la, ns), (lo, ew) = format_lat(lat), format_lon(lon)
    fixes, _ = _decode(nmea_sentence(f"GNGGA,120000.00,{la},{ns},{lo},{ew},1,08,0.9,10.0,M,0.0,M,,").encode())
    assert fixes[0].lat_deg == pytest.approx(lat, abs=1e-7)  # 5 decimals of minutes: 1.7e-7 deg / 2
    assert fixes[0].lon_deg == pytest.approx(lon, abs=1e-7)


def test_format_carries_rounded_minutes():
    assert format_lat(45.9999999999) == ("4600.00000", "N")
    assert format_lon(-7.5, decimals=4) == ("00730.0000", "W")
    with pytest.raises(ValueError):
        format_lat(91.0)


# ---- 5 Hz receiver, 10 Hz loop -------------------------------------------------------------------


def test_latest_fix_ages_at_10hz_with_5hz_receiver():
    latest = LatestFix()
    assert latest.latest(0.0) == (None, math.inf)
    ages, seen = [], []
    for tick in range(10):  # 10 Hz loop; a fix arrives every 0.2 s
        now = tick / 10
        if tick % 2 == 0:
            latest.update(GpsFix(t_s=now, lat_deg=45.0, lon_deg=-73.0, quality=1 if tick < 6 else 0))
        fix, age = latest.latest(now)
        ages.append(round(age, 9))
        seen.append(fix.t_s)
    assert ages == [0.0, 0.1] * 5
    assert seen == [0.0, 0.0, 0.2, 0.2, 0.4, 0.4, 0.6, 0.6, 0.8, 0.8]
    valid, age = latest.latest_valid(0.9)
    assert valid.t_s == 0.4 and age == pytest.approx(0.5)
    latest.update(GpsFix(t_s=0.1))  # older than the current: ignored
    assert latest.latest(1.0)[0].t_s == 0.8


# ---- properties ------------------------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600), st.lists(st.integers(1, 80), max_size=20))
def test_never_raises_on_arbitrary_bytes(data, cuts):
    reader = NmeaReader(max_line=64)
    pos = 0
    for n in cuts:
        reader.feed(data[pos : pos + n], float(pos))
        pos += n
    reader.feed(data[pos:], 1.0)
    reader.flush()
    assert len(reader._buf) == 0


def _no_t(fixes):
    return [dataclasses.replace(f, t_s=0.0) for f in fixes]


@pytest.fixture(scope="module")
def ublox_log(shared_data) -> bytes:
    return (shared_data / "nmea" / "ublox-lea-5h.log").read_bytes()


@settings(max_examples=40, deadline=None)
@given(cuts=st.lists(st.integers(1, 400), min_size=1, max_size=60))
def test_chunking_does_not_change_fixes(ublox_log, cuts):
    whole, _ = _decode(ublox_log)
    reader, fixes, pos = NmeaReader(), [], 0
    for n in cuts:
        fixes += reader.feed(ublox_log[pos : pos + n], 0.0)
        pos += n
    fixes += reader.feed(ublox_log[pos:], 0.0) + reader.flush()
    assert _no_t(fixes) == _no_t(whole) and len(whole) == 20


@settings(max_examples=40, deadline=None)
@given(
    garbage=st.lists(st.binary(max_size=300).map(lambda b: b.replace(b"*", b"")), min_size=1, max_size=40),
    seed=st.integers(0, 2**32 - 1),
)
def test_garbage_between_lines_loses_no_sentence(ublox_log, garbage, seed):
    """Garbage (without '*', so it cannot pass for a sentence) at line boundaries, on the same line as
    the next sentence or on lines of its own: every real sentence still decodes."""
    rng = np.random.default_rng(seed)
    lines = ublox_log.splitlines(keepends=True)
    at = sorted(rng.integers(0, len(lines) + 1, size=len(garbage)).tolist())
    mixed, prev = [], 0
    for idx, junk in zip(at, garbage, strict=True):
        mixed += [*lines[prev:idx], junk]
        prev = idx
    mixed += lines[prev:]
    clean_fixes, clean = _decode(ublox_log)
    fixes, dirty = _decode(b"".join(mixed))
    assert dirty.stats.sentences == clean.stats.sentences
    assert _no_t(fixes) == _no_t(clean_fixes)
