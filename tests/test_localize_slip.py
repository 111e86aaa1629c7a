"""classic.localization.ekf.SlipModel: the odometry errors of a real chair (speed scale, turns on the spot)
in the improved EKF, proved against finite differences and Monte Carlo consistency, and off by default."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_localize import DT, FRAME, fix_at, monte_carlo_conf

from classic.config import from_mapping
from classic.errors import ConfigError
from classic.localization import LocalizerConf, make_localizer
from classic.localization.ekf import PoseEkf, SlipModel, unicycle
from classic.types import Odometry, Pose2D

SLIP = SlipModel(speed_scale_sigma=0.02, speed_scale_walk=0.001, spot_rel_sigma=0.3, spot_drift_m_rad=0.02)


def _ekf(slip: SlipModel | None) -> PoseEkf:
    return PoseEkf(0.0022, 0.0135, with_bias=True, bias_sigma_m=2.0, bias_tau_s=50.0, with_odo_cal=True, slip=slip)


def test_spot_weight_is_one_on_the_spot_and_zero_once_the_inner_wheel_rolls_forward():
    slip = SlipModel(half_track_m=0.275)
    assert slip.spot_weight(0.0, 0.5) == 1.0
    assert slip.spot_weight(0.0, -0.5) == 1.0
    assert slip.spot_weight(0.5 * 0.275 * 0.5, 0.5) == pytest.approx(0.5)
    assert slip.spot_weight(0.275 * 0.5, 0.5) == 0.0  # inner wheel at rest
    assert slip.spot_weight(0.8, 0.2) == 0.0  # a driving turn
    assert slip.spot_weight(0.3, 0.0) == 0.0  # straight
    with pytest.raises(ValueError):
        SlipModel(spot_rel_sigma=-0.1)
    with pytest.raises(ValueError):
        SlipModel(half_track_m=0.0)


def test_off_by_default_the_filter_is_the_seven_state_one_bit_for_bit():
    plain, default = _ekf(None), _ekf(SlipModel())
    assert plain.dim == default.dim == 7
    for e in (plain, default):
        e.set_state(np.array([1.0, 2.0, 0.8, 0.5, -0.3, 0.02, -0.01]), np.eye(7) * 0.1)
        for k in range(20):
            e.predict(0.0 if k < 10 else 0.8, 0.5, DT)  # turns on the spot, then driving
    assert np.array_equal(plain.x, default.x) and np.array_equal(plain.P, default.P)
    assert from_mapping(LocalizerConf, {}).slip == SlipModel()
    with pytest.raises(ConfigError, match="spot_scale"):
        from_mapping(LocalizerConf, {"slip": {"spot_scale": 0.1}})  # unknown key


@pytest.mark.parametrize("v, w", [(0.8, 0.2), (0.05, 0.6), (0.0, -0.5)])
def test_slip_transition_matches_finite_differences(v, w):
    ekf = _ekf(SLIP)
    assert ekf.dim == 8 and ekf.i_speed == 7
    x0 = np.array([1.0, 2.0, 0.8, 0.5, -0.3, 0.02, -0.01, 0.03])
    ekf.set_state(x0, np.eye(8))
    F, _Q = ekf.transition(v, w, DT)
    h = 1e-6

    def step(x):
        e = _ekf(SLIP)
        e.set_state(x, np.eye(8))
        e.predict(v, w, DT)
        return e.x

    num = np.column_stack([(step(x0 + h * e) - step(x0 - h * e)) / (2 * h) for e in np.eye(8)])
    np.testing.assert_allclose(F, num, atol=1e-8)


def test_turning_on_the_spot_grows_the_heading_variance_with_the_angle_turned():
    quiet, slip = _ekf(None), _ekf(SlipModel(spot_rel_sigma=0.3, spot_drift_m_rad=0.02))
    for e in (quiet, slip):
        e.set_state(np.zeros(7), np.eye(7) * 1e-6)
        for _ in range(46):  # 90 degrees at 0.34 rad/s
            e.predict(0.0, 0.34, DT)
    turned = 46 * 0.34 * DT
    expected = 1e-6 + 0.3**2 * 46 * (0.34 * DT) ** 2
    assert slip.P[2, 2] - quiet.P[2, 2] == pytest.approx(expected - 1e-6, rel=0.02)
    assert slip.P[0, 0] - quiet.P[0, 0] == pytest.approx(0.02**2 * 46 * (0.34 * DT) ** 2, rel=0.05)
    assert turned == pytest.approx(1.564, abs=1e-3)
    # driving turns are not turns on the spot: no extra noise
    a, b = _ekf(None), _ekf(SlipModel(spot_rel_sigma=0.3))
    for e in (a, b):
        e.set_state(np.zeros(7), np.eye(7) * 1e-6)
        e.predict(0.8, 0.3, DT)
    assert np.array_equal(a.P, b.P)


def _run_consistency(slip: SlipModel, filter_slip: SlipModel, seeds: int = 30) -> float:
    """Mean 2-dof position NEES of the improved localiser (slip model ``filter_slip``) on truth drawn from
    the filter's model with the slip ``slip``: a speed scale error, and 20 s of rocking on the spot."""
    conf = monte_carlo_conf(course_update=False, slip=filter_slip)
    nees = []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        loc = make_localizer(conf, FRAME)
        start = Pose2D(0.0, 0.0, 0.3)
        loc.reset(start, 0.0)
        truth = start.as_array() + rng.normal(0, [0.05, 0.05, 0.035])
        b = rng.normal(0, 1.5, 2)
        s_w, k_w = rng.normal(0, conf.odo_scale_sigma), rng.normal(0, conf.odo_drift_sigma_rad_m)
        s_v = rng.normal(0, slip.speed_scale_sigma) if slip.speed_scale_sigma else 0.0
        phi = math.exp(-DT / 300.0)
        for k in range(1, 801):
            t = k * DT
            spot = 300 <= k < 500
            v, w = (0.0, 0.34 * (1 if (k // 40) % 2 else -1)) if spot else (0.8, 0.2 * math.sin(0.01 * k))
            g = slip.spot_weight(v, w)
            sw = math.hypot(math.hypot(0.0135, conf.omega_rel_sigma * w), slip.spot_rel_sigma * g * abs(w))
            w_true = w * (1 - s_w) - k_w * v + rng.normal(0, sw)
            truth = unicycle(truth, v * (1 - s_v) + rng.normal(0, 0.0022), w_true, DT)
            truth[:2] += rng.normal(0, slip.spot_drift_m_rad * g * abs(w) * DT, 2)
            if slip.speed_scale_walk:
                s_v += rng.normal(0, slip.speed_scale_walk * math.sqrt(DT))
            b = phi * b + 1.5 * math.sqrt(1 - phi**2) * rng.normal(size=2)
            loc.predict(Odometry(t, v, w, DT))
            if k % 10 == 0:
                loc.update_gps(fix_at(t, *(truth[:2] + b + rng.normal(0, 0.3, 2))))
            if k > 10:
                est = loc.estimate()
                d = truth[:2] - est.pose.as_array()[:2]
                nees.append(float(d @ np.linalg.solve(est.cov[:2, :2], d)))
    return float(np.mean(nees))


def test_the_filter_is_consistent_on_a_chair_that_slips_as_its_model_says():
    assert 1.6 < _run_consistency(SLIP, SLIP) < 2.5  # χ²(2) mean is 2; 30 runs x 790 correlated samples


def test_without_the_slip_model_the_same_chair_makes_the_filter_over_confident():
    assert _run_consistency(SLIP, SlipModel()) > 3.0  # 3.4 measured; 1.8 with the model
