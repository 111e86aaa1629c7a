"""Unknown laser beams (NaN: dazzle, error codes, zero ranges) are unknown, never free: the curb detector,
the arbiter and the swept guard treat a run of them as a hazard, a mostly unknown ROI stops the chair,
and scattered single ones still let it drive. No return (+inf / max range) stays the thesis' reading."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from classic.arbitration.arbiter import arbitrate
from classic.arbitration.conf import ArbiterConf
from classic.perception.conf import CurbConf
from classic.perception.curbs import CurbDetector
from classic.types import Command, Joystick, LaserScan
from wheelenv.sensors.laser import LaserConf, TiltedLaser, beam_angles, expected_range_flat

LC = LaserConf()
ANG = beam_angles(LC)
DEG = np.degrees(ANG)
FLAT = expected_range_flat(LC, ANG)
GEOM = LC.scanner_geometry()


def _decide(ranges):
    obs = CurbDetector(GEOM).detect(LaserScan(0.0, ANG, ranges, LC.max_range_m))
    d = arbitrate(
        "semi_autonomous", Joystick(0.0, 1.0, 0.0), Command(1.0, 0.0, "nav"), obs, ArbiterConf(), CurbConf(), GEOM
    )
    return obs, d


def test_a_nan_run_ahead_is_a_hazard_the_reflexes_slow_for():
    obs, d = _decide(np.where((DEG >= 85) & (DEG <= 95), np.nan, FLAT))
    run = [o for o in obs.negative if o.first_beam <= 90 <= o.last_beam]
    assert run and run[0].unknown
    assert d.active == "obstacle" and d.command.v_m_s < 0.5
    _, free = _decide(FLAT)
    assert free.active == "joystick" and free.command.v_m_s == 1.0  # the same scan without the run: full stick


def test_scattered_single_nan_beams_still_drive():
    obs, d = _decide(np.where(np.arange(len(FLAT)) % 10 == 3, np.nan, FLAT))
    assert not obs.negative and obs.unknown_roi_beams > 0
    assert d.active == "joystick" and d.command.v_m_s == 1.0


def test_a_mostly_unknown_roi_stops_the_chair_with_its_reason():
    obs, d = _decide(np.where((DEG >= 55) & (DEG <= 125), np.nan, FLAT))
    assert obs.unknown_roi_beams == obs.roi_beams > 0
    assert d.active == "no_laser" and d.command.v_m_s == 0.0 and "unknown" in d.reasons[0]
    # just under the fraction: not a stop (a hazard ahead instead)
    conf = CurbConf()
    n = math.floor(conf.max_unknown_roi_fraction * obs.roi_beams)
    lo = int(np.flatnonzero(conf.roi_deg[0] <= DEG)[0])
    _, d = _decide(np.where((np.arange(len(FLAT)) >= lo) & (np.arange(len(FLAT)) < lo + n), np.nan, FLAT))
    assert d.active != "no_laser"


def test_no_return_at_the_side_is_a_curb_but_unknown_is_only_a_bound():
    side = DEG < 62
    deep, _ = _decide(np.where(side, LC.max_range_m, FLAT))  # no return where ground was expected: a drop
    assert deep.den1.source == "measured"
    nan, _ = _decide(np.where(side, np.nan, FLAT))  # unknown there: no measured curb ...
    assert nan.den1.source != "measured"
    assert any(o.unknown for o in nan.negative)
    # ... and the estimate never lies beyond the unknown region's start
    assert abs(nan.den1.y_m) <= abs(deep.den1.y_m) + 1e-9


class _Pybullet:
    def __init__(self):
        import pybullet as p

        self.p = p
        self.cid = p.connect(p.DIRECT)
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=self.cid)
        p.createMultiBody(0, plane, physicsClientId=self.cid)

    def close(self):
        self.p.disconnect(physicsClientId=self.cid)


@pytest.fixture(scope="module")
def ground():
    g = _Pybullet()
    yield g.cid
    g.close()


def _scans(cid, conf, seed, n=20):
    laser = TiltedLaser(cid, conf, np.random.default_rng(seed))
    return [laser.scan(0.1 * k, (0.45, 0.0, 0.45), 0.0).ranges_m.copy() for k in range(n)]


def test_simulated_invalid_beam_fault_is_off_by_default_seeded_and_leaves_other_beams_alone(ground):
    assert LC.invalid_beam_prob == 0.0 and LC.dazzle_prob == 0.0
    clean = _scans(ground, LC, 5)
    assert not any(np.isnan(s).any() for s in clean)
    faulty = dataclasses.replace(LC, invalid_beam_prob=0.05, dazzle_prob=0.5, dazzle_beams=(8, 12))
    a, b = _scans(ground, faulty, 5), _scans(ground, faulty, 5)
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b, strict=True))  # same seed, same scans
    assert not all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a, _scans(ground, faulty, 6), strict=True))
    frac = np.mean([np.isnan(s).mean() for s in a])
    assert 0.03 < frac < 0.2
    # the first scan's noise is drawn before the fault's: its valid beams are the clean scan's
    ok = ~np.isnan(a[0])
    assert np.array_equal(a[0][ok], clean[0][ok])
    runs = [s for s in _scans(ground, dataclasses.replace(LC, dazzle_prob=1.0, dazzle_beams=(8, 12)), 7)]
    for s in runs:
        idx = np.flatnonzero(np.isnan(s))
        assert 8 <= len(idx) <= 12 and np.all(np.diff(idx) == 1)


def _classical_drive(laser: LaserConf, seconds: float = 15.0):
    """(mean true speed m/s, arbiter priorities seen) of the classical stack on thesis-line for ``seconds``."""
    from wheelenv.env import EnvConf, SidewalkEnv
    from wheelenv.shared_control import make_policy

    env = SidewalkEnv("thesis-line", "cooperative", conf=EnvConf(laser=laser))
    try:
        policy = make_policy("classical", env)
        env.reset(seed=0)
        policy.reset(env.route, env.start_pose, env.t_s)
        speeds, active = [], set()
        for _ in range(round(seconds / 0.1)):
            info = env.step_command(policy.step(env.frame), policy.ctl.estimate)[-1]
            speeds.append(info["v_m_s"])
            active.add(policy.ctl.decision.active)
        return float(np.mean(speeds[50:])), active
    finally:
        env.close()


def test_in_simulation_scattered_invalid_beams_drive_and_a_blinded_roi_stops():
    v_clean, _ = _classical_drive(LC)
    v_scattered, _ = _classical_drive(dataclasses.replace(LC, invalid_beam_prob=0.02))
    assert v_clean > 0.3 and v_scattered > 0.8 * v_clean
    blind = dataclasses.replace(LC, dazzle_prob=1.0, dazzle_beams=(71, 71), dazzle_centre_deg=(90.0, 90.0))
    v_blind, active = _classical_drive(blind)
    assert v_blind < 0.02 and active == {"no_laser"}
