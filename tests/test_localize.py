"""classic.localization / classic.localization.ekf: the filters proved against oracles (linear KF, finite differences,
sample means, χ² consistency), not just run."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from classic.config import from_mapping
from classic.errors import ConfigError
from classic.gps.geo import EnuFrame
from classic.localization import (
    BiasConf,
    BiasSubtractor,
    EkfLocalizer,
    LocalizationError,
    LocalizerConf,
    gps_sigma_m,
    make_localizer,
)
from classic.localization.ekf import (
    CHI2_2DOF_999,
    PoseEkf,
    chi2_2dof,
    jacobian_noise,
    jacobian_state,
    unicycle,
)
from classic.types import GpsFix, Odometry, Pose2D

FRAME = EnuFrame(45.50231, -73.62751)
DT = 0.1


def fix_at(t_s: float, x: float, y: float, hpe_m: float | None = 1.0, utc: bool = True) -> GpsFix:
    lat, lon = FRAME.to_geodetic(x, y)
    return GpsFix(
        t_s=t_s,
        utc_s=(50000.0 + t_s) if utc else None,
        lat_deg=float(lat),
        lon_deg=float(lon),
        quality=2,
        hdop=0.9,
        hpe_m=hpe_m,
    )


# ---- models and Jacobians ---------------------------------------------------------------------------
@pytest.mark.parametrize("theta", [0.0, 0.7, 2.5, -1.9, math.pi / 2])
def test_jacobians_match_finite_differences(theta):
    pose, v, w, dt = np.array([3.0, -2.0, theta]), 0.9, 0.3, 0.1
    h = 1e-6
    num_a = np.column_stack(
        [(unicycle(pose + h * e, v, w, dt) - unicycle(pose - h * e, v, w, dt)) / (2 * h) for e in np.eye(3)]
    )
    np.testing.assert_allclose(jacobian_state(theta, v, dt), num_a, atol=1e-9)
    num_g = np.column_stack(
        [
            (unicycle(pose, v + h, w, dt) - unicycle(pose, v - h, w, dt)) / (2 * h),
            (unicycle(pose, v, w + h, dt) - unicycle(pose, v, w - h, dt)) / (2 * h),
        ]
    )
    np.testing.assert_allclose(jacobian_noise(theta, dt), num_g, atol=1e-9)
    # the thesis' printed A_k (§3.4) has +V sin(θ) Δt in [0, 2]: wrong whenever sin θ != 0
    if abs(math.sin(theta)) > 0.1:
        assert abs(v * math.sin(theta) * dt - num_a[0, 2]) > 1e-3


@pytest.mark.parametrize("cal", [False, True])
def test_bias_filter_transition_matches_finite_differences(cal):
    def make():
        return PoseEkf(0.0022, 0.0135, with_bias=True, bias_sigma_m=2.0, bias_tau_s=50.0, with_odo_cal=cal)

    ekf = make()
    x0 = np.array([1.0, 2.0, 0.8, 0.5, -0.3, 0.02, -0.01][: ekf.dim])
    ekf.set_state(x0, np.eye(ekf.dim))
    F, Q = ekf.transition(0.8, 0.2, DT)
    h = 1e-6

    def step(x):
        e = make()
        e.set_state(x, np.eye(e.dim))
        e.predict(0.8, 0.2, DT)
        return e.x

    num = np.column_stack([(step(x0 + h * e) - step(x0 - h * e)) / (2 * h) for e in np.eye(ekf.dim)])
    np.testing.assert_allclose(F, num, atol=1e-8)
    phi = math.exp(-DT / 50.0)
    assert Q[3, 3] == pytest.approx(4.0 * (1 - phi * phi), rel=1e-12)  # Gauss-Markov discretisation


def test_chi2_quantile():
    assert chi2_2dof(0.999) == pytest.approx(CHI2_2DOF_999, rel=1e-12)
    from scipy.stats import chi2

    assert chi2_2dof(0.95) == pytest.approx(chi2.ppf(0.95, 2), rel=1e-10)


# ---- EKF = linear KF on a linear problem ------------------------------------------------------------
@pytest.mark.parametrize("with_bias", [False, True])
def test_ekf_equals_linear_kalman_filter_when_heading_is_fixed(with_bias):
    """σ_Ω = 0 and P_θθ = 0 freeze θ: the model is then linear and the EKF must be filterpy's KF."""
    rng = np.random.default_rng(3)
    theta, tau, sb = 0.6, 40.0, 1.5
    n = 5 if with_bias else 3
    ekf = PoseEkf(0.05, 0.0, with_bias=with_bias, bias_sigma_m=sb, bias_tau_s=tau)
    P0 = np.diag([0.3, 0.2, 0.0, 2.0, 2.5][:n])
    x0 = np.array([1.0, -1.0, theta, 0.4, -0.2][:n])
    ekf.set_state(x0, P0)
    kf = KalmanFilter(dim_x=n, dim_z=2, dim_u=1)
    kf.x = x0.reshape(-1, 1).copy()
    kf.P = P0.copy()
    G = jacobian_noise(theta, DT)
    Q = np.zeros((n, n))
    Q[:3, :3] = G @ np.diag([0.05**2, 0.0]) @ G.T
    F = np.eye(n)
    if with_bias:
        phi = math.exp(-DT / tau)
        F[3, 3] = F[4, 4] = phi
        Q[3, 3] = Q[4, 4] = sb**2 * (1 - phi**2)
    kf.F, kf.Q = F, Q
    kf.B = np.array([[math.cos(theta) * DT], [math.sin(theta) * DT], [0.0], [0.0], [0.0]][:n])
    kf.H = ekf.H.copy()
    for k in range(300):
        v = 0.5 + 0.5 * math.sin(0.05 * k)
        ekf.predict(v, 0.0, DT)
        kf.predict(u=np.array([[v]]))
        if k % 2:
            R = np.diag([0.4, 0.6]) * (1 + rng.random())
            z = rng.normal(size=2) * 3
            ekf.update(z, R)
            kf.update(z.reshape(2, 1), R=R)
        np.testing.assert_allclose(ekf.x, kf.x[:, 0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ekf.P, kf.P, rtol=0, atol=1e-12)


def test_one_ekf_step_matches_hand_written_equations():
    """Predict (corrected §3.4) and Joseph update (App. A eq. A.11) written out by hand."""
    ekf = PoseEkf(0.0022, 0.0135)
    x0, P0 = np.array([2.0, 1.0, 1.1]), np.array([[0.2, 0.05, 0.01], [0.05, 0.3, -0.02], [0.01, -0.02, 0.04]])
    ekf.set_state(x0, P0)
    v, w = 0.9, -0.2
    ekf.predict(v, w, DT)
    th = x0[2]
    A = np.array([[1, 0, -v * math.sin(th) * DT], [0, 1, v * math.cos(th) * DT], [0, 0, 1]])
    G = np.array([[math.cos(th) * DT, 0], [math.sin(th) * DT, 0], [0, DT]])
    xp = x0 + np.array([v * math.cos(th) * DT, v * math.sin(th) * DT, w * DT])
    Pp = A @ P0 @ A.T + G @ np.diag([0.0022**2, 0.0135**2]) @ G.T
    np.testing.assert_allclose(ekf.x, xp, atol=1e-14)
    np.testing.assert_allclose(ekf.P, Pp, atol=1e-14)
    H = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    R, z = np.diag([0.5, 0.7]), np.array([2.3, 0.6])
    S = H @ Pp @ H.T + R
    K = Pp @ H.T @ np.linalg.inv(S)
    x1 = xp + K @ (z - H @ xp)
    IKH = np.eye(3) - K @ H
    P1 = IKH @ Pp @ IKH.T + K @ R @ K.T
    _y, S_f, nis = ekf.innovation(z, R)
    assert nis == pytest.approx(float((z - H @ xp) @ np.linalg.solve(S, z - H @ xp)), rel=1e-12)
    np.testing.assert_allclose(S_f, S, atol=1e-14)
    K_f = ekf.update(z, R)
    np.testing.assert_allclose(K_f, K, atol=1e-13)
    np.testing.assert_allclose(ekf.x, x1, atol=1e-13)
    np.testing.assert_allclose(ekf.P, P1, atol=1e-13)


def test_joseph_update_keeps_covariance_symmetric_positive():
    rng = np.random.default_rng(11)
    ekf = PoseEkf(0.0022, 0.0135, with_bias=True, bias_sigma_m=2.0, bias_tau_s=600.0)
    ekf.set_state(np.zeros(5), np.diag([1e-6, 1e-6, 1e-8, 4.0, 4.0]))
    for k in range(3000):
        ekf.predict(rng.uniform(0, 1.2), rng.uniform(-0.5, 0.5), DT)
        if k % 2:
            s = 10.0 ** rng.uniform(-4, 1)  # from 0.1 mm to 10 m: stresses the update numerically
            ekf.update(rng.normal(size=2), np.diag([s * s, s * s]))
            P = ekf.P
            assert np.array_equal(P, P.T)
            assert np.linalg.eigvalsh(P).min() > -1e-12 * np.abs(P).max()


# ---- GPS sigma, bias subtraction --------------------------------------------------------------------
def test_gps_sigma_mapping():
    conf = LocalizerConf()
    assert gps_sigma_m(GpsFix(0.0, lat_deg=45.0, lon_deg=-73.0, quality=1, hpe_m=3.0, hdop=5.0), conf) == 1.5
    assert gps_sigma_m(GpsFix(0.0, lat_deg=45.0, lon_deg=-73.0, quality=1, hdop=2.5), conf) == 2.5
    assert gps_sigma_m(GpsFix(0.0, lat_deg=45.0, lon_deg=-73.0, quality=1), conf) == conf.gps_sigma_m
    assert gps_sigma_m(GpsFix(0.0, lat_deg=45.0, lon_deg=-73.0, quality=1, hpe_m=0.01), conf) == 0.2
    fixed = LocalizerConf(gps_sigma_source="conf", gps_sigma_m=0.7)
    assert gps_sigma_m(GpsFix(0.0, lat_deg=45.0, lon_deg=-73.0, quality=1, hpe_m=3.0), fixed) == 0.7


def test_bias_subtractor_anchor_project_and_staleness(caplog):
    bs = BiasSubtractor(FRAME, BiasConf(refresh_s=1800.0))
    with pytest.raises(LocalizationError):
        bs.project(fix_at(0.0, 1.0, 1.0))
    # the receiver reads (5, -3) m while the chair stands at the known start (1, 2): bias (4, -5)
    bias = bs.anchor(fix_at(0.0, 5.0, -3.0), known_xy=(1.0, 2.0))
    np.testing.assert_allclose(bias, [4.0, -5.0], atol=1e-6)
    np.testing.assert_allclose(bs.project(fix_at(10.0, 14.0, 5.0)), [10.0, 10.0], atol=1e-6)
    assert bs.project(GpsFix(11.0)) is None
    assert not bs.is_stale(1800.0) and bs.is_stale(1800.5)
    with caplog.at_level(logging.WARNING, logger="classic.localization"):
        bs.project(fix_at(1801.0, 4.0, -5.0))
        bs.project(fix_at(1802.0, 4.0, -5.0))
    assert sum("re-anchor" in r.message for r in caplog.records) == 1
    bs.anchor(fix_at(1900.0, 6.0, -5.0), known_xy=(0.0, 0.0))
    assert not bs.is_stale(1900.0 + 1799.0)
    drop = BiasSubtractor(FRAME, BiasConf(refresh_s=60.0, on_stale="drop"))
    drop.anchor(fix_at(0.0, 0.0, 0.0))
    assert drop.project(fix_at(61.0, 1.0, 1.0)) is None


def test_conf_from_mapping_rejects_unknown_keys_and_factory_builds_each_kind():
    conf = from_mapping(LocalizerConf, {"kind": "thesis", "bias": {"refresh_s": 600}})
    assert conf.kind == "thesis" and conf.bias.refresh_s == 600.0
    with pytest.raises(ConfigError):
        from_mapping(LocalizerConf, {"kind": "improved", "sigma_v": 0.1})
    with pytest.raises(ConfigError):
        from_mapping(LocalizerConf, {"kind": "particle"})
    with pytest.raises(ConfigError):
        from_mapping(LocalizerConf, {"gate_prob": 1.5})
    for kind in ("thesis", "improved", "odometry", "raw_gps", "bias_gps"):
        loc = make_localizer({"kind": kind}, FRAME)
        loc.reset(Pose2D(1.0, 2.0, 0.3), 0.0)
        est = loc.estimate()
        assert (est.pose.x_m, est.pose.y_m) == (1.0, 2.0)
        assert est.pose.theta_rad == pytest.approx(0.3, abs=1e-15)
        assert est.cov.shape == (3, 3)


# ---- the localiser interface ------------------------------------------------------------------------
def drive(loc, n, v=1.0, w=0.0, t0=0.0, gps=None):
    """Predict n periods; every second one feed gps(t) if given. Returns the list of accept flags."""
    flags = []
    for k in range(1, n + 1):
        t = t0 + k * DT
        loc.predict(Odometry(t, v, w, DT))
        if gps is not None and k % 2 == 0:
            flags.append(loc.update_gps(gps(t)))
    return flags


def test_no_fix_duplicate_and_stale_fixes_are_not_applied():
    loc = make_localizer(LocalizerConf(kind="thesis"), FRAME)
    loc.reset(Pose2D(0.0, 0.0, 0.0), 0.0)
    assert loc.update_gps(fix_at(0.0, 0.5, 0.5))  # anchors the bias
    drive(loc, 10)
    assert not loc.update_gps(None)
    assert not loc.update_gps(GpsFix(1.0, utc_s=50001.0))  # no position
    f = fix_at(1.0, 1.8, 0.4)
    assert loc.update_gps(f)
    x_after = loc.ekf.x
    assert not loc.update_gps(f)  # same fix again (a Frame repeats the latest fix)
    assert not loc.update_gps(GpsFix(1.05, utc_s=f.utc_s, lat_deg=f.lat_deg, lon_deg=f.lon_deg, quality=2))
    np.testing.assert_array_equal(loc.ekf.x, x_after)
    drive(loc, 30, t0=1.0)  # filter clock at 4.0 s
    assert not loc.update_gps(fix_at(2.5, 3.0, 0.5))  # 1.5 s old: stale
    assert loc.update_gps(fix_at(3.9, 4.3, 0.5))


def simulate(kind, seed, n=900, jump=None, offset=(2.0, -1.5), conf=None, gps_sigma=0.05):
    """Straight-ish drive with a constant GPS offset and white noise; optional jump (t0, t1, dx)."""
    rng = np.random.default_rng(seed)
    loc = make_localizer(conf or LocalizerConf(kind=kind), FRAME)
    loc.reset(Pose2D(0.0, 0.0, 0.0), 0.0)
    truth = np.zeros(3)
    errs, flags = [], []
    loc.update_gps(fix_at(0.0, offset[0] + rng.normal(0, gps_sigma), offset[1] + rng.normal(0, gps_sigma)))
    for k in range(1, n + 1):
        t = k * DT
        v, w = 0.8, 0.15 * math.sin(0.02 * k)
        truth = unicycle(truth, v, w, DT)
        loc.predict(Odometry(t, v + rng.normal(0, 0.0022), w + rng.normal(0, 0.0135), DT))
        if k % 2 == 0:
            e = np.array(offset) + rng.normal(0, gps_sigma, 2)
            if jump is not None and jump[0] <= t < jump[1]:
                e = e + np.array([jump[2], 0.0])
            flags.append((t, loc.update_gps(fix_at(t, truth[0] + e[0], truth[1] + e[1]))))
        est = loc.estimate()
        errs.append(math.hypot(est.pose.x_m - truth[0], est.pose.y_m - truth[1]))
    return loc, np.array(errs), flags


def test_30m_jump_is_gated_out_by_improved_but_pulls_the_thesis_ekf():
    jump = (40.0, 41.0, 30.0)  # 5 fixes 30 m east
    imp, e_imp, flags = simulate("improved", 1, jump=jump)
    _ths, e_ths, _ = simulate("thesis", 1, jump=jump)
    during = [a for t, a in flags if jump[0] <= t < jump[1]]
    assert during and not any(during)
    k = round(jump[1] / DT)
    assert e_imp[k] < 0.3
    assert e_ths[k] > 1.0  # the ungated thesis filter follows the jump
    assert imp.n_rejected == len(during) and imp.n_recoveries == 0
    rec = [u for u in imp.history.updates if not u.accepted]
    assert all(u.nis > CHI2_2DOF_999 for u in rec)


@pytest.mark.parametrize("mode", ["bias", "pose"])
def test_persistent_rejection_triggers_recovery(mode):
    conf = LocalizerConf(kind="improved", recover=mode, recover_after_s=3.0)
    loc, errs, flags = simulate("improved", 2, n=600, jump=(30.0, 1e9, 25.0), conf=conf)
    assert loc.n_recoveries == 1
    after = [a for t, a in flags if t > 34.0]
    assert all(after)  # re-initialised, not lost
    if mode == "bias":  # the step is taken as a GPS-error change: the pose is kept
        assert errs[-1] < 1.0
        assert loc.bias_xy[0] == pytest.approx(2.0 + 25.0, abs=0.5)
    else:  # the pose is taken from GPS minus the old bias: it moves by the step
        assert errs[-1] == pytest.approx(25.0, abs=1.0)


def test_bias_states_converge_to_the_mean_offset_of_a_stationary_receiver():
    """Parked at the known start with a constant offset: with no bias process noise and no odometry
    noise the bias estimate is exactly the sample mean of (fix - start) and P_bb = P_xy + R/N."""
    conf = LocalizerConf(
        kind="improved",
        sigma_v_m_s=0.0,
        sigma_omega_rad_s=0.0,
        bias_tau_s=1e15,
        gps_sigma_source="conf",
        gps_sigma_m=1.0,
        white_fraction=0.5,
        gate_prob=1.0,
    )
    loc = make_localizer(conf, FRAME)
    loc.reset(Pose2D(3.0, 4.0, 0.0), 0.0)
    rng = np.random.default_rng(5)
    zs = []
    for k in range(200):
        e = np.array([2.5, -1.2]) + rng.normal(0, 0.5, 2)
        f = fix_at(k * 0.2, 3.0 + e[0], 4.0 + e[1])
        zs.append(np.array(FRAME.to_local(f.lat_deg, f.lon_deg)) - [3.0, 4.0])
        loc.predict(Odometry(k * 0.2, 0.0, 0.0, 0.2))
        assert loc.update_gps(f)
    np.testing.assert_allclose(loc.bias_xy, np.mean(zs, axis=0), atol=1e-9)
    P = loc.ekf.P
    assert P[3, 3] == pytest.approx(0.05**2 + 0.25 / 200, rel=1e-6)
    np.testing.assert_allclose(loc.bias_xy, [2.5, -1.2], atol=4 * math.sqrt(0.25 / 200))


def monte_carlo_conf(**overrides) -> LocalizerConf:
    """The improved filter of the Monte Carlo consistency tests: bias σ 1.5 m, τ 300 s, GPS σ 1 m of
    which 0.3 white, no gate."""
    base = dict(
        kind="improved",
        bias_sigma_m=1.5,
        bias_tau_s=300.0,
        gps_sigma_source="conf",
        gps_sigma_m=1.0,
        white_fraction=0.3,
        gate_prob=1.0,
    )
    return LocalizerConf(**{**base, **overrides})


def test_improved_filter_is_consistent_on_its_own_model():
    """Monte Carlo: truth and sensors drawn from exactly the filter's model (GPS bias, wheel
    calibration errors, slip noise) -> mean NEES ≈ 3."""
    conf = monte_carlo_conf()
    nees = []
    for seed in range(30):
        rng = np.random.default_rng(seed)
        loc = make_localizer(conf, FRAME)
        start = Pose2D(0.0, 0.0, 0.3)
        loc.reset(start, 0.0)
        truth = start.as_array() + rng.normal(0, [0.05, 0.05, 0.035])
        b = rng.normal(0, 1.5, 2)
        s_w, k_w = rng.normal(0, conf.odo_scale_sigma), rng.normal(0, conf.odo_drift_sigma_rad_m)
        phi = math.exp(-DT / 300.0)
        for k in range(1, 601):
            t = k * DT
            v, w = 0.8, 0.2 * math.sin(0.01 * k)  # measured speeds
            w_true = w * (1 - s_w) - k_w * v + rng.normal(0, math.hypot(0.0135, conf.omega_rel_sigma * w))
            truth = unicycle(truth, v + rng.normal(0, 0.0022), w_true, DT)
            b = phi * b + 1.5 * math.sqrt(1 - phi**2) * rng.normal(size=2)
            loc.predict(Odometry(t, v, w, DT))
            if k % 2 == 0 or k == 1:
                z = truth[:2] + b + rng.normal(0, 0.3, 2)
                loc.update_gps(fix_at(t, *z))
            if k > 10:
                est = loc.estimate()
                d = truth - est.pose.as_array()
                d[2] = (d[2] + math.pi) % (2 * math.pi) - math.pi
                nees.append(float(d @ np.linalg.solve(est.cov, d)))
    assert 2.6 < np.mean(nees) < 3.4  # χ²(3) mean is 3; 30 runs x 590 correlated samples


def test_kidnapping_restart_recovers_within_seconds():
    """Drive east, ride a bus 400 m north-west (no odometry), get off facing north: restart from GPS."""
    rng = np.random.default_rng(8)
    offset = np.array([1.5, -2.0])
    for theta_hint in (None, math.pi / 2):
        loc = make_localizer(LocalizerConf(kind="improved"), FRAME)
        loc.reset(Pose2D(0.0, 0.0, 0.0), 0.0)
        loc.update_gps(fix_at(0.0, *(offset + rng.normal(0, 0.05, 2))))
        drive(loc, 200, gps=lambda t: fix_at(t, t * 1.0 + offset[0], offset[1]))
        truth = np.array([-250.0, 310.0, math.pi / 2])  # after the bus ride, at t = 300 s
        assert loc.restart_from_gps(fix_at(300.0, *(truth[:2] + offset)), theta_rad=theta_hint)
        errs = []
        for k in range(1, 101):
            t = 300.0 + k * DT
            truth = unicycle(truth, 0.8, 0.0, DT)
            loc.predict(Odometry(t, 0.8 + rng.normal(0, 0.0022), rng.normal(0, 0.0135), DT))
            if k % 2 == 0:
                loc.update_gps(fix_at(t, *(truth[:2] + offset + rng.normal(0, 0.05, 2))))
            est = loc.estimate()
            errs.append(
                (math.hypot(est.pose.x_m - truth[0], est.pose.y_m - truth[1]), abs(est.pose.theta_rad - truth[2]))
            )
        errs = np.array(errs)
        assert errs[0, 0] < 0.5  # the position comes back at once
        assert np.all(errs[60:, 0] < 0.3) and np.all(errs[60:, 1] < 0.1)  # heading too within 6 s
        assert isinstance(loc, EkfLocalizer) and loc._acquire is None


def test_same_seed_same_numbers_and_bounded_history():
    conf = LocalizerConf(kind="improved", history_len=50)
    a, ea, fa = simulate("improved", 4, n=400, jump=(10.0, 12.0, 20.0), conf=conf)
    b, eb, fb = simulate("improved", 4, n=400, jump=(10.0, 12.0, 20.0), conf=conf)
    assert np.array_equal(ea, eb) and fa == fb
    np.testing.assert_array_equal(a.ekf.P, b.ekf.P)
    assert len(a.history.steps) == 50 and len(a.history.updates) == 50
    h = a.history.arrays()
    n = a.ekf.dim
    assert n == 7 and h["P"].shape == (50, n, n) and h["K"].shape == (50, n, 2)
    u = a.history.updates[-1]
    assert u.nis == pytest.approx(float(u.innovation @ np.linalg.solve(u.S, u.innovation)), rel=1e-12)
    off = make_localizer(LocalizerConf(kind="improved", history_len=0), FRAME)
    off.reset(Pose2D(0, 0, 0), 0.0)
    drive(off, 20)
    assert len(off.history.steps) == 0


def test_anchor_at_known_point_resets_position_and_bias():
    loc, _, _ = simulate("improved", 6, n=300)
    f = fix_at(30.1, 10.0 + 4.0, 5.0 - 1.0)
    assert loc.anchor(f, (10.0, 5.0))
    est = loc.estimate()
    assert (est.pose.x_m, est.pose.y_m) == (10.0, 5.0)
    np.testing.assert_allclose(loc.bias_xy, [4.0, -1.0], atol=1e-6)
    ths = make_localizer(LocalizerConf(kind="thesis"), FRAME)
    ths.reset(Pose2D(0, 0, 0), 0.0)
    assert ths.anchor(f, (10.0, 5.0))
    np.testing.assert_allclose(ths.bias_xy, [4.0, -1.0], atol=1e-6)


# ---- GPS course as a heading measurement -------------------------------------------------------------
def test_chi2_1dof_matches_scipy():
    from scipy.stats import chi2

    from classic.localization.ekf import chi2_1dof

    for p in (0.9, 0.99, 0.999):
        assert chi2_1dof(p) == pytest.approx(chi2.ppf(p, 1), rel=1e-12)
    with pytest.raises(ValueError):
        chi2_1dof(1.0)


def test_heading_update_is_the_scalar_kalman_update():
    ekf = PoseEkf(0.0022, 0.0135, with_bias=True, with_odo_cal=True)
    rng = np.random.default_rng(3)
    a = rng.normal(size=(ekf.dim, ekf.dim))
    P0 = a @ a.T + np.eye(ekf.dim)
    x0 = np.array([1.0, 2.0, 3.1, 0.5, -0.3, 0.01, 0.002])
    ekf.set_state(x0, P0)
    z, r = -3.1, 0.04  # across ±π: the innovation is wrapped, +0.083 rad, not -6.2
    nis, applied = ekf.update_heading(z, r)
    y = math.remainder(z - 3.1, 2 * math.pi)
    h = np.zeros(ekf.dim)
    h[2] = 1.0
    s = h @ P0 @ h + r
    K = P0 @ h / s
    assert applied and nis == pytest.approx(y * y / s)
    expect = x0 + K * y
    expect[2] = math.remainder(expect[2], 2 * math.pi)
    np.testing.assert_allclose(ekf.x, expect, atol=1e-12)
    np.testing.assert_allclose(ekf.P, P0 - np.outer(K, K) * s, atol=1e-12)
    before = ekf.x
    assert ekf.update_heading(z + 1.0, r, gate=10.83)[1] is False  # 1 rad off: gated, state untouched
    np.testing.assert_array_equal(ekf.x, before)


def _course_fix(t, x, y, theta, speed):
    f = fix_at(t, x, y)
    return GpsFix(
        t_s=f.t_s,
        utc_s=f.utc_s,
        lat_deg=f.lat_deg,
        lon_deg=f.lon_deg,
        quality=2,
        hdop=0.9,
        hpe_m=1.0,
        speed_m_s=speed,
        course_deg=(90.0 - math.degrees(theta)) % 360.0,
    )


@pytest.mark.parametrize("use_course", [True, False])
def test_course_over_ground_separates_heading_from_gps_drift(use_course):
    """Drive east while the GPS error drifts north at 2 cm/s (its slow wander): the position fixes
    alone mistake part of the drift for a heading error (up to 0.025 rad); the course over ground,
    which the drift does not touch, keeps the heading right."""
    rng = np.random.default_rng(9)
    loc = make_localizer(LocalizerConf(kind="improved", course_update=use_course), FRAME)
    loc.reset(Pose2D(0.0, 0.0, 0.0), 0.0)
    loc.update_gps(fix_at(0.0, 1.0, -1.0))
    truth = np.zeros(3)
    errs = []
    for k in range(1, 601):
        t = k * DT
        truth = unicycle(truth, 0.8, 0.0, DT)
        loc.predict(Odometry(t, 0.8, rng.normal(0, 0.0135), DT))
        if k % 2 == 0:
            course = truth[2] + rng.normal(0, 0.05 / 0.8)
            loc.update_gps(_course_fix(t, truth[0] + 1.0, truth[1] - 1.0 + 0.02 * t, course, 0.8))
        errs.append(abs(loc.estimate().pose.theta_rad - truth[2]))
    late = float(np.mean(errs[300:]))
    assert (late < 0.012) if use_course else (late > 0.02)


def test_confirmed_known_point_reanchors_the_bias_only_when_parked():
    """§2.18.2: a user-confirmed known point re-takes the bias from the fix there; refused while moving."""
    from classic.localization.stage import Localization
    from classic.types import Frame, Joystick

    frame = EnuFrame(45.5, -73.6)
    loc = Localization(LocalizerConf(kind="improved"))
    loc.reset(frame, Pose2D(0.0, 0.0, 0.0))
    bias = np.array([1.2, -0.8])

    def tick(t, v, xy):
        lat, lon = frame.to_geodetic(xy[0] + bias[0], xy[1] + bias[1])
        fix = GpsFix(t, utc_s=t, lat_deg=lat, lon_deg=lon, quality=1, hdop=0.9)
        loc.update(Frame(t, Odometry(t, v, 0.0, 0.1), Joystick(t, 0.0, 0.0), fix, None, False))

    x = 0.0
    for k in range(1, 201):  # 20 s east at 0.5 m/s, then the receiver's bias steps by 0.6 m
        x += 0.05
        tick(k * 0.1, 0.5, (x, 0.0))
    bias += np.array([0.6, 0.0])
    tick(20.1, 0.5, (x + 0.05, 0.0))
    assert not loc.confirm_known_point(20.1, (x + 0.05, 0.0))  # moving: refused
    x += 0.05
    for k in range(202, 222):
        tick(k * 0.1, 0.0, (x, 0.0))  # parked 2 s at a surveyed point
    age_before = loc.anchor_age_s(22.1)
    assert loc.confirm_known_point(22.1, (x, 0.0))
    assert loc.anchor_age_s(22.1) < age_before
    assert loc.localizer.bias_xy == pytest.approx(bias, abs=0.05)
    assert loc.estimate.pose.x_m == pytest.approx(x, abs=1e-6)
