import math

import numpy as np
import pytest

from classic.types import GpsFix, Joystick, LaserScan, Pose2D, wrap_angle


def test_no_fix_is_explicit():
    assert not GpsFix(t_s=0.0).has_fix
    assert not GpsFix(t_s=0.0, lat_deg=45.0, lon_deg=-73.0, quality=0).has_fix
    assert GpsFix(t_s=0.0, lat_deg=0.0, lon_deg=0.0, quality=1).has_fix


def test_joystick_neutral_deadband():
    assert Joystick(0.0, 0.02, -0.03).is_neutral()
    assert not Joystick(0.0, 0.5, 0.0).is_neutral()


def test_laser_shapes_must_match():
    with pytest.raises(ValueError):
        LaserScan(0.0, np.zeros(181), np.zeros(180), 8.0)


@pytest.mark.parametrize("angle", [0.0, 3.5, -3.5, 7.0, -100.0, math.pi])
def test_wrap_angle_range(angle):
    wrapped = wrap_angle(angle)
    assert -math.pi <= wrapped < math.pi
    assert math.isclose(math.cos(wrapped), math.cos(angle), abs_tol=1e-12)
    assert math.isclose(math.sin(wrapped), math.sin(angle), abs_tol=1e-12)


def test_pose_to_body_matches_a_complex_number_rotation():
    """Pose2D.to_body / rotate_to_body against an independent oracle: (p - origin) * exp(-i theta)."""
    rng = np.random.default_rng(3)
    pose = Pose2D(1.5, -2.0, 2.2)
    pts = rng.normal(0.0, 3.0, (20, 2))
    z = ((pts[:, 0] + 1j * pts[:, 1]) - (pose.x_m + 1j * pose.y_m)) * np.exp(-1j * pose.theta_rad)
    bx, by = pose.to_body(pts)
    assert np.allclose(bx, z.real) and np.allclose(by, z.imag)
    vx, vy = pose.rotate_to_body([[0.0, 1.0]])  # the frame's y axis, seen from a chair facing 2.2 rad
    assert vx[0] == pytest.approx(math.sin(2.2)) and vy[0] == pytest.approx(math.cos(2.2))
