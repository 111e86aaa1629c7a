"""Wheel-encoder model: integer ticks, speed resolution, thesis noise sigmas, systematic errors, slip."""

from __future__ import annotations

import math

import numpy as np
import pytest

from classic.config import from_mapping
from classic.errors import ConfigError
from wheelenv.sensors.errors import SensorError
from wheelenv.sensors.odometry import OdometryConf, WheelEncoders

EXACT = {
    "sigma_v_m_s": 0.0,
    "sigma_omega_rad_s": 0.0,
    "radius_error_std": 0.0,
    "track_error_std": 0.0,
    "turn_slip_gain_s_rad": 0.0,
    "turn_slip_noise": 0.0,
}


def encoders(seed: int = 0, **overrides) -> WheelEncoders:
    return WheelEncoders(from_mapping(OdometryConf, overrides), np.random.default_rng(seed))


def run(enc: WheelEncoders, v: float, w: float, n: int, dt: float = 0.1):
    out = [enc.measure(k * dt, v, w, dt) for k in range(1, n + 1)]
    return np.array([o.v_m_s for o in out]), np.array([o.omega_rad_s for o in out]), out


def test_defaults_are_the_thesis_values():
    c = OdometryConf()
    assert (c.sigma_v_m_s, c.sigma_omega_rad_s) == (0.0022, 0.0135)
    assert (c.wheel_radius_m, c.track_width_m, c.ticks_per_rev, c.ref_dt_s) == (0.17, 0.55, 4096, 0.1)
    with pytest.raises(ConfigError, match="sigma_V"):
        from_mapping(OdometryConf, {"sigma_V": 0.1})
    with pytest.raises(ConfigError):
        from_mapping(OdometryConf, {"wheel_radius_m": -0.1})


def test_integer_ticks_and_speed_resolution():
    enc = encoders(**EXACT)
    v, dt, n = 0.37, 0.1, 200
    vs, ws, out = run(enc, v, 0.0, n, dt)
    q = 2.0 * math.pi * 0.17 / 4096  # m per count
    for k, o in enumerate(out, start=1):
        assert isinstance(o.left_ticks, int) and isinstance(o.right_ticks, int)
        expected = math.floor(k * v * dt / q)
        assert abs(o.left_ticks - expected) <= 1 and o.left_ticks == o.right_ticks
    counts = np.array([o.left_ticks for o in out])
    assert np.mean(counts == np.floor(np.arange(1, n + 1) * v * dt / q)) > 0.95
    # every measured speed is a whole number of counts per period; no turn measured on a straight
    per = vs * dt / q
    np.testing.assert_allclose(per, np.round(per), atol=1e-9)
    assert set(np.round(per).astype(int)) <= {math.floor(v * dt / q), math.ceil(v * dt / q)}
    assert np.all(ws == 0.0)
    # counts are cumulative: the mean speed is exact up to one count over the run
    assert abs(vs.mean() - v) <= q / (n * dt) + 1e-12


def test_turn_resolution():
    enc = encoders(**EXACT)
    _vs, ws, _ = run(enc, 0.0, 0.4, 100)
    step = (2.0 * math.pi * 0.17 / 4096) / (0.55 * 0.1)  # Omega resolution: one count on one wheel
    per = ws / step
    np.testing.assert_allclose(per, np.round(per), atol=1e-9)
    assert abs(ws.mean() - 0.4) < step / 10


@pytest.mark.parametrize(("v", "w"), [(1.0, 0.0), (0.5, 0.5)])
def test_noise_std_is_the_thesis_sigma(v, w):
    enc = encoders(3, **{**EXACT, "sigma_v_m_s": 0.0022, "sigma_omega_rad_s": 0.0135})
    vs, ws, _ = run(enc, v, w, 20000)
    assert np.std(vs) == pytest.approx(0.0022, rel=0.04)
    assert np.std(ws) == pytest.approx(0.0135, rel=0.04)
    assert abs(vs.mean() - v) < 1e-4 and abs(ws.mean() - w) < 5e-4


def test_noise_scales_with_period_and_stops_at_rest():
    enc = encoders(4, radius_error_std=0.0, track_error_std=0.0)
    vs, ws, _ = run(enc, 1.0, 0.0, 20000, dt=0.05)
    assert np.std(vs) == pytest.approx(0.0022 * math.sqrt(2.0), rel=0.04)
    assert np.std(ws) == pytest.approx(0.0135 * math.sqrt(2.0), rel=0.04)
    ticks = (enc.left_ticks, enc.right_ticks)
    vs, ws, _ = run(enc, 0.0, 0.0, 50)
    assert np.all(vs == 0.0) and np.all(ws == 0.0) and (enc.left_ticks, enc.right_ticks) == ticks


def test_systematic_errors_drawn_once_per_episode():
    enc = encoders(5, sigma_v_m_s=0.0, sigma_omega_rad_s=0.0, turn_slip_gain_s_rad=0.0, turn_slip_noise=0.0)
    el, er = enc.radius_error
    assert 0.0 < abs(el) < 0.02 and el != er and enc.track_error != 0.0
    v = 1.0
    vs, ws, _ = run(enc, v, 0.0, 500)
    # oracle: each wheel travels v dt, the odometry reads it with its own calibrated radius
    assert vs.mean() == pytest.approx(v * (1.0 + (el + er) / 2.0), abs=2e-5)
    assert ws.mean() == pytest.approx(v * (er - el) / enc.track_hat_m, abs=2e-5)
    _vs, ws, _ = run(enc, 0.0, 0.5, 500)
    assert ws.mean() == pytest.approx(0.5 * 0.55 / enc.track_hat_m * (1 + (el + er) / 2), abs=2e-4)
    same = encoders(5)
    other = encoders(6)
    assert same.radius_error == enc.radius_error and other.radius_error != enc.radius_error


def test_slip_grows_with_turn_rate():
    gain = 0.03
    for w in (0.2, 0.8):
        enc = encoders(**{**EXACT, "turn_slip_gain_s_rad": gain})
        _vs, ws, _ = run(enc, 0.5, w, 300)
        assert ws.mean() / w - 1.0 == pytest.approx(gain * w, abs=2e-3 * 0.2 / w)
    # the random part: std grows with |omega|
    stds = []
    for w in (0.2, 0.8):
        enc = encoders(1, **{**EXACT, "turn_slip_noise": 0.05})
        _vs, ws, _ = run(enc, 0.5, w, 4000)
        stds.append(np.std(ws))
    assert stds[1] == pytest.approx(0.05 * 0.8, rel=0.08) and stds[0] == pytest.approx(0.05 * 0.2, rel=0.15)


def test_wheel_angles_path_shares_the_model():
    # the chair's true wheel angles for a constant (v, omega) give the same odometry as measure()
    conf = {"turn_slip_gain_s_rad": 0.0, "turn_slip_noise": 0.0}
    a, b = encoders(9, **conf), encoders(9, **conf)
    v, w, dt, r, half = 0.6, 0.3, 0.1, 0.17, 0.275
    for k in range(1, 300):
        oa = a.measure(k * dt, v, w, dt)
        t = k * dt
        ob = b.from_wheel_angles(k * dt, (v - w * half) * t / r, (v + w * half) * t / r, dt)
        assert (oa.left_ticks, oa.right_ticks) == (ob.left_ticks, ob.right_ticks)
        assert oa.v_m_s == pytest.approx(ob.v_m_s, abs=1e-9)
        assert oa.omega_rad_s == pytest.approx(ob.omega_rad_s, abs=1e-9)


def test_wheel_angles_start_reference():
    enc = encoders(**EXACT)
    enc.set_wheel_angles(10.0, -3.0)
    o = enc.from_wheel_angles(0.1, 10.0 + 0.1 / 0.17, -3.0 + 0.1 / 0.17, 0.1)
    assert o.v_m_s == pytest.approx(1.0, abs=0.003) and abs(o.omega_rad_s) < 1e-12


def test_deterministic_per_seed():
    a = [encoders(11).measure(0.1 * k, 0.8, 0.2, 0.1) for k in range(1, 50)]
    b = [encoders(11).measure(0.1 * k, 0.8, 0.2, 0.1) for k in range(1, 50)]
    assert a == b
    c = encoders(11)
    d = encoders(11)
    ra = [c.measure(0.1 * k, 0.8, 0.2, 0.1) for k in range(1, 50)]
    rb = [d.measure(0.1 * k, 0.8, 0.2, 0.1) for k in range(1, 50)]
    assert ra == rb and encoders(12).radius_error != c.radius_error


NAN, INF = float("nan"), float("inf")
BAD = [
    (0.1, 1.0, 0.0, 0.0),
    (0.1, NAN, 0.0, 0.1),
    (0.1, 1.0, 0.0, -0.1),
    (NAN, 0.0, 0.0, 0.1),
    (0.1, INF, 0.0, 0.1),
    (0.1, INF, -INF, 0.1),
    (0.1, 0.0, 0.0, NAN),
    (0.1, 0.0, 0.0, INF),
]


@pytest.mark.parametrize("args", BAD)
def test_bad_input(args):
    with pytest.raises(SensorError):
        encoders().measure(*args)
    with pytest.raises(SensorError):
        encoders().from_wheel_angles(*args)


def test_injected_sigmas_follow_the_period():
    # sigma(dt)^2 = sigma_ref^2 ref_dt / dt minus the quantisation variance q^2 / (12 dt^2) (V) and
    # q^2 / (3 L^2 dt^2) (Omega); asked in any order (the value per period is cached), same answers
    enc = encoders(3)
    q = 2.0 * math.pi * 0.5 * (enc.r_hat_m[0] + enc.r_hat_m[1]) / 4096
    for dt in (0.1, 0.05, 0.1, 0.02, 0.05):
        sv, sw = enc.injected_sigmas(dt)
        assert sv**2 == pytest.approx(0.0022**2 * 0.1 / dt - q**2 / (12.0 * dt**2), rel=1e-12)
        qw2 = q**2 / (3.0 * enc.track_hat_m**2 * dt**2)
        assert sw**2 == pytest.approx(0.0135**2 * 0.1 / dt - qw2, rel=1e-12)
        assert (sv, sw) == encoders(3).injected_sigmas(dt)
