"""The sidewalk as a landmark in the closed loop: Den1 / Den2 from the curb detector, matched against the
path and the sidewalk's survey (or the edges learned at the start), fused in the improved EKF, gated.

The scans are synthetic: flat ground, the level ``DROP_M`` lower beyond the sidewalk's edges, seen from
the chair's true pose (kinematic unicycle); GPS is the project's GPS 18 WAAS model.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from classic.config import from_mapping
from classic.controller import ClassicalController
from classic.controller_conf import ControllerConf
from classic.errors import ConfigError
from classic.gps.geo import EnuFrame
from classic.localization import LocalizerConf, make_localizer
from classic.localization.sidewalk_landmark import SidewalkLandmark, SidewalkLandmarkConf
from classic.localization.stage import Localization
from classic.navigation.route import Route
from classic.perception.curbs import CurbDetector
from classic.perception.scanner import ScannerGeometry
from classic.types import Frame, Joystick, LaserScan, Odometry, Pose2D
from deploy.config import ControllerChoice
from deploy.runtime import make_classical
from wheelenv.sensors.gps import GpsSimulator, gps_preset
from wheelenv.sensors.odometry import OdometryConf, WheelEncoders

GEOM = ScannerGeometry()
ANGLES = GEOM.angles_rad
X_S = GEOM.forward_m + GEOM.reference_range_m * math.cos(GEOM.tilt_rad)  # the scan line's look-ahead
WIDTH_M, DROP_M = 1.8, 0.12
PATH = np.array([[0.0, 0.0], [60.0, 0.0]])
DT = 0.1


def scan_ranges(lateral_m: float, yaw_rad: float, left_edge_m: float = 0.5 * WIDTH_M) -> np.ndarray:
    """Ranges seen from a chair ``lateral_m`` left of the path, ``yaw_rad`` off its direction: the ground
    ``DROP_M`` lower right of -WIDTH_M / 2 and left of ``left_edge_m`` (path frame, m)."""
    y_body = GEOM.ground_lateral_m(ANGLES)
    across = lateral_m + X_S * math.sin(yaw_rad) + y_body * math.cos(yaw_rad)
    off = (across < -0.5 * WIDTH_M) | (across > left_edge_m)
    r = np.where(off, GEOM.expected_range_flat(ANGLES, DROP_M), GEOM.expected_range_flat(ANGLES))
    return np.minimum(r, GEOM.max_range_m)


def detected(lateral_m: float, yaw_rad: float, t_s: float = 0.0, **kw) -> dict:
    obs = CurbDetector(GEOM).detect(LaserScan(t_s, ANGLES, scan_ranges(lateral_m, yaw_rad, **kw), GEOM.max_range_m))
    return {s: d.y_m if d.source == "measured" else None for s, d in (("right", obs.den1), ("left", obs.den2))}


def test_the_measurement_formed_from_detected_curbs_matches_the_true_pose():
    """Den1 / Den2 of a detected scan, with the surveyed width, predict the chair's true lateral offset and
    heading: the measurement model's y at the true pose is the detected y (within the beams' spacing)."""
    lm = SidewalkLandmark(SidewalkLandmarkConf(enabled=True, width_m=WIDTH_M), X_S)
    lm.reset(PATH, learn=False)
    for lateral, yaw in ((0.0, 0.0), (0.25, 0.05), (-0.3, -0.08)):
        den = detected(lateral, yaw)
        assert den["right"] is not None and den["left"] is not None
        truth = (20.0, lateral, yaw)
        ms = lm.measurements(lateral + 10 * yaw, den, truth, truth)  # a new scan each time
        assert {m.side for m in ms} == {"right", "left"}
        for m in ms:
            y_pred, row = m.predicted(*truth)
            assert y_pred == pytest.approx(m.y_m, abs=0.04), (lateral, yaw, m.side)
            assert row[1] == pytest.approx(-1.0 / math.cos(yaw))  # y left of the path: the edge nearer right
            assert row[2] < -X_S * 0.9  # turning left moves the edge on the scan line right
            h = 1e-6
            numeric = [(m.predicted(*np.add(truth, h * e))[0] - y_pred) / h for e in np.eye(3)]
            assert row == pytest.approx(numeric, abs=1e-4)  # the EKF's row is the model's derivative


def test_fused_edges_correct_a_lateral_error_and_the_heading_not_the_along_track():
    loc = make_localizer(LocalizerConf(kind="improved", init_sigma_xy_m=0.5), EnuFrame(45.5, -73.6))
    loc.reset(Pose2D(20.0, 0.4, 0.0), 0.0)  # believed 0.4 m left of the path; truly on it
    lm = SidewalkLandmark(SidewalkLandmarkConf(enabled=True, width_m=WIDTH_M), X_S)
    lm.reset(PATH, learn=False)
    p = loc.estimate().pose
    for m in lm.measurements(0.0, detected(0.0, 0.0), (p.x_m, p.y_m, p.theta_rad), (20.0, 0.0, 0.0)):
        lm.fused(m, loc.update_edge(m, lm.conf.sigma_m))
    est = loc.estimate().pose
    assert lm.counts["fused"] == 2 and abs(est.y_m) < 0.06
    assert est.x_m == pytest.approx(20.0, abs=1e-6)


def _run(lm, loc, scans, truth=(20.0, 0.0, 0.0)):
    """Each scan's den at the filter's estimate; the chair drives 0.1 m per scan along the path."""
    for k, den in enumerate(scans):
        odo = (truth[0] + 0.1 * k, truth[1], truth[2])
        lm.travel(odo)
        p = loc.estimate().pose
        for m in lm.measurements(0.1 * k, den, (p.x_m + 0.1 * k, p.y_m, p.theta_rad), odo):
            lm.fused(m, loc.update_edge(m, lm.conf.sigma_m))


def _wide_filter(y_m: float = 0.0):
    """A filter so unsure across the path (σ 1 m) that its χ² gate would accept a 1 m error."""
    loc = make_localizer(LocalizerConf(kind="improved", init_sigma_xy_m=1.0), EnuFrame(45.5, -73.6))
    loc.reset(Pose2D(20.0, y_m, 0.0), 0.0)
    return loc


def test_a_driveway_edge_that_jumps_by_1_m_is_not_fused_though_the_gate_would_pass_it():
    conf = SidewalkLandmarkConf(enabled=True, width_m=WIDTH_M, spacing_m=0.05)
    lm = SidewalkLandmark(conf, X_S)
    lm.reset(PATH, learn=False)
    loc = _wide_filter()
    on_curb = detected(0.0, 0.0)
    _run(lm, loc, [{"left": on_curb["left"], "right": None}] * 3)  # the left curb followed
    assert lm.counts["fused"] == 3
    y_before = loc.estimate().pose.y_m
    driveway = detected(0.0, 0.0, left_edge_m=0.5 * WIDTH_M + 1.0)["left"]
    assert driveway == pytest.approx(on_curb["left"] + 1.0, abs=0.05)
    # the driveway's far side, 1 m out: a 1 m error whose NIS (1 / (1 + 0.1²) < 10.8) the χ² gate accepts
    lm2 = SidewalkLandmark(conf, X_S)
    lm2.reset(PATH, learn=False)
    loc2 = _wide_filter()
    _run(lm2, loc2, [{"left": driveway, "right": None}])
    assert lm2.counts["fused"] == 1 and loc2.estimate().pose.y_m < -0.9  # a first sighting: fused, wrongly
    # after following the curb, the jump is seen: nothing fused, the estimate untouched
    _run(lm, loc, [{"left": driveway, "right": None}] * 10)
    assert lm.counts["jump"] == 10 and lm.counts["fused"] == 3
    assert loc.estimate().pose.y_m == pytest.approx(y_before, abs=1e-9)
    _run(lm, loc, [{"left": on_curb["left"], "right": None}] * 2)  # back on the curb's line: fused again
    assert lm.counts["fused"] == 5


def test_both_edges_wider_apart_than_surveyed_are_neither_fused_nor_is_an_unknown_edge():
    lm = SidewalkLandmark(SidewalkLandmarkConf(enabled=True, width_m=WIDTH_M), X_S)
    lm.reset(PATH, learn=False)
    loc = _wide_filter(0.3)
    wider = detected(0.0, 0.0, left_edge_m=0.5 * WIDTH_M + 0.5)  # the sidewalk 0.5 m wider than surveyed
    _run(lm, loc, [wider, {"right": None, "left": None}])
    assert lm.counts["width"] == 2 and lm.counts["unknown"] == 2 and lm.counts["fused"] == 0
    assert loc.estimate().pose.y_m == pytest.approx(0.3)
    lm.reset(PATH, learn=False)
    _run(lm, loc, [{"right": 0.5, "left": -0.5}])  # a Den1 on the left, a Den2 on the right: not edges
    assert lm.counts["unknown"] == 2 and lm.counts["fused"] == 0


def test_without_a_survey_the_edges_are_learned_at_the_known_start_and_not_before():
    conf = SidewalkLandmarkConf(enabled=True, learn_m=2.0, learn_min_scans=5, spacing_m=0.05)
    lm = SidewalkLandmark(conf, X_S)
    lm.reset(PATH, learn=False)  # unknown start, no survey: never anything to fuse
    loc = _wide_filter()
    _run(lm, loc, [detected(0.0, 0.0)] * 40)
    assert lm.counts["fused"] == 0 and lm.offsets == {"right": None, "left": None}
    lm.reset(PATH, learn=True)
    loc = make_localizer(LocalizerConf(kind="improved"), EnuFrame(45.5, -73.6))
    loc.reset(Pose2D(20.0, 0.0, 0.0), 0.0)
    _run(lm, loc, [detected(0.0, 0.0)] * 40)
    assert lm.offsets["right"] == pytest.approx(-0.5 * WIDTH_M, abs=0.04)
    assert lm.offsets["left"] == pytest.approx(0.5 * WIDTH_M, abs=0.04)
    assert lm.counts["fused"] > 0


def test_conf_rejects_bad_values_unknown_keys_and_a_filter_without_the_states():
    with pytest.raises(ConfigError, match="width_m"):
        SidewalkLandmarkConf(width_m=-1.0)
    with pytest.raises(ConfigError, match="unknown key"):
        from_mapping(ControllerConf, {"sidewalk_landmark": {"enable": True}})
    with pytest.raises(ConfigError, match="improved"):
        from_mapping(ControllerConf, {"sidewalk_landmark": {"enabled": True}, "localizer": {"kind": "thesis"}})
    assert not ControllerConf().sidewalk_landmark.enabled  # off by default
    with pytest.raises(ConfigError, match="improved"):
        Localization(LocalizerConf(kind="thesis"), landmark=SidewalkLandmarkConf(enabled=True))


def test_the_chair_runs_the_same_landmark_from_its_configuration():
    """deploy: the chair's ``controller.classical`` turns it on (the runtime builds the same controller)."""
    choice = from_mapping(ControllerChoice, {"classical": {"sidewalk_landmark": {"enabled": True, "width_m": WIDTH_M}}})
    ctl = make_classical(choice)
    assert ctl.localization.landmark is not None and ctl.localization.landmark.conf.width_m == WIDTH_M
    assert ctl.localization.landmark.scan_ahead_m == pytest.approx(X_S)


def drive_straight(conf: ControllerConf, misplaced_m: float, seed: int = 3, driveway=None):
    """The controller drives the 60 m path; it is told the chair starts on the path while the chair
    stands ``misplaced_m`` left of it. Returns (controller, lateral estimate errors (m) per tick)."""
    route = Route.from_local(PATH, 45.5, -73.6, "straight")
    ctl = ClassicalController(conf)
    ctl.reset(route, Pose2D(1.0, 0.0, 0.0))
    gps = GpsSimulator(gps_preset("gps18-waas"), route.frame, np.random.default_rng(seed))
    enc = WheelEncoders(OdometryConf(), np.random.default_rng(seed + 1))
    x, y, th, v, w = 1.0, misplaced_m, 0.0, 0.0, 0.0
    fix = None
    errors = []
    for k in range(700):
        t = round((k + 1) * DT, 9)
        odo = enc.measure(t, v, w, DT)
        mid = th + 0.5 * w * DT
        x, y, th = x + v * DT * math.cos(mid), y + v * DT * math.sin(mid), th + w * DT
        fix = gps.sample(t, x, y) or fix
        left = 0.5 * WIDTH_M + (1.0 if driveway and driveway[0] <= x + X_S <= driveway[1] else 0.0)
        scan = LaserScan(t, ANGLES, scan_ranges(y, th, left_edge_m=left), GEOM.max_range_m)
        cmd = ctl.step(Frame(t, odo, Joystick(t, 0.0, 0.0), fix, scan))
        v, w = cmd.v_m_s, cmd.omega_rad_s
        errors.append(ctl.pose.y_m - y)
        if ctl.navigation.nav.done:
            break
    return ctl, np.array(errors)


def test_in_the_closed_loop_the_edges_undo_a_misplaced_start_and_a_driveway_changes_nothing():
    base = dataclasses.replace(ControllerConf(), path="route")
    on = dataclasses.replace(base, sidewalk_landmark=SidewalkLandmarkConf(enabled=True, width_m=WIDTH_M))
    _, off_err = drive_straight(base, 0.3)
    ctl, on_err = drive_straight(on, 0.3, driveway=(25.0, 29.0))
    assert np.abs(off_err[-100:]).mean() > 0.2  # the GPS bias anchored at the wrong start keeps the error
    assert np.abs(on_err[-100:]).max() < 0.1
    counts = ctl.localization.landmark.counts
    assert counts["fused"] > 30 and counts["width"] > 0  # both curbs seen: the driveway is too wide
    _, straight_err = drive_straight(on, 0.3)
    assert np.abs(on_err[-100:] - straight_err[-100:]).max() < 0.05  # the driveway moved nothing


@pytest.mark.parametrize("offset_states", [True, False])
def test_learned_edges_never_make_the_filter_surer_across_than_the_start_they_were_learned_from(offset_states):
    """Learned at a start known to σ 0.05 m, the edges keep the chair from drifting across the path but
    cannot tell where the path is better than that start did: with the learned offsets' errors as states
    the lateral σ stays above 0.05 m over 40 m of fused scans; taken as exact, it falls below
    (over-confident: the closed-loop NEES of docs/experiments.md, 2026-12-24)."""
    conf = SidewalkLandmarkConf(
        enabled=True, learn_m=2.0, learn_min_scans=5, spacing_m=0.05, offset_states=offset_states
    )
    stage = Localization(LocalizerConf(kind="improved", init_sigma_xy_m=0.05), landmark=conf, scan_ahead_m=X_S)
    stage.reset(EnuFrame(45.5, -73.6), Pose2D(20.0, 0.0, 0.0), 0.0, path_xy=PATH)
    lm, loc = stage.landmark, stage.localizer
    for k in range(1, 400):
        odo = (20.0 + 0.1 * k, 0.0, 0.0)
        lm.travel(odo)
        loc.predict(Odometry(0.1 * k, 1.0, 0.0, 0.1))  # 0.1 m per scan along the path
        p = loc.estimate().pose
        found = lm.measurements(0.1 * k, detected(0.0, 0.0), (p.x_m, p.y_m, p.theta_rad), odo)
        for side, row, var in lm.learned:  # as Localization.update_sidewalk does
            loc.add_edge_state(side, row, var)
        lm.learned = []
        for m in found:
            lm.fused(m, loc.update_edge(m, lm.conf.sigma_m))
    assert lm.counts["fused"] > 300
    sigma_y = math.sqrt(loc.estimate().cov[1, 1])
    if offset_states:
        assert set(loc.edge_states) == {"left", "right"} and loc.ekf.dim == 9
        assert sigma_y > 0.05  # 0.078 measured
    else:
        assert not loc.edge_states and sigma_y < 0.045  # 0.037: surer than the start the edges came from
