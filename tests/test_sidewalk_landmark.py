"""The sidewalk as a landmark: the lateral offset from the route line, fused (χ²-gated) in the improved EKF."""

from __future__ import annotations

import numpy as np
import pytest

from classic.errors import ConfigError
from classic.gps.geo import EnuFrame
from classic.localization import LocalizerConf, make_localizer
from classic.localization.sidewalk import SidewalkConf, SidewalkLine
from classic.types import Odometry, Pose2D

PATH = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0]])


def test_reference_segment_offset_sign_and_no_measurement_at_corners():
    line = SidewalkLine(PATH, corner_m=2.0)
    a, u = line.reference(10.0, 0.4)
    assert u == pytest.approx([1.0, 0.0])
    assert SidewalkLine.offset(a, u, 10.0, 0.4) == pytest.approx(0.4)  # left of the direction: +
    assert SidewalkLine.offset(a, u, 10.0, -0.3) == pytest.approx(-0.3)
    assert line.reference(19.5, 0.2) is None and line.reference(20.2, 1.0) is None  # at the corner
    _a2, u2 = line.reference(19.6, 10.0)
    assert u2 == pytest.approx([0.0, 1.0])
    with pytest.raises(ConfigError, match="sigma_m"):
        SidewalkConf(sigma_m=0.0)


def test_lateral_update_corrects_across_not_along_and_gates_outliers():
    loc = make_localizer(LocalizerConf(kind="improved", init_sigma_xy_m=1.0), EnuFrame(45.5, -73.6))
    loc.reset(Pose2D(10.0, 0.6, 0.0), 0.0)  # believed 0.6 m left of the line; truly on it
    line = SidewalkLine(PATH, corner_m=2.0)
    a, u = line.reference(10.0, 0.6)
    x_before = loc.estimate().pose.x_m
    assert loc.update_lateral(a, u, 0.0, 0.1)
    est = loc.estimate()
    assert abs(est.pose.y_m) < 0.05 and est.pose.x_m == pytest.approx(x_before, abs=1e-9)
    assert est.cov[1, 1] < 0.1**2 * 1.01 and est.cov[0, 0] == pytest.approx(1.0, rel=1e-6)
    assert not loc.update_lateral(a, u, 8.0, 0.1)  # 8 m across: gated out (a wrong edge, a driveway)
    assert abs(loc.estimate().pose.y_m) < 0.05
    assert not loc.update_lateral(a, u, float("nan"), 0.1)
    loc.predict(Odometry(0.1, 0.5, 0.0, 0.1))
    assert loc.estimate().pose.x_m > x_before
