"""GPS error model: calibration against the thesis, Gauss-Markov bias, jumps, dropouts, 5 Hz, NMEA."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from classic.config import from_mapping
from classic.errors import ConfigError
from classic.gps.geo import EnuFrame
from classic.gps.nmea import NmeaReader, read_nmea_file
from wheelenv.sensors.gps import (
    GpsErrorConf,
    GpsSimulator,
    SensorError,
    gps_preset,
)
from wheelenv.sensors.gps_tools import measure_preset, write_demo_log

FRAME = EnuFrame(45.50231, -73.62751)
DEMO_LOG = Path(__file__).resolve().parents[1] / "wheelnav" / "data" / "thesis_square_gps18.nmea"
QUIET = {"bias_sigma_m": 0.0, "wander_sigma_m": 0.0, "noise_sigma_m": 0.0, "jump_rate_hz": 0.0}


def conf(**overrides) -> GpsErrorConf:
    return from_mapping(GpsErrorConf, overrides)


def sim(c: GpsErrorConf | str = "gps18-waas", seed: int = 0) -> GpsSimulator:
    return GpsSimulator(gps_preset(c) if isinstance(c, str) else c, FRAME, np.random.default_rng(seed))


def test_presets_and_config_errors():
    waas, nowaas, urban, rtk = (gps_preset(n) for n in ("gps18-waas", "gps18-nowaas", "urban", "rtk"))
    assert waas.rate_hz == 5.0 and waas.fix_quality == 2 and nowaas.fix_quality == 1 and rtk.fix_quality == 4
    assert urban.jump_rate_hz > 5 * waas.jump_rate_hz and urban.jump_max_m == 30.0
    with pytest.raises(ConfigError, match="unknown GPS preset"):
        gps_preset("gps19")
    with pytest.raises(ConfigError, match="unknown key"):
        from_mapping(GpsErrorConf, {"bias_sigma": 1.0})
    with pytest.raises(ConfigError):
        conf(jump_min_m=10.0, jump_max_m=5.0)
    with pytest.raises(ConfigError):
        conf(rate_hz=0.0)


def test_gps18_waas_calibration():
    # §2.9-2.10: with WAAS the thesis measured ~2-3 m RMS, 95 % under 5 m. 8 receivers x 24 h
    # (seeds 0-7; other seed sets of this size give RMS 2.36-2.50 m, p95 3.9-4.4 m).
    m = measure_preset("gps18-waas", hours=24.0, seeds=8)
    assert 2.0 <= m["rms_m"] <= 3.0
    assert m["p95_m"] < 5.0
    assert 2.0 <= m["jumps_per_h"] <= 6.0  # configured 1 per 15 min (minus the time spent jumping)


def test_gps18_nowaas_and_rtk_calibration():
    m = measure_preset("gps18-nowaas", hours=24.0, seeds=4)
    assert 8.5 <= m["rms_m"] <= 12.0 and 13.0 <= m["p95_m"] <= 21.0  # "10-15 m" without correction
    r = measure_preset("rtk", hours=6.0, seeds=1)
    assert r["rms_m"] < 0.05 and r["jumps_per_h"] == 0.0


def test_parked_receiver_moves_about_5_cm_per_reading():
    # §2.10, Fig 2.8: a parked receiver's consecutive readings differ by ~5 cm
    s = sim().error_series(5 * 3600)
    calm = ~np.any(s.jump != 0.0, axis=1)
    ok = calm[1:] & calm[:-1]
    step = np.hypot(*np.diff(s.total, axis=0).T)[ok]
    assert 0.04 < step.mean() < 0.06


def autocorr(x: np.ndarray, lag: int) -> float:
    x = x - x.mean()
    return float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))


def test_bias_and_wander_are_gauss_markov():
    # exp(-tau/T) autocorrelation and the configured stationary std, estimated from a 3 h run
    c = conf(**{**QUIET, "bias_sigma_m": 2.0, "bias_tau_s": 20.0, "wander_sigma_m": 0.5, "wander_tau_s": 5.0})
    s = sim(c, seed=1).error_series(3 * 3600 * 5)
    for series, sigma, tau in ((s.bias, 2.0, 20.0), (s.wander, 0.5, 5.0)):
        assert np.std(series) == pytest.approx(sigma, rel=0.08)
        for lag_s in (0.5 * tau, tau, 2.0 * tau):
            lag = round(lag_s * 5.0)
            for axis in (0, 1):
                assert autocorr(series[:, axis], lag) == pytest.approx(math.exp(-lag_s / tau), abs=0.06)
    assert abs(np.corrcoef(s.bias[:, 0], s.bias[:, 1])[0, 1]) < 0.1  # axes independent
    np.testing.assert_array_equal(s.total, s.bias + s.wander)  # the quiet parts really are zero


def runs(active: np.ndarray, values: np.ndarray):
    """(start, length, value) of runs of constant non-zero jump vectors."""
    out, i, n = [], 0, len(active)
    while i < n:
        if not active[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and active[j + 1] and np.array_equal(values[j + 1], values[i]):
            j += 1
        out.append((i, j - i + 1, values[i]))
        i = j + 1
    return out


def test_jumps_within_configured_bounds():
    c = conf(
        **{
            **QUIET,
            "jump_rate_hz": 1.0 / 20.0,
            "jump_min_m": 3.0,
            "jump_max_m": 30.0,
            "jump_min_s": 2.0,
            "jump_max_s": 30.0,
        }
    )
    hours = 6.0
    s = sim(c, seed=2).error_series(round(hours * 3600 * 5))
    active = np.any(s.jump != 0.0, axis=1)
    found = runs(active, s.jump)
    amp = np.array([np.hypot(*v) for _i, _n, v in found])
    dur = np.array([n for _i, n, _v in found]) / 5.0
    assert np.all((amp >= 3.0 - 1e-9) & (amp <= 30.0 + 1e-9))
    assert np.all((dur >= 2.0 - 0.1) & (dur <= 30.0 + 0.1))
    # log-uniform: median sqrt(lo hi); durations likewise (within the sampling error of ~400 jumps)
    assert np.median(amp) == pytest.approx(math.sqrt(3.0 * 30.0), rel=0.15)
    assert np.median(dur) == pytest.approx(math.sqrt(2.0 * 30.0), rel=0.15)
    # Poisson starts at 1/20 Hz while no jump is active: mean cycle = 20 s + mean duration
    mean_dur = (30.0 - 2.0) / math.log(15.0)
    assert len(found) == pytest.approx(hours * 3600 / (20.0 + mean_dur), rel=0.12)
    # the error returns: outside jumps the jump part is exactly zero
    assert np.all(s.jump[~active] == 0.0)


def test_shadow_raises_noise_and_jumps_and_drops_fixes():
    c = conf(jump_rate_hz=1.0 / 300.0, dropout_rate_hz=0.0, dropout_shadow_rate_hz=1.0 / 60.0)
    n = 3600 * 5
    clear = sim(c, seed=3).error_series(n, shadow=0.0)
    shade = sim(c, seed=3).error_series(n, shadow=1.0)
    assert np.std(shade.noise) == pytest.approx(c.noise_sigma_m * (1 + c.shadow_noise_gain), rel=0.05)
    assert np.std(clear.noise) == pytest.approx(c.noise_sigma_m, rel=0.05)
    jumps = [len(runs(np.any(x.jump != 0.0, axis=1), x.jump)) for x in (clear, shade)]
    assert jumps[1] > 4 * max(jumps[0], 1)
    assert clear.fix.all() and 0.05 < 1.0 - shade.fix.mean() < 0.5


def test_5hz_epochs_whatever_the_caller_rate():
    # fixes come exactly on the 5 Hz grid; the error at an epoch does not depend on the caller's rate
    results = {}
    for rate in (10.0, 50.0, 7.3):
        g = sim(seed=4)
        fixes = {}
        for k in range(round(60.0 * rate)):
            t = k / rate
            fix = g.sample(t, 1.0, 2.0)
            if fix is not None:
                assert g.sample(t, 1.0, 2.0) is None  # one fix per epoch
                fixes[round((fix.utc_s - g.conf.utc_start_s) * 5.0)] = (g.last_error_m, fix.t_s)
        results[rate] = fixes
    assert sorted(results[10.0]) == list(range(300)) == sorted(results[50.0])
    for k, (err, t) in results[50.0].items():
        assert results[10.0][k][0] == err  # bit for bit
        assert k / 5.0 <= t < k / 5.0 + 0.02 + 1e-9
    # a slower caller skips epochs but stays on the same error sequence
    for k, (err, _t) in results[7.3].items():
        assert results[10.0][k][0] == err


def test_one_epoch_path_equals_the_block_path_bit_for_bit():
    # sample() steps one epoch with Python floats; error_series() runs the same epochs with arrays. With
    # frequent jumps and dropouts, over block boundaries (2048 epochs), the two agree exactly.
    c = conf(
        jump_rate_hz=1.0 / 5.0,
        jump_min_s=0.2,
        jump_max_s=3.0,
        dropout_rate_hz=1.0 / 4.0,
        dropout_min_s=0.2,
        dropout_max_s=2.0,
        shadow_noise_gain=3.0,
        shadow_wander_gain=2.0,
    )
    n, shadow = 5000, 0.4
    ref = sim(c, seed=12).error_series(n, shadow=shadow)
    g = sim(c, seed=12)
    got = {name: [] for name in ("bias", "wander", "jump", "noise", "fix")}
    for k in range(n):
        assert g.sample(k / 5.0, 0.0, 0.0, shadow=shadow) is not None
        p = g.last_parts
        for name in got:
            got[name].append(getattr(p, name))
        assert p.jumping == bool(np.any(ref.jump[k] != 0.0))
    for name, values in got.items():
        assert np.array_equal(np.array(values), getattr(ref, name)), name
    assert len(runs(np.any(ref.jump != 0.0, axis=1), ref.jump)) > 300 and np.count_nonzero(~ref.fix) > 200
    # a caller that skips epochs at random mixes both paths and stays on the same sequence
    g, rng, k = sim(c, seed=12), np.random.default_rng(0), 0
    while k < n - 10:
        k += int(rng.integers(1, 4))
        g.sample(k / 5.0, 0.0, 0.0, shadow=shadow)
        p = g.last_parts
        assert p.fix == ref.fix[k] and p.total == tuple(ref.total[k].tolist()), k


def test_utc_date_rolls_over_at_midnight_and_year_end():
    g = sim(conf(utc_start_s=86400.0 - 0.6, date="2010-12-31"))
    fixes = [g.sample(0.2 * k, 0.0, 0.0) for k in range(6)]
    assert [f.date for f in fixes] == ["2010-12-31"] * 3 + ["2011-01-01"] * 3
    assert [f.utc_s for f in fixes] == pytest.approx([86399.4, 86399.6, 86399.8, 0.0, 0.2, 0.4], abs=1e-9)
    assert b",311210," in g.nmea(fixes[2]) and b",010111," in g.nmea(fixes[3])  # RMC ddmmyy
    g = sim(conf(utc_start_s=0.0, date="2012-02-28"))
    days = {g.sample(0.2 * k, 0.0, 0.0).date for k in range(0, 2 * 86400 * 5 + 1, 86400 * 5)}
    assert days == {"2012-02-28", "2012-02-29", "2012-03-01"}  # leap day


def test_fix_position_is_truth_plus_error():
    g = sim(seed=5)
    for k in range(20):
        t = 0.2 * k
        x, y = 3.0 + 0.8 * t, -2.0
        fix = g.sample(t, x, y)
        ex, ey = g.last_error_m
        xe, ye = FRAME.to_local(fix.lat_deg, fix.lon_deg)
        assert xe == pytest.approx(x + ex, abs=1e-6) and ye == pytest.approx(y + ey, abs=1e-6)
        assert g.last_parts.total == (ex, ey)


def test_dropouts_give_no_position():
    g = sim(seed=6)
    fix = g.sample(0.0, 0.0, 0.0, dropout=True)
    assert fix is not None and not fix.has_fix and fix.lat_deg is None and fix.lon_deg is None
    assert fix.quality == 0 and g.last_error_m is None
    reader = NmeaReader()
    decoded = reader.feed(g.nmea(fix), 0.0) + reader.flush()
    assert len(decoded) == 1 and not decoded[0].has_fix and decoded[0].lat_deg is None
    assert g.sample(0.2, 0.0, 0.0).has_fix  # back after the forced outage
    c = conf(dropout_rate_hz=1.0 / 10.0, dropout_min_s=1.0, dropout_max_s=5.0)
    s = sim(c, seed=7).error_series(5 * 1800)
    lost = runs(~s.fix, np.zeros((len(s.fix), 2)))
    lengths = np.array([n for _i, n, _v in lost]) / 5.0
    assert len(lengths) > 50 and lengths.min() >= 1.0 - 1e-9 and lengths.max() <= 5.0 + 1e-9


def test_nmea_round_trip_and_checksums():
    g = sim("urban", seed=8)
    reader = NmeaReader()
    sent, decoded = {}, []
    for k in range(400):
        t = 0.1 * k
        fix = g.sample(t, 0.7 * t, 0.1 * t, shadow=0.5 if k > 200 else 0.0)
        if fix is not None:
            sent[fix.utc_s] = fix
            data = g.nmea(fix)
            for line in data.split(b"\r\n")[:-1]:  # every sentence checksummed
                body, cs = line[1:].split(b"*")
                xor = 0
                for byte in body:
                    xor ^= byte
                assert int(cs, 16) == xor
            decoded += reader.feed(data, t)
    decoded += reader.flush()
    assert sum(reader.stats.rejected_dict().values()) == 0 and len(decoded) == len(sent) == 200
    res = 0.5e-5 / 60.0  # half a unit of the 5th decimal of the minutes, in degrees
    for got in decoded:
        want = sent[got.utc_s]
        assert got.has_fix == want.has_fix
        if not want.has_fix:
            continue
        assert got.lat_deg == pytest.approx(want.lat_deg, abs=res + 1e-12)
        assert got.lon_deg == pytest.approx(want.lon_deg, abs=res + 1e-12)
        for name in (
            "quality",
            "fix_mode",
            "num_sats",
            "hdop",
            "pdop",
            "vdop",
            "alt_m",
            "geoid_sep_m",
            "hpe_m",
            "vpe_m",
            "epe_m",
            "date",
            "course_deg",
        ):
            assert getattr(got, name) == pytest.approx(getattr(want, name), abs=1e-9), name
        if want.speed_m_s is not None:
            assert got.speed_m_s == pytest.approx(want.speed_m_s, abs=0.006 * 0.5144)


def test_hdop_and_epe_track_the_error_only_loosely():
    g = sim(conf(jump_rate_hz=1.0 / 30.0, dropout_shadow_rate_hz=0.0), seed=9)
    rows = []
    for k in range(5 * 1200):
        fix = g.sample(0.2 * k, 0.0, 0.0, shadow=0.0 if k < 3000 else 0.6)
        rows.append((fix.hpe_m, fix.hdop, g.last_parts.jumping, math.hypot(*g.last_error_m)))
    hpe, hdop, jumping, err = (np.array(c, dtype=float) for c in zip(*rows, strict=True))
    clear = np.arange(len(hpe)) < 3000
    # the estimate rises with the shadow (what the receiver sees) ...
    assert hpe[~clear].mean() > 1.5 * hpe[clear].mean() and hdop[~clear].mean() > hdop[clear].mean()
    # ... but barely with a jump the receiver cannot see, although the true error leaps by metres
    m = clear & (jumping > 0)
    c = clear & (jumping == 0)
    assert err[m].mean() > err[c].mean() + 2.0
    assert hpe[m].mean() < 1.3 * hpe[c].mean()


def test_deterministic_per_seed():
    def stream(seed):
        g = sim("urban", seed)
        out = b""
        for k in range(300):
            fix = g.sample(0.1 * k, 0.5 * k * 0.1, 0.0, shadow=0.3)
            if fix is not None:
                out += g.nmea(fix)
        return out

    assert stream(1) == stream(1) and stream(1) != stream(2)


def test_bad_input():
    g = sim()
    with pytest.raises(SensorError):
        g.sample(0.0, 0.0, 0.0, shadow=1.5)
    g.sample(1.0, 0.0, 0.0)
    with pytest.raises(SensorError):
        g.sample(0.5, 0.0, 0.0)
    with pytest.raises(SensorError):
        g.sample(2.0, float("nan"), 0.0)


def test_demo_log_is_reproducible(tmp_path):
    a, b = tmp_path / "a.nmea", tmp_path / "b.nmea"
    n = write_demo_log(a, seed=0)
    write_demo_log(b, seed=0)
    assert a.read_bytes() == b.read_bytes()
    # the bundled file is this generator's output (regenerate it with
    # `.venv/bin/python -m wheelenv.sensors.gps --write-demo-log wheelnav/data/thesis_square_gps18.nmea`)
    assert DEMO_LOG.read_bytes() == a.read_bytes()
    assert a.read_bytes().startswith(b"# ")
    fixes, stats = read_nmea_file(DEMO_LOG)
    assert len(fixes) == n and sum(stats.rejected_dict().values()) == 0 and all(f.has_fix for f in fixes)
    # 10 s parked, then 122 m at 0.8 m/s: ~3 min of 5 Hz epochs around the thesis' test point
    assert 150 * 5 < n < 220 * 5
    xy = np.array([FRAME.to_local(f.lat_deg, f.lon_deg) for f in fixes])
    assert np.hypot(*xy.T).max() < 60.0
    write_demo_log(b, seed=1)
    assert a.read_bytes() != b.read_bytes()
