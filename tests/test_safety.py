"""deploy.safety: each fail-safe reaction of the supervisor on a simulated 10 Hz timeline, with its
reaction time measured in loop-clock seconds (the runtime tests measure distances on the whole loop)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from classic.errors import ConfigError
from classic.gps.geo import EnuFrame, direct
from classic.types import Estimate, GpsFix, Joystick, Odometry, Pose2D
from deploy.safety import SafetyConf, SafetyInputs, SafetySupervisor, position_sigma_m

DT = 0.1
LAT0, LON0 = 45.50231, -73.62751
OK = {"gps": True, "laser": True, "drive": True}


def fix_at(t, north_m, east_m=0.0, hdop=0.9, quality=1):
    lat, lon, _ = direct(LAT0, LON0, 0.0, north_m)
    if east_m:
        lat, lon, _ = direct(lat, lon, 90.0, east_m)
    return GpsFix(t_s=t, utc_s=1000.0 + t, lat_deg=lat, lon_deg=lon, quality=quality, hdop=hdop)


class Timeline:
    """Drives the supervisor at 10 Hz: the chair moves north at ``v`` m/s, fixes at 5 Hz."""

    def __init__(self, sup, v=1.0):
        self.sup, self.v, self.k, self.north = sup, v, 0, 0.0
        self.fix = None

    def tick(self, stick=(0.0, 0.0), health=OK, laser=True, gps=True, jump_m=0.0, estop=False, estimate=None, hdop=0.9):
        self.k += 1
        t = round(self.k * DT, 9)
        self.north += self.v * DT
        if gps and self.k % 2 == 0:
            self.fix = fix_at(t, self.north + jump_m, hdop=hdop)
        self.laser_t = t if laser else getattr(self, "laser_t", None)
        inp = SafetyInputs(
            t, health, Joystick(t, *stick), self.laser_t, self.fix, Odometry(t, self.v, 0.0, DT), estop, estimate
        )
        return t, self.sup.update(inp)

    def run_until(self, pred, limit=200, **kw):
        for _ in range(limit):
            t, d = self.tick(**kw)
            if pred(d):
                return t, d
        raise AssertionError("condition never met")


def armed(mode="autonomous", conf=None, v=1.0):
    tl = Timeline(SafetySupervisor(conf or SafetyConf(), mode), v)
    tl.run_until(lambda d: d.state in ("run", "idle"))
    return tl


def test_startup_waits_for_neutral_stick_and_every_device():
    conf = SafetyConf()
    tl = Timeline(SafetySupervisor(conf))
    for _ in range(20):  # stick deflected: never arms, whatever the devices say
        _, d = tl.tick(stick=(0.6, 0.0))
        assert d.state == "startup" and d.stop and d.speed_cap_m_s == 0.0
    assert "joystick not neutral" in d.reasons
    t_neutral = tl.k * DT  # the stick reads neutral from the next tick on
    t_run, _ = tl.run_until(lambda d: d.state == "run")
    # neutral for startup_neutral_s, then the first tick at or after it
    assert t_run - (t_neutral + DT) == pytest.approx(conf.startup_neutral_s)
    for name in OK:
        tl = Timeline(SafetySupervisor(conf))
        for _ in range(30):
            _, d = tl.tick(health={**OK, name: False})
            assert d.state == "startup"
    tl = Timeline(SafetySupervisor(conf))
    for _ in range(30):
        _, d = tl.tick(gps=False)
    assert d.state == "startup" and any("GPS" in r for r in d.reasons)
    # without the fix requirement the chair may start, on odometry, at the degraded speed
    tl = Timeline(SafetySupervisor(SafetyConf(startup_requires_fix=False)))
    _, d = tl.run_until(lambda d: d.state != "startup", gps=False)
    assert d.state == "degraded" and d.speed_cap_m_s == SafetyConf().degraded_speed_m_s


def test_estop_latches_until_released_and_neutral():
    tl = armed()
    _t, d = tl.tick(estop=True)
    assert d.state == "estop" and d.brake and d.stop  # reaction: the same tick the input is read
    _, d = tl.tick(estop=False, stick=(0.5, 0.0))
    assert d.state == "estop"  # released but the stick is deflected: stays stopped
    t_rel = tl.k * DT
    t_run, d = tl.run_until(lambda d: d.state == "run")
    assert t_run - t_rel >= SafetyConf().startup_neutral_s


def test_laser_stale_stops_after_its_max_age():
    conf = SafetyConf()
    tl = armed(conf=conf)
    t_last = tl.laser_t
    t_stop, d = tl.run_until(lambda d: d.state == "stop", laser=False)
    assert d.brake and any("laser stale" in r for r in d.reasons)
    # detected on the first tick after the scan is older than laser_max_age_s
    assert conf.laser_max_age_s < t_stop - t_last <= conf.laser_max_age_s + DT + 1e-9
    _t, d = tl.tick()  # scans again, stick neutral all along: resumes
    assert d.state in ("hold", "run")
    tl.run_until(lambda d: d.state == "run")
    _, d = tl.tick(laser=False, health={**OK, "laser": False})
    assert d.state == "stop" and "laser not healthy" in d.reasons


def test_motor_controller_silent_is_reported_and_resets_the_limiter_once():
    tl = armed()
    _, d = tl.tick(health={**OK, "drive": False})
    assert d.state == "stop" and d.reset_motion
    _, d = tl.tick(health={**OK, "drive": False})
    assert d.state == "stop" and not d.reset_motion
    assert any("motor controller" in r for r in d.reasons)


def test_gps_stale_degrades_to_reduced_speed_then_recovers():
    conf = SafetyConf()
    tl = armed(conf=conf)
    t_fix = tl.fix.t_s
    t_deg, d = tl.run_until(lambda d: d.state == "degraded", gps=False)
    assert conf.gps_max_age_s < t_deg - t_fix <= conf.gps_max_age_s + DT + 1e-9
    assert d.speed_cap_m_s == conf.degraded_speed_m_s and not d.stop and not d.gps_usable
    t_back = tl.k * DT
    t_run, d = tl.run_until(lambda d: d.state == "run")
    assert t_run - t_back == pytest.approx(conf.gps_recover_s + DT, abs=DT + 1e-9)


def test_gps_jump_is_withheld_and_degrades():
    conf = SafetyConf()
    tl = armed(conf=conf)
    _t, d = tl.run_until(lambda d: d.state == "degraded", jump_m=15.0)
    assert not d.gps_usable and "jump" in d.reasons[0]
    assert tl.sup.gps.jumps == 1
    # back on track: usable at once, full speed after gps_recover_s
    _, d = tl.run_until(lambda d: d.gps_usable)
    assert d.state == "degraded"
    tl.run_until(lambda d: d.state == "run")
    # a persistent jump (the receiver's error changed) becomes the new reference after gps_jump_accept_s
    t0, d = tl.run_until(lambda d: d.state == "degraded", jump_m=15.0)
    t1, d = tl.run_until(lambda d: d.gps_usable, jump_m=15.0)
    assert t1 - t0 == pytest.approx(conf.gps_jump_accept_s, abs=2 * DT + 1e-9)
    # a move the odometry explains is no jump: 5 sigma of HDOP 0.9 x 1 m per fix pair plus slack
    assert tl.sup.gps.jumps == 2


def test_gps_quality_and_route_gates():
    conf = SafetyConf(gps_route_gate_m=10.0)
    frame = EnuFrame(LAT0, LON0)
    route = np.array([[0.0, 0.0], [0.0, 100.0]])
    tl = Timeline(SafetySupervisor(conf, route_xy_m=route, frame=frame))
    tl.run_until(lambda d: d.state == "run")
    _, d = tl.run_until(lambda d: d.state == "degraded", hdop=12.0)
    assert "HDOP" in d.reasons[0]
    tl.run_until(lambda d: d.state == "run")
    sup = tl.sup
    off = fix_at(100.0, tl.north, east_m=15.0)
    assert sup.gps._judge(off).startswith("fix 15.0 m off the route")
    assert sup.gps._judge(fix_at(100.0, tl.north, east_m=5.0)) is None


def test_position_covariance_bound_stops():
    conf = SafetyConf(max_position_sigma_m=1.0)
    tl = armed(conf=conf)
    k0 = tl.k
    stopped = None
    for i in range(100):
        sigma = 0.05 * i  # growing dead-reckoning uncertainty, ellipse 2:1
        cov = np.diag([(0.5 * sigma) ** 2, sigma**2, 0.01])
        _t, d = tl.tick(gps=False, estimate=Estimate(0.0, Pose2D(0, 0, 0), cov))
        if d.state == "stop":
            stopped = i
            break
    assert stopped == 21  # first sigma above 1.0 m: 0.05 * 21 = 1.05
    assert not d.brake and tl.k - k0 == 22
    rot = np.array([[math.cos(0.3), -math.sin(0.3)], [math.sin(0.3), math.cos(0.3)]])
    cov = np.eye(3)
    cov[:2, :2] = rot @ np.diag([4.0, 0.25]) @ rot.T
    assert position_sigma_m(Estimate(0.0, Pose2D(0, 0, 0), cov)) == pytest.approx(2.0)


def test_dead_reckoning_time_bound_without_covariance():
    conf = SafetyConf(max_dead_reckoning_s=3.0)
    tl = armed(conf=conf)
    t_fix = tl.fix.t_s
    t, _d = tl.run_until(lambda d: d.state == "stop", gps=False)
    expected = conf.max_dead_reckoning_s + 2 * DT
    assert t - (t_fix + conf.gps_max_age_s) == pytest.approx(expected, abs=DT + 1e-9)


def test_deadman_in_manual_mode_only():
    tl = armed("manual")  # arms with a neutral stick: idle
    for _ in range(30):  # past the GPS recovery time after the first fix
        _, d = tl.tick()
    assert d.state == "idle" and d.stop and not d.brake
    _, d = tl.tick(stick=(0.8, 0.0))
    assert d.state == "run"
    _, d = tl.tick()
    assert d.state == "idle"
    tl = armed("semi_autonomous")
    _, d = tl.tick()
    assert d.state == "run"  # the navigator takes over on release (§C.3)


def test_bad_conf_rejected():
    with pytest.raises(ConfigError):
        SafetyConf(laser_max_age_s=-1.0)
    with pytest.raises(ConfigError):
        SafetyConf(deadman="maybe")


def scan_inputs(t, ranges, laser_t=None):
    return SafetyInputs(
        t, OK, Joystick(t, 0.0, 0.0), t if laser_t is None else laser_t, fix_at(t, 0.0), laser_ranges=ranges
    )


def test_frozen_laser_counts_identical_new_scans_and_clears():
    rng = np.random.default_rng(5)
    base = rng.uniform(1.0, 3.0, 181)
    sup = SafetySupervisor(SafetyConf(startup_requires_fix=False))
    t = 0.0
    for _ in range(10):  # noisy scans (an LMS' ~5 mm noise) never trip it
        t += DT
        d = sup.update(scan_inputs(t, base + np.rint(rng.normal(0, 5, 181)) * 1e-3))
    assert sup.scan_repeats == 0 and not any("frozen" in r for r in d.reasons)
    frozen = base.copy()
    states = []
    for _ in range(3):  # the same values again and again, each with a fresh timestamp
        t += DT
        d = sup.update(scan_inputs(t, frozen.copy()))
        states.append(any("laser frozen" in r for r in d.reasons))
    # the first is a new scan, then frozen at its laser_frozen_repeats-th repeat (N=2: 3 identical scans,
    # 0.2 s after the first of them at 10 Hz)
    assert states == [False, False, True] and d.state == "stop" and d.brake
    t += DT
    d = sup.update(scan_inputs(t, frozen, laser_t=t - DT))  # no new scan: not another repeat
    assert sup.scan_repeats == 2
    t += DT
    frozen[90] += 0.001  # one beam one millimetre different: live again
    d = sup.update(scan_inputs(t, frozen))
    assert sup.scan_repeats == 0 and not any("frozen" in r for r in d.reasons)
    off = SafetySupervisor(SafetyConf(startup_requires_fix=False, laser_frozen_repeats=0))
    for k in range(5):
        d = off.update(scan_inputs(DT * (k + 1), base))
    assert off.scan_repeats == 4 and not any("frozen" in r for r in d.reasons)
    with pytest.raises(ConfigError):
        SafetyConf(laser_frozen_repeats=-1)


def test_a_device_fault_is_named_in_the_reasons_with_its_detail():
    sup = SafetySupervisor(SafetyConf(startup_requires_fix=False))
    why = "joystick forward input AI1 reads 0 mV, outside 250..4750 mV (broken wire or disabled input?)"
    d = sup.update(
        SafetyInputs(
            1.0,
            {"gps": True, "laser": False, "drive": False},
            None,
            0.95,
            None,
            health_detail={"drive": why, "laser": "LMS status: front window polluted"},
        )
    )
    assert d.stop and f"motor controller: {why}" in d.reasons
    assert "laser not healthy: LMS status: front window polluted" in d.reasons


def test_the_position_sigma_bound_is_never_below_the_eigenvalue():
    """The supervisor skips the eigen-solver only when this bound is 0.1 % inside the limit."""
    from deploy.safety import position_sigma_bound_m

    rng = np.random.default_rng(4)
    for _ in range(300):
        m = rng.normal(0.0, 10.0 ** rng.uniform(-3, 1), (3, 3))
        cov = m @ m.T + (rng.normal(0.0, 1e-3, (3, 3)) if rng.random() < 0.3 else 0.0)  # some not symmetric
        est = Estimate(0.0, Pose2D(0.0, 0.0, 0.0), cov)
        assert position_sigma_bound_m(est) >= position_sigma_m(est)
    nan = Estimate(0.0, Pose2D(0.0, 0.0, 0.0), np.full((3, 3), np.nan))
    assert position_sigma_bound_m(nan) == math.inf
